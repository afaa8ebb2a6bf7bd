"""The render process: a child process that owns the GL context and the renderer.

The web process never makes a GL call: a long render, a driver crash or an interpreter lock held
through a long GL call in this process cannot stall health checks, other clients or shutdown. It is
also the unit a multi-GPU host runs several of.

One job at a time goes over a pipe: ``(job_id, command, args)``; the answer is a small pickled
header and, for renders, the encoded image as one ``send_bytes`` message (JPEG, PNG or .npy bytes,
encoded here, so the image crosses the process boundary once, compressed where it can be).
Cancellation is a second, one-way pipe of job ids to stop, polled by the renderer between passes
(a pipe rather than shared memory: containers and chroots may have no writable /dev/shm). A
job past its deadline is cancelled, and if the process does not answer within a grace period (stuck
in one long GL call) it is killed; a killed or crashed process is started again for the next job.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import multiprocessing.connection
import signal
import threading
import time
from dataclasses import dataclass, field
from typing import Any

log = logging.getLogger(__name__)

START_TIMEOUT_S = 120.0
CANCEL_GRACE_S = 2.0  # after a cancel, how long the process gets to answer before it is killed
POLL_S = 0.02


class RenderProcessError(RuntimeError):
    """The render process died, was killed, or could not start; the job's frame is lost."""


class RenderTimeout(RenderProcessError):
    """A render ran past its deadline and was stopped."""


class RenderStopped(RuntimeError):
    """A job was cancelled (its client went away or sent newer controls) or the server is stopping."""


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


# -- the child --------------------------------------------------------------------------------------
class CancelInbox:
    """The child's end of the cancel pipe: the job ids asked to stop so far."""

    def __init__(self, conn: multiprocessing.connection.Connection) -> None:
        self.conn = conn
        self.ids: set[int] = set()

    def stopped(self, job_id: int) -> bool:
        while self.conn.poll():
            self.ids.add(self.conn.recv())
        return job_id in self.ids


def _child_main(conn: multiprocessing.connection.Connection, cancel_conn: multiprocessing.connection.Connection,
                timing: str) -> None:
    """The render process: build the renderer, then serve jobs until the pipe closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the web process's to handle
    try:
        from renderer.renderer import Renderer

        renderer = Renderer(timing=timing)
    except BaseException as exc:  # reported to the parent, which fails its start
        conn.send(("failed", 0, f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ready", 0, renderer.device))
    cancel = CancelInbox(cancel_conn)
    try:
        while True:
            try:
                message = conn.recv()
            except EOFError:
                return
            if message is None:
                return
            job_id, command, args = message
            _serve(conn, renderer, cancel, job_id, command, args)
    finally:
        renderer.release()


def _serve(conn: multiprocessing.connection.Connection, renderer: Any, cancel: CancelInbox, job_id: int,
           command: str, args: Any) -> None:
    from renderer.errors import RenderCancelled, RequestError

    try:
        if command == "render":
            request, output, accumulation = args
            reference = _reference_of(request) if accumulation is not None else None
            result = renderer.render(request, read_linear=output.format == "npy" or reference is not None,
                                     should_stop=lambda: cancel.stopped(job_id), accumulation=accumulation)
            if reference is not None:
                from renderer.metrics import compare

                result.info["metrics"] = {k: round(v, 5) for k, v in compare(result.linear, reference).items()}
                result.info["reference_spp"] = request.reference_spp
            raw = output.format == "jpeg"  # encoded by the worker, overlapping the next frame
            data = result.display.tobytes() if raw else _encode(result, output)
            conn.send(("rendered", job_id, Rendered(b"", request.width, request.height, result.timings.passes,
                                                    result.ran, result.frame_ms, result.info, raw=raw)))
            conn.send_bytes(data)
        elif command == "scene_defaults":
            conn.send(("value", job_id, renderer.scene_defaults(*args)))
        elif command == "pick":
            # A dict, never None: None is the parent's "an earlier job's answer" (see _receive).
            conn.send(("value", job_id, {"object": renderer.pick(*args)}))
        elif command == "sleep":  # tests: a job of known length, cancellable (or not, like one long GL call)
            seconds, cancellable = args
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                if cancellable and cancel.stopped(job_id):
                    raise RenderCancelled("stopped while sleeping")
                time.sleep(0.01)
            conn.send(("value", job_id, seconds))
        elif command == "crash":  # tests: a render process that dies mid-job
            import os

            os._exit(3)
        else:
            conn.send(("error", job_id, f"unknown command {command!r}"))
    except RenderCancelled as exc:
        conn.send(("cancelled", job_id, str(exc)))
    except RequestError as exc:
        conn.send(("request_error", job_id, (exc.field, exc.reason)))
    except Exception as exc:  # one bad job must not end the process
        log.exception("render job %s failed", job_id)
        conn.send(("error", job_id, f"{type(exc).__name__}: {exc}"))


_references: dict[str, Any] = {}


def _reference_of(request: Any) -> Any:
    """The cached reference image of the request's view, if one was path-traced (kept in memory)."""
    from renderer.methods import RADIANCE_VIEWS
    from renderer.reference import cache_key, find_cached

    if request.view not in RADIANCE_VIEWS:
        return None
    key = cache_key(request)
    if key not in _references:
        found = find_cached(request)
        if found is None:
            return None
        if len(_references) > 4:
            _references.pop(next(iter(_references)))
        _references[key] = found
    return _references[key][request.view]


