"""The render worker: one thread that owns the GL context and the renderer.

Work arrives as jobs keyed by their source (a WebSocket connection, or one REST request). Each key
holds at most one waiting job: a new job for a key that is still waiting replaces it (latest wins),
keeping its place in line. The thread takes the oldest key first, so sources are served round robin
and nothing queues without bound. A job that fails reports its exception to its own future; the
worker goes on with the next.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

from renderer.request import RenderRequest

log = logging.getLogger(__name__)


class QueueFull(RuntimeError):
    """Too many REST renders are waiting."""


@dataclass
class RenderJob:
    key: str
    work: Callable[[Any], Any]  # Renderer -> payload, run on the worker thread
    future: Future = field(default_factory=Future)
    submitted: float = field(default_factory=time.perf_counter)
    renders: bool = True  # counted in frames_rendered


class RenderWorker:
    """Owns the renderer on its own thread; see the module docstring for the scheduling."""

    def __init__(self, timing: str = "query", rest_limit: int = 8, renderer_factory: Callable[[], Any] | None = None):
        self._timing = timing
        self._rest_limit = rest_limit
        self._factory = renderer_factory
        self._pending: OrderedDict[str, RenderJob] = OrderedDict()
        self._condition = threading.Condition()
        self._stopping = False
        self._ready = threading.Event()
        self._startup_error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="render-worker", daemon=True)
        self.device: dict[str, str] = {}
        self.frames_rendered = 0

    # -- lifecycle ----------------------------------------------------------------------------------
    def start(self, timeout: float = 60.0) -> None:
        self._thread.start()
        if not self._ready.wait(timeout):
            raise RuntimeError("the render worker did not start in time")
        if self._startup_error is not None:
            raise RuntimeError(f"the render worker could not start: {self._startup_error}") from self._startup_error

    def stop(self) -> None:
        with self._condition:
            self._stopping = True
            for job in self._pending.values():
                job.future.cancel()
            self._pending.clear()
            self._condition.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout=30)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive() and not self._stopping

    # -- submission (any thread) --------------------------------------------------------------------
    def submit(self, key: str, request: RenderRequest, encode: Callable[[Any], Any], read_linear: bool = False,
               rest: bool = False) -> Future:
        """Render `request` for source `key` and return a future of ``encode(result)`` (run on the
        worker thread, so encoding stays off the event loop)."""
        return self._enqueue(RenderJob(key, lambda r: encode(r.render(request, read_linear=read_linear))), rest)

    def call(self, key: str, work: Callable[[Any], Any]) -> Future:
        """Run ``work(renderer)`` on the render thread (scene defaults from the renderer's scene cache)."""
        return self._enqueue(RenderJob(key, work, renders=False), rest=False)

    def _enqueue(self, job: RenderJob, rest: bool) -> Future:
        key = job.key
        with self._condition:
            if self._stopping:
                raise RuntimeError("the render worker is stopping")
            if rest and sum(1 for k in self._pending if k.startswith("rest:")) >= self._rest_limit:
                raise QueueFull(f"{self._rest_limit} renders are already waiting")
            replaced = self._pending.get(key)
            if replaced is not None:
                replaced.future.cancel()
            self._pending[key] = job  # a replaced key keeps its place in line
            self._condition.notify()
        return job.future

    def cancel(self, key: str) -> None:
        """Drop the waiting job of a source that went away (a running one finishes unobserved)."""
        with self._condition:
            job = self._pending.pop(key, None)
        if job is not None:
            job.future.cancel()

    def waiting(self) -> int:
        with self._condition:
            return len(self._pending)

    # -- the thread ---------------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            if self._factory is not None:
                renderer = self._factory()
            else:
                from renderer.renderer import Renderer

                renderer = Renderer(timing=self._timing)
            self.device = renderer.device
        except BaseException as exc:  # reported by start()
            self._startup_error = exc
            self._ready.set()
            return
        self._ready.set()
        try:
            while True:
                with self._condition:
                    while not self._pending and not self._stopping:
                        self._condition.wait()
                    if self._stopping:
                        return
                    _, job = self._pending.popitem(last=False)
                if not job.future.set_running_or_notify_cancel():
                    continue
                try:
                    payload = job.work(renderer)
                    self.frames_rendered += job.renders
                    job.future.set_result(payload)
                except Exception as exc:  # one bad request must not stop the worker
                    log.info("render failed for %s: %s", job.key, exc)
                    job.future.set_exception(exc)
        finally:
            renderer.release()
