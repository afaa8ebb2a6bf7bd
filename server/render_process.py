"""The render process: a child process that owns the GL context and the renderer (and, with the same
handle, the reference process that path-traces with Mitsuba 3: server/render_child.py has both).

The web process never makes a GL call: a long render, a driver crash or an interpreter lock held
through a long GL call in this process cannot stall health checks, other clients or shutdown. It is
also the unit a multi-GPU host runs several of.

One job at a time goes over a pipe: ``(job_id, command, args)``; the answer is a small pickled
header and, for renders, the encoded image as one ``send_bytes`` message (JPEG, PNG or .npy bytes,
encoded here, so the image crosses the process boundary once, compressed where it can be).
Cancellation is a second, one-way pipe of job ids to stop, polled by the renderer between passes
(a pipe rather than shared memory: containers and chroots may have no writable /dev/shm). A
job past its deadline is cancelled, and if the process does not answer within a grace period (stuck
in one long GL call) it is killed; a killed or crashed process is started again (its worker does it at
once, server/worker.py). The processes are started and reaped by the supervisor (server/supervisor.py).
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import multiprocessing
import multiprocessing.connection
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from server.supervisor import Supervisor

log = logging.getLogger(__name__)

START_TIMEOUT_S = 120.0
# After a cancel, how long the process gets to answer before it is killed. Passes ask for the stop
# between them and between batches, but compiling a new pipeline's shaders (seconds on llvmpipe) and a
# loaded machine's long pass cannot stop: with 2 s, a drag over an accumulating view on a busy machine
# had the process killed, and its restart (a fresh context, the shaders again) stalled the drag longer.
CANCEL_GRACE_S = 6.0
POLL_S = 0.02


class RenderProcessError(RuntimeError):
    """The render process died, was killed, or could not start; the job's frame is lost."""


class RenderTimeout(RenderProcessError):
    """A render ran past its deadline and was stopped."""


class RenderFailed(RuntimeError):
    """The child ran the job and it raised (a bug, or the machine: no temporary directory, no memory):
    answered 500 with the child's one-line reason (server/app.py), not a bare "Internal Server Error"."""


class RenderStopped(RuntimeError):
    """A job was cancelled (its client went away or sent newer controls) or the server is stopping."""


class ServerStopping(RenderStopped):
    """The server is shutting down: the job does not run here (a client may try again, on another replica)."""


@dataclass(frozen=True)
class Output:
    """How the render process encodes a frame: ``jpeg``, ``png`` or ``npy`` (linear float32)."""

    format: str = "png"
    quality: int = 90


@dataclass
class Rendered:
    """One encoded frame and what the renderer said about it. A JPEG frame leaves the render process as
    raw RGB (``raw`` True: ``data`` is height x width x 3 bytes); the worker encodes it on its encoder
    thread while the render process draws the next frame."""

    data: bytes
    width: int
    height: int
    passes: dict[str, float]
    ran: list[str]
    render_ms: float
    info: dict[str, Any] = field(default_factory=dict)
    raw: bool = False


