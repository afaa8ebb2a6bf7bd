"""What the tests against a live server (conftest.LiveServer) share: its health, and waiting for a state."""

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
