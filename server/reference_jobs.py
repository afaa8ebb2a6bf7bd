"""The path-traced reference for the server: a lazily started process pool (never the render process,
never the event loop), results from the disk cache when they exist."""

from __future__ import annotations

import asyncio
import importlib.util

import numpy as np

from renderer.reference import ReferencePool
from renderer.request import RenderRequest, RequestError
from server.state import AppState


def reference_available() -> bool:
    return importlib.util.find_spec("mitsuba") is not None


async def reference_components(state: AppState, request: RenderRequest) -> dict[str, np.ndarray]:
    """``final``, ``direct``, ``indirect`` of the request, path-traced (or from the cache)."""
    if not reference_available():
        raise RequestError("method", "the reference needs Mitsuba 3 on the server (pip install 'ism-gi[reference]')")
    if state.reference is None:
        state.reference = ReferencePool(workers=1)
    return await asyncio.wrap_future(state.reference.submit(request))