# -- the parent's handle ----------------------------------------------------------------------------
class RenderProcess:
    """The web process's handle on the render process: start, run one job, restart, stop.

    `kind` names the child (``render`` or ``reference``: ``server.render_child.<kind>_main``) and `args`
    its settings after the pipes (the render process: timing and scene limits; the reference process:
    its cache folder). Used from one thread (the worker's scheduling thread); :meth:`cancel` may be
    called from any.
    """

    def __init__(self, timing: str = "query", kind: str = "render", args: tuple[Any, ...] | None = None,
                 supervisor: Supervisor | None = None) -> None:
        if args is None and kind == "render":
            from renderer.scenes.model import scene_limits

            args = (timing, scene_limits())
        self.kind = kind
        self.args = args or ()
        self.supervisor = supervisor or Supervisor()
        self._mp = multiprocessing.get_context("spawn")
        self.started_at = 0.0
        self._cancel: multiprocessing.connection.Connection | None = None  # the parent's end of the cancel pipe
        self._cancelled: int | None = None
        self._cancel_lock = threading.Lock()
        self._process: Any = None
        self._conn: multiprocessing.connection.Connection | None = None
        self._job_ids = 0
        self.current_job: int | None = None
        self.device: dict[str, str] = {}
        self.restarts = 0

    @property
    def alive(self) -> bool:
        return self._process is not None and self._process.is_alive()

    @property
    def pid(self) -> int | None:
        return self._process.pid if self._process is not None else None

    def start(self) -> None:
        parent, child = self._mp.Pipe()
        cancel_reader, cancel_writer = self._mp.Pipe(duplex=False)
        target = getattr(importlib.import_module("server.render_child"), f"{self.kind}_main")
        process = self.supervisor.spawn(target, (child, cancel_reader, *self.args), self.kind)
        child.close()
        cancel_reader.close()
        self._cancel = cancel_writer
        deadline = time.monotonic() + START_TIMEOUT_S
        while not parent.poll(POLL_S):
            if not process.is_alive() or time.monotonic() > deadline:
                self.supervisor.kill(process)
                raise RenderProcessError(f"the {self.kind} process did not start (exit code {process.exitcode})")
        kind, _, value = parent.recv()
        if kind != "ready":
            self.supervisor.kill(process)
            raise RenderProcessError(f"the {self.kind} process could not start: {value}")
        self._process, self._conn, self.device = process, parent, value
        self.started_at = time.monotonic()
        log.info("%s process %s on %s", self.kind, process.pid, value.get("renderer"))

    def restart(self, reason: str = "") -> None:
        if reason:  # a restart an operator must be able to explain (a crash, a stop not answered)
            log.warning("%s process %s restarted: %s", self.kind, self._process.pid if self._process else None, reason)
        self.kill()
        self.restarts += 1
        self.start()

    def cancel(self, job_id: int) -> None:
        """Ask the process to stop `job_id` before its next pass (any thread; once per job, so the pipe
        never fills while the process is busy in a long pass)."""
        with self._cancel_lock:
            if self._cancelled == job_id:
                return
            self._cancelled = job_id
            conn = self._cancel
            if conn is not None:
                with contextlib.suppress(OSError, ValueError):
                    conn.send(job_id)

    def run(self, command: str, args: Any, deadline_s: float, stopping: Any = None) -> Any:
        """Run one job; returns its value (a :class:`Rendered` for renders).

        Raises RequestError for a bad request, RenderStopped when cancelled, RenderTimeout past
        `deadline_s`, RenderProcessError when the process died (it is restarted before this returns).
        `stopping()` says the server is shutting down: the job is abandoned and the process killed.
        """
        if not self.alive:
            self.restart("it was not running")
        assert self._conn is not None
        self._job_ids += 1
        job_id = self.current_job = self._job_ids
        started = time.monotonic()
        cancelled_at: float | None = None
        stopped_by = ""
        try:
            self._conn.send((job_id, command, args))
            while True:
                if self._conn.poll(POLL_S):
                    try:
                        answer = self._receive(job_id)
                    except RenderStopped:
                        if time.monotonic() - started > deadline_s:
                            raise RenderTimeout(f"the render took longer than {deadline_s:g} s and was stopped") \
                                from None
                        raise
                    if answer is not None:
                        return answer
                    continue
                now = time.monotonic()
                if stopping is not None and stopping():  # first: a process killed by the shutdown did not crash
                    self.kill()
                    raise ServerStopping("the server is stopping")
                if not self._process.is_alive():
                    code = self._process.exitcode
                    self.restart(f"it died (exit code {code})")
                    raise RenderProcessError(f"the {self.kind} process died (exit code {code}) and was restarted")
                if cancelled_at is None and (now - started > deadline_s or self._cancelled == job_id):
                    stopped_by = "its deadline" if now - started > deadline_s else "a cancel"
                    self.cancel(job_id)
                    cancelled_at = now
                if cancelled_at is not None and now - cancelled_at > CANCEL_GRACE_S:
                    self.restart(f"{command} not stopped {CANCEL_GRACE_S:g} s after {stopped_by}")
                    if now - started > deadline_s:
                        raise RenderTimeout(f"the render took longer than {deadline_s:g} s and was stopped")
                    raise RenderStopped("cancelled (the render process was restarted to stop it)")
        except (BrokenPipeError, EOFError, ConnectionResetError):
            if stopping is not None and stopping():  # the shutdown killed the child (its pipe's usual end)
                raise ServerStopping("the server is stopping") from None
            self._process.join(1)
            code = self._process.exitcode
            self.restart(f"its pipe broke (exit code {code})")
            raise RenderProcessError(f"the {self.kind} process died (exit code {code}) and was restarted") from None
        finally:
            self.current_job = None

    def _receive(self, job_id: int) -> Any:
        """One answer from the pipe; None when it belongs to an earlier job (drained)."""
        from renderer.errors import RequestError

        assert self._conn is not None
        kind, answered, value = self._conn.recv()
        if kind == "rendered":
            value.data = self._conn.recv_bytes()
        if answered != job_id:
            return None
        if kind in ("rendered", "value"):
            return value
        if kind == "cancelled":
            raise RenderStopped(value)
        if kind == "request_error":
            raise RequestError(*value)
        raise RenderFailed(value)

    def kill(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if self._cancel is not None:
            self._cancel.close()
            self._cancel = None
        if self._process is not None:
            self.supervisor.kill(self._process)
            self._process = None

    def stop(self, timeout: float = 2.0) -> None:
        """Ask the process to exit, and kill it if it does not within `timeout`."""
        if self._conn is not None and self.alive:
            with contextlib.suppress(BrokenPipeError, OSError):
                self._conn.send(None)
            self._process.join(timeout)
        self.kill()
