"""What the tests against a live server (conftest.LiveServer) share: its health, waiting for a state,
and a scene file that takes a while to load."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import httpx


def health(server: Any) -> dict:
    """GET /api/health."""
    reply: dict = httpx.get(f"{server.url}/api/health", timeout=5).json()
    return reply


def wait_for(predicate: Callable[[], Any], timeout: float, step: float = 0.1) -> Any:
    """`predicate()` once it is true, else its last (false) value after `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while not (value := predicate()) and time.monotonic() < deadline:
        time.sleep(step)
    return value


def write_random_obj(path: Any, triangles: int, seed: int = 0) -> None:
    """An OBJ of `triangles` random triangles in the unit cube (200000 take about 2.5 s to load here)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    with open(path, "w") as out:
        np.savetxt(out, rng.random((3 * triangles, 3)), fmt="v %.4f %.4f %.4f")
        np.savetxt(out, np.arange(1, 3 * triangles + 1).reshape(-1, 3), fmt="f %d %d %d")
