"""The render worker: the web process's scheduler in front of the render process.

Work arrives as jobs keyed by their source (a WebSocket connection, or one REST request). Each key
holds at most one waiting job: a new job for a key that is still waiting replaces it (latest wins),
keeping its place in line. One thread takes the oldest key first, so sources are served round robin
and nothing queues without bound, and hands the job to the render process (server/render_process.py),
waiting on a pipe: no GL call and no interpreter lock of the renderer's in this process.

A job that fails reports its exception to its own future; the worker goes on with the next. A job
whose source sent newer work while it has run longer than ``stale_after_ms``, or whose source went
away, is cancelled between passes. A job past its deadline (``deadline_s``, or its own) is stopped.
A render process that dies is restarted by this thread: at once when it was running a job, and when
idle within ``REVIVE_POLL_S``, with a backoff while it keeps dying (server/supervisor.py). The same
worker drives the reference process, with a bound on every job it holds (``limit_prefix=""``).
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
from server.metrics import Metrics
from server.render_process import Output, Rendered, RenderProcess, RenderProcessError, RenderStopped, ServerStopping
from server.supervisor import Backoff

log = logging.getLogger(__name__)
REVIVE_POLL_S = 0.2  # how often an idle worker looks at its process


class QueueFull(RuntimeError):
    """Too many REST renders are waiting."""


class WorkerStopping(ServerStopping):
    """The server is shutting down or draining: the job will not run (see server/app.py's 503)."""


@dataclass
class RenderJob:
    key: str
    command: str
    args: Any
    future: Future = field(default_factory=Future)
    submitted: float = field(default_factory=time.monotonic)
    deadline_s: float | None = None  # its own, instead of the worker's


def job_kind(job: RenderJob) -> str:
    """What /metrics counts a job as: ``stream`` and ``preview`` frames (a preview keeps the stream's
    persisting VPLs), ``rest`` renders, or the job's command (``pick``, ``reference``, ...)."""
    if job.command != "render":
        return job.command
    source = job.key.split(":")[0]
    if source == "ws":
        history = job.args[3] if len(job.args) > 3 else None
        return "preview" if history is not None and str(history).endswith("/preview") else "stream"
    return source


class RenderWorker:
    """Schedules jobs onto the render process; see the module docstring."""

    def __init__(self, timing: str = "query", rest_limit: int = 8, deadline_s: float = 60.0,
                 stale_after_ms: float = 250.0, process: RenderProcess | None = None,
                 limit_prefix: str = "rest:", metrics: Metrics | None = None) -> None:
        self.process = process or RenderProcess(timing)
        self._rest_limit = rest_limit
        self._limit_prefix = limit_prefix  # the keys whose waiting jobs count against rest_limit
        self._backoff = Backoff()
        self._revive_at: float | None = None  # when a dead idle process is started again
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
        self.metrics = metrics  # counts renders for /metrics when set (server/metrics.py)

    # -- lifecycle ----------------------------------------------------------------------------------
    def start(self) -> None:
        self.process.start()
        self._thread.start()

    @property
    def started(self) -> bool:
        return self._thread.is_alive()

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
        if self._stopping:
            status = "stopping"
        else:
            status = "ok" if self.alive and self.process.alive else ("restarting" if self.alive else "down")
        return {
            "status": status,
            "device": self.device, "waiting": waiting, "frames_rendered": self.frames_rendered,
            "render_process": {"pid": self.process.pid, "alive": self.process.alive,
                               "restarts": self.process.restarts},
            "running": running[1] if running else None,
            "running_for": running[0].split(":")[0] if running else None,  # rest, ws or defaults
            "running_s": round(time.monotonic() - running[2], 3) if running else None,
        }

    # -- submission (any thread) --------------------------------------------------------------------
    def submit(self, key: str, request: RenderRequest, output: Output, rest: bool = False,
               accumulate: bool = False, history: str | None = None) -> Future:
        """Render `request` for source `key`; the future gives a :class:`~server.render_process.Rendered`.
        With `accumulate`, the render process continues the key's running mean of the same view; with
        `history`, its first sample updates that persisting VPL set (a stream's: renderer/core/coherence.py)."""
        return self._enqueue(RenderJob(key, "render", (request, output, key if accumulate else None, history)), rest)

    def call(self, key: str, command: str, *args: Any, deadline_s: float | None = None,
             bounded: bool = False) -> Future:
        """Run a render-process command (``scene_defaults``, ``pick``; the reference process's
        ``reference``) for source `key`, within `deadline_s` (default the worker's); `bounded`: refused
        with :class:`QueueFull` when the limit's jobs are waiting."""
        return self._enqueue(RenderJob(key, command, args, deadline_s=deadline_s), rest=bounded)

    def _enqueue(self, job: RenderJob, rest: bool) -> Future:
        key = job.key
        with self._condition:
            if self._stopping:
                raise WorkerStopping("the server is stopping")
            bounded = [k for k in self._pending if k.startswith(self._limit_prefix)]
            if rest and key not in self._pending and len(bounded) >= self._rest_limit:
                raise QueueFull(f"{self._rest_limit} {self.process.kind} jobs are already waiting")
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

    @property
    def busy(self) -> bool:
        """A job is running."""
        return self._running is not None

    def running_for(self, key: str) -> bool:
        """`key`'s job is the one running (not waiting)."""
        running = self._running
        return running is not None and running[0] == key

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
        """The oldest waiting job that was not cancelled meanwhile; None when stopping or after
        REVIVE_POLL_S without one."""
        with self._condition:
            while True:
                if not self._pending and not self._stopping:
                    self._condition.wait(REVIVE_POLL_S)
                if self._stopping or not self._pending:
                    return None
                _, job = self._pending.popitem(last=False)
                if job.future.set_running_or_notify_cancel():
                    self._running = (job.key, job.command, time.monotonic())
                    return job

    def _revive(self) -> None:
        """Start a dead idle process again: at once after its first death, then with the backoff."""
        if self.process.alive or self._stopping:
            self._revive_at = None
            return
        now = time.monotonic()
        if self._revive_at is None:
            self._revive_at = now + self._backoff.after_death(now - self.process.started_at)
        if now < self._revive_at:
            return
        try:
            self.process.restart()
            log.warning("%s process was dead: started again (pid %s)", self.process.kind, self.process.pid)
            self._revive_at = None
        except RenderProcessError as exc:
            log.warning("%s", exc)
            self._revive_at = time.monotonic() + self._backoff.after_death(0.0)

    def _run(self) -> None:
        while True:
            job = self._next_job()
            if self._stopping:
                if job is not None:
                    job.future.set_exception(WorkerStopping("the server is stopping"))
                return
            if job is None:
                self._revive()
                continue
            deadline_s = job.deadline_s or self.deadline_s
            try:
                value = self.process.run(job.command, job.args, deadline_s, stopping=lambda: self._stopping)
                self.frames_rendered += job.command == "render"
                if self.metrics is not None and isinstance(value, Rendered):
                    self.metrics.rendered(job_kind(job), job.args[0].method, value.render_ms / 1e3)
                if isinstance(value, Rendered) and value.raw:
                    self._encoder.submit(self._encode, job, value)
                else:
                    job.future.set_result(value)
            except RenderStopped as exc:
                job.future.set_exception(WorkerStopping(str(exc)) if self._stopping else exc)
            except RenderProcessError as exc:
                self.failures += 1
                if self.metrics is not None:
                    self.metrics.failed(job_kind(job))
                log.warning("render job for %s failed: %s", job.key, exc)
                job.future.set_exception(exc)
            except Exception as exc:  # a bad request must not stop the worker
                if self.metrics is not None:
                    self.metrics.failed(job_kind(job))
                log.info("render failed for %s: %s", job.key, exc)
                job.future.set_exception(exc)
            finally:
                with self._condition:
                    self._running = None
