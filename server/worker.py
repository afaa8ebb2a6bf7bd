"""The render worker: the web process's scheduler in front of the render process.

Work arrives as jobs keyed by their source (a WebSocket connection, or one REST request). Each key
holds at most one waiting job: a new job for a key that is still waiting replaces it (latest wins),
keeping its place in line. One thread takes the oldest key first, so sources are served round robin
and nothing queues without bound, and hands the job to the render process (server/render_process.py),
waiting on a pipe: no GL call and no interpreter lock of the renderer's in this process.

A job that fails reports its exception to its own future; the worker goes on with the next. A job
whose source sent newer work while it has run longer than ``stale_after_ms``, or whose source went
away, is cancelled between passes. A job past ``deadline_s`` is stopped; a dead render process is
restarted for the next job.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import OrderedDict
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from renderer.request import RenderRequest
from server.encode import encode_jpeg
from server.render_process import Output, Rendered, RenderProcess, RenderProcessError, RenderStopped

log = logging.getLogger(__name__)


class QueueFull(RuntimeError):
    """Too many REST renders are waiting."""


class WorkerStopping(RenderStopped):
    """The server is shutting down: the job will not run."""


@dataclass
class RenderJob:
    key: str
    command: str
    args: Any
    future: Future = field(default_factory=Future)
    submitted: float = field(default_factory=time.monotonic)


class RenderWorker:
    """Schedules jobs onto the render process; see the module docstring."""

    def __init__(self, timing: str = "query", rest_limit: int = 8, deadline_s: float = 60.0,
                 stale_after_ms: float = 250.0) -> None:
        self.process = RenderProcess(timing)
        self._rest_limit = rest_limit
        self.deadline_s = deadline_s
        self.stale_after_s = stale_after_ms / 1e3
        self._pending: OrderedDict[str, RenderJob] = OrderedDict()
        # Reentrant: abort() may run in a signal handler on a thread that holds the lock in submit().
        self._condition = threading.Condition(threading.RLock())
        self._stopping = False
        self._running: tuple[str, str, float] | None = None  # key, command and start of the running job
        self._thread = threading.Thread(target=self._run, name="render-scheduler", daemon=True)
        # JPEG encoding off the render path: the scheduler hands a raw frame here and starts the next job.
        self._encoder = ThreadPoolExecutor(max_workers=1, thread_name_prefix="frame-encoder")
        self.frames_rendered = 0
        self.failures = 0

    # -- lifecycle ----------------------------------------------------------------------------------
    def start(self) -> None:
        self.process.start()
        self._thread.start()

    def abort(self, reason: str = "the server is stopping") -> None:
        """Refuse new work, fail every waiting job and abandon the running one (shutdown). Safe from a
        signal handler."""
        with self._condition:
            self._stopping = True
            for job in self._pending.values():
                if not job.future.done():
                    job.future.set_exception(WorkerStopping(reason))
            self._pending.clear()
            self._condition.notify_all()

    def stop(self) -> None:
        self.abort()
        if self._thread.is_alive():
            self._thread.join(timeout=5)
        self.process.stop()
        self._encoder.shutdown(wait=False, cancel_futures=True)

    @property
    def device(self) -> dict[str, str]:
        return self.process.device

    @property
    def alive(self) -> bool:
        return self._thread.is_alive() and not self._stopping

    def status(self) -> dict[str, Any]:
        """What /api/health reports; reads only this process's state (no call into the renderer)."""
        with self._condition:
            running = self._running
            waiting = len(self._pending)
        return {
            "status": "ok" if self.alive and self.process.alive else ("stopping" if self._stopping else "down"),
            "device": self.device, "waiting": waiting, "frames_rendered": self.frames_rendered,
            "render_process": {"pid": self.process.pid, "alive": self.process.alive,
                               "restarts": self.process.restarts},
            "running": running[1] if running else None,
            "running_for": running[0].split(":")[0] if running else None,  # rest, ws or defaults
            "running_s": round(time.monotonic() - running[2], 3) if running else None,
        }

    # -- submission (any thread) --------------------------------------------------------------------
    def submit(self, key: str, request: RenderRequest, output: Output, rest: bool = False,
               accumulate: bool = False) -> Future:
        """Render `request` for source `key`; the future gives a :class:`~server.render_process.Rendered`.
        With `accumulate`, the render process continues the key's running mean of the same view."""
        return self._enqueue(RenderJob(key, "render", (request, output, key if accumulate else None)), rest)

    def call(self, key: str, command: str, *args: Any) -> Future:
        """Run a render-process command (``scene_defaults``, ``pick``) for source `key`."""
        return self._enqueue(RenderJob(key, command, args), rest=False)

    def _enqueue(self, job: RenderJob, rest: bool) -> Future:
        key = job.key
        with self._condition:
            if self._stopping:
                raise WorkerStopping("the server is stopping")
            if rest and sum(1 for k in self._pending if k.startswith("rest:")) >= self._rest_limit:
                raise QueueFull(f"{self._rest_limit} renders are already waiting")
            replaced = self._pending.get(key)
            if replaced is not None:
                replaced.future.cancel()
            self._pending[key] = job  # a replaced key keeps its place in line
            running = self._running
            if running is not None and running[0] == key and time.monotonic() - running[2] > self.stale_after_s:
                self._cancel_running()  # a slow frame the source no longer wants
            self._condition.notify()
        return job.future

    def cancel(self, key: str) -> None:
        """Drop the waiting job of a source that went away, and stop its running one between passes."""
        with self._condition:
            job = self._pending.pop(key, None)
            if self._running is not None and self._running[0] == key:
                self._cancel_running()
        if job is not None:
            job.future.cancel()

    def stop_running(self, key: str, older_than_s: float = 0.0) -> bool:
        """Stop `key`'s running job between passes if it has run longer than `older_than_s`: a frame
        its source no longer wants (newer controls). True if a stop was asked."""
        with self._condition:
            running = self._running
            if running is None or running[0] != key or time.monotonic() - running[2] < older_than_s:
                return False
            self._cancel_running()
            return True

    def _cancel_running(self) -> None:
        job_id = self.process.current_job
        if job_id is not None:
            self.process.cancel(job_id)

    def waiting(self) -> int:
        with self._condition:
            return len(self._pending)

    # -- the scheduling thread ----------------------------------------------------------------------
    @staticmethod
    def _encode(job: RenderJob, rendered: Rendered) -> None:
        """JPEG-encode a raw frame (on the encoder thread) and resolve its job."""
        try:
            output = job.args[1]
            pixels = np.frombuffer(rendered.data, dtype=np.uint8).reshape(rendered.height, rendered.width, 3)
            rendered.data, rendered.raw = encode_jpeg(pixels, output.quality), False
            job.future.set_result(rendered)
        except Exception as exc:  # the future must resolve whatever happens
            job.future.set_exception(exc)

    def _next_job(self) -> RenderJob | None:
        """The oldest waiting job that was not cancelled meanwhile; None when stopping."""
        with self._condition:
            while True:
                while not self._pending and not self._stopping:
                    self._condition.wait()
                if self._stopping:
                    return None
                _, job = self._pending.popitem(last=False)
                if job.future.set_running_or_notify_cancel():
                    self._running = (job.key, job.command, time.monotonic())
                    return job

    def _run(self) -> None:
        while True:
            job = self._next_job()
            if job is None:
                return
            try:
                value = self.process.run(job.command, job.args, self.deadline_s, stopping=lambda: self._stopping)
                self.frames_rendered += job.command == "render"
                if isinstance(value, Rendered) and value.raw:
                    self._encoder.submit(self._encode, job, value)
                else:
                    job.future.set_result(value)
            except RenderStopped as exc:
                job.future.set_exception(WorkerStopping(str(exc)) if self._stopping else exc)
            except RenderProcessError as exc:
                self.failures += 1
                log.warning("render job for %s failed: %s", job.key, exc)
                job.future.set_exception(exc)
            except Exception as exc:  # a bad request must not stop the worker
                log.info("render failed for %s: %s", job.key, exc)
                job.future.set_exception(exc)
            finally:
                with self._condition:
                    self._running = None
