"""The path-traced reference for the server (``/api/compare``, the ``reference`` method, the stream's
measurement and its path-traced frames), bounded like every render: priced first
(``ISM_MAX_REFERENCE_PATHS``), a bounded queue (``ISM_REFERENCE_QUEUE``, then 503), a deadline
(``ISM_REFERENCE_DEADLINE_S``), stopped when its caller goes away, and shown in ``/api/health``.

It runs in the reference process (server/render_child.py, started on first use by the supervisor),
never in the render process or the event loop, driven by a :class:`RenderWorker` like the render
process: Mitsuba's render is one long call, so a reference that is no longer wanted is stopped by
killing that process, which its worker starts again. Results come from the disk cache when they
exist, without queueing; the cache is kept under its size bound (server/reference_cache.py).
"""

from __future__ import annotations

import asyncio
import importlib.util
import time
import uuid
from typing import TYPE_CHECKING, Any

import numpy as np

from renderer.request import RenderRequest, RequestError
from server.cost import check_reference_cost
from server.reference_cache import evict, load_cached
from server.render_process import RenderProcess
from server.settings import Settings
from server.state import AppState
from server.supervisor import Supervisor
from server.worker import RenderWorker

if TYPE_CHECKING:
    from server.metrics import Metrics


def reference_available() -> bool:
    return importlib.util.find_spec("mitsuba") is not None


class References:
    """The reference process's worker (made on first use) and the cache in front of it."""

    def __init__(self, settings: Settings, supervisor: Supervisor, metrics: Metrics | None = None) -> None:
        self.settings = settings
        self.supervisor = supervisor
        self.metrics = metrics  # counts each reference: kind "reference", or "reference_cached" from the disk
        self.worker: RenderWorker | None = None
        self._starting = asyncio.Lock()

    async def components(self, request: RenderRequest) -> dict[str, np.ndarray]:
        """``final``, ``direct``, ``indirect`` of the request, path-traced (or from the cache). Raises
        RequestError over the bounds, QueueFull, RenderStopped / RenderProcessError; cancelling the
        awaiting task stops the path tracing."""
        if not reference_available():
            raise RequestError("method", "the reference needs Mitsuba 3 on the server (pip install "
                                         "'ism-gi[reference]')")
        check_reference_cost(request, self.settings)
        cache_dir = self.settings.reference_cache
        started = time.perf_counter()
        cached = await asyncio.to_thread(load_cached, request, cache_dir)
        if cached is not None:
            if self.metrics is not None:
                self.metrics.rendered("reference_cached", "reference", time.perf_counter() - started)
            return cached
        worker = await self._worker()
        key = f"reference:{uuid.uuid4().hex}"
        future = asyncio.wrap_future(worker.call(key, "reference", request, bounded=True))
        try:
            components: dict[str, np.ndarray] = await future
        except asyncio.CancelledError:
            worker.cancel(key)  # waiting: dropped; running: its process is stopped
            raise
        if self.metrics is not None:
            self.metrics.rendered("reference", "reference", time.perf_counter() - started)
        await asyncio.to_thread(evict, cache_dir, self.settings.reference_cache_bytes)
        return components

    async def _worker(self) -> RenderWorker:
        async with self._starting:
            if self.worker is None:
                settings = self.settings
                process = RenderProcess(kind="reference", args=(settings.reference_cache,),
                                        supervisor=self.supervisor)
                worker = RenderWorker(rest_limit=settings.reference_queue, deadline_s=settings.reference_deadline_s,
                                      process=process, limit_prefix="")
                await asyncio.to_thread(worker.start)
                self.worker = worker
            return self.worker

    def status(self) -> dict[str, Any] | None:
        """The reference process in /api/health (None before the first reference)."""
        if self.worker is None:
            return None
        status = self.worker.status()
        return {"status": status["status"], "waiting": status["waiting"], "running_s": status["running_s"],
                "process": status["render_process"]}

    def abort(self) -> None:
        if self.worker is not None:
            self.worker.abort()

    def stop(self) -> None:
        if self.worker is not None:
            self.worker.stop()


async def reference_components(state: AppState, request: RenderRequest) -> dict[str, np.ndarray]:
    """``final``, ``direct``, ``indirect`` of the request, path-traced (or from the cache)."""
    assert state.references is not None, "the references start with the app's lifespan"
    return await state.references.components(request)