def _encode(result: Any, output: Output) -> bytes:
    from server.encode import encode

    return encode(result, output.format, output.quality)


# -- the parent's handle ----------------------------------------------------------------------------
class RenderProcess:
    """The web process's handle on the render process: start, run one job, restart, stop.

    Used from one thread (the worker's scheduling thread); :meth:`cancel` may be called from any.
    """

    def __init__(self, timing: str = "query") -> None:
        self.timing = timing
        self._mp = multiprocessing.get_context("spawn")  # a fresh interpreter: no inherited GL or locks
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
        process = self._mp.Process(target=_child_main, args=(child, cancel_reader, self.timing), name="render",
                                   daemon=True)
        process.start()
        child.close()
        cancel_reader.close()
        self._cancel = cancel_writer
        deadline = time.monotonic() + START_TIMEOUT_S
        while not parent.poll(POLL_S):
            if not process.is_alive() or time.monotonic() > deadline:
                process.kill()
                raise RenderProcessError(f"the render process did not start (exit code {process.exitcode})")
        kind, _, value = parent.recv()
        if kind != "ready":
            process.join(5)
            raise RenderProcessError(f"the render process could not start: {value}")
        self._process, self._conn, self.device = process, parent, value
        log.info("render process %s on %s", process.pid, value.get("renderer"))

    def restart(self) -> None:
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
            self.restart()
        assert self._conn is not None
        self._job_ids += 1
        job_id = self.current_job = self._job_ids
        started = time.monotonic()
        cancelled_at: float | None = None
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
                if not self._process.is_alive():
                    code = self._process.exitcode
                    self.restart()
                    raise RenderProcessError(f"the render process died (exit code {code}) and was restarted")
                if stopping is not None and stopping():
                    self.kill()
                    raise RenderStopped("the server is stopping")
                if cancelled_at is None and (now - started > deadline_s or self._cancelled == job_id):
                    self.cancel(job_id)
                    cancelled_at = now
                if cancelled_at is not None and now - cancelled_at > CANCEL_GRACE_S:
                    self.restart()
                    if now - started > deadline_s:
                        raise RenderTimeout(f"the render took longer than {deadline_s:g} s and was stopped")
                    raise RenderStopped("cancelled (the render process was restarted to stop it)")
        except (BrokenPipeError, EOFError, ConnectionResetError):
            self._process.join(1)
            code = self._process.exitcode
            self.restart()
            raise RenderProcessError(f"the render process died (exit code {code}) and was restarted") from None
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
        raise RuntimeError(value)

    def kill(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if self._cancel is not None:
            self._cancel.close()
            self._cancel = None
        if self._process is not None:
            if self._process.is_alive():
                self._process.kill()
            self._process.join(5)
            self._process = None

    def stop(self, timeout: float = 2.0) -> None:
        """Ask the process to exit, and kill it if it does not within `timeout`."""
        if self._conn is not None and self.alive:
            with contextlib.suppress(BrokenPipeError, OSError):
                self._conn.send(None)
            self._process.join(timeout)
        self.kill()
