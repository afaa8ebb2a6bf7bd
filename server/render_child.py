"""The children's side of server/render_process.py: the render process (the GL context and the
renderer) and the reference process (Mitsuba 3), each serving one job at a time from its pipe.

A scene's first load runs under a load deadline of its own (SIGALRM in this process's main thread,
which runs the jobs): a file too slow to parse is refused naming the scene, and the renderer is
free again, instead of the job running into the render deadline.
"""

from __future__ import annotations

import contextlib
import logging
import math
import multiprocessing.connection
import os
import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from server.render_process import Output, Rendered

log = logging.getLogger(__name__)
Connection = multiprocessing.connection.Connection


class CancelInbox:
    """The child's end of the cancel pipe: the job ids asked to stop so far."""

    def __init__(self, conn: Connection) -> None:
        self.conn = conn
        self.ids: set[int] = set()

    def stopped(self, job_id: int) -> bool:
        while self.conn.poll():
            self.ids.add(self.conn.recv())
        return job_id in self.ids


class SceneLoadTimeout(BaseException):
    """A scene load ran past its deadline (a BaseException: a loader's ``except Exception`` keeps it)."""


@contextlib.contextmanager
def load_deadline(seconds: float) -> Iterator[None]:
    """Raise :class:`SceneLoadTimeout` in the block after `seconds` (main thread only)."""
    def expire(signum: int, frame: Any) -> None:
        raise SceneLoadTimeout

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


Handler = Callable[[int, str, Any], bool]


def serve(conn: Connection, cancel: CancelInbox, handle: Handler) -> None:
    """Serve jobs until the pipe closes: `handle` answers its commands (True when it knew the command),
    the test commands and the errors of every job are answered here."""
    from renderer.errors import RenderCancelled, RequestError

    while True:
        try:
            message = conn.recv()
        except EOFError:
            return
        if message is None:
            return
        job_id, command, args = message
        try:
            if not handle(job_id, command, args) and not _test_command(conn, cancel, job_id, command, args):
                conn.send(("error", job_id, f"unknown command {command!r}"))
        except RenderCancelled as exc:
            conn.send(("cancelled", job_id, str(exc)))
        except RequestError as exc:
            conn.send(("request_error", job_id, (exc.field, exc.reason)))
        except Exception as exc:  # one bad job must not end the process
            log.exception("job %s failed", job_id)
            conn.send(("error", job_id, f"{type(exc).__name__}: {exc}"))


def _test_command(conn: Connection, cancel: CancelInbox, job_id: int, command: str, args: Any) -> bool:
    from renderer.errors import RenderCancelled

    if command == "sleep":  # tests: a job of known length, cancellable (or not, like one long GL call)
        seconds, cancellable = args
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if cancellable and cancel.stopped(job_id):
                raise RenderCancelled("stopped while sleeping")
            time.sleep(0.01)
        conn.send(("value", job_id, seconds))
        return True
    if command == "crash":  # tests: a process that dies mid-job
        import os

        os._exit(3)
    return False


# -- the render process -----------------------------------------------------------------------------
def render_main(conn: Connection, cancel_conn: Connection, timing: str, limits: Any,
                device_index: int | None = None) -> None:
    """The render process: build the renderer (on EGL device `device_index`, else the one
    renderer/core/gl.py chooses), then serve jobs until the pipe closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the web process's to handle
    if device_index is not None:  # this process's own device (ISM_RENDER_DEVICES): gl.py reads it
        os.environ["ISM_EGL_DEVICE"] = str(device_index)
        os.environ.pop("GLCONTEXT_DEVICE_INDEX", None)
    try:
        from renderer.renderer import Renderer
        from renderer.scenes.model import set_scene_limits

        set_scene_limits(limits)
        renderer = Renderer(timing=timing)
    except BaseException as exc:  # reported to the parent, which fails its start
        message = f"{type(exc).__name__}: {exc}"
        if device_index is not None:  # the operator set ISM_RENDER_DEVICES, not the variable gl.py reads
            message = message.replace(f"ISM_EGL_DEVICE={device_index}",
                                      f"ISM_RENDER_DEVICES names device {device_index}")
        conn.send(("failed", 0, message))
        return
    conn.send(("ready", 0, renderer.device))
    cancel = CancelInbox(cancel_conn)

    def handle(job_id: int, command: str, args: Any) -> bool:
        if command == "render":
            _render(conn, renderer, cancel, job_id, args)
        elif command == "scene_defaults":
            conn.send(("value", job_id, _scene_defaults(renderer, args[0], limits.load_s)))
        elif command == "pick":
            # A dict, never None: None is the parent's "an earlier job's answer" (see _receive).
            conn.send(("value", job_id, {"object": renderer.pick(*args)}))
        else:
            return False
        return True

    try:
        serve(conn, cancel, handle)
    finally:
        renderer.release()


def _scene_defaults(renderer: Any, source: str, load_s: float) -> dict[str, Any]:
    import trimesh  # noqa: F401 (imported once, outside the first scene's deadline)

    from renderer.errors import RequestError

    try:
        with load_deadline(load_s):
            return renderer.scene_defaults(source)  # type: ignore[no-any-return]
    except SceneLoadTimeout:
        raise RequestError("scene", f"{Path(source).name} takes longer than this server's {load_s:g} s to "
                                    "load (ISM_SCENE_LOAD_DEADLINE_S)") from None


def _render(conn: Connection, renderer: Any, cancel: CancelInbox, job_id: int, args: Any) -> None:
    request, output, accumulation, history = args
    reference = _reference_of(request) if accumulation is not None else None
    result = renderer.render(request, read_linear=output.format == "npy" or reference is not None,
                             should_stop=lambda: cancel.stopped(job_id), accumulation=accumulation,
                             history=history)
    if reference is not None:
        result.info["metrics"] = _metrics(result, reference, accumulation)
        result.info["reference_spp"] = request.reference_spp
    from renderer.display import unlit_hint

    unlit = unlit_hint(request.view, result.display, request.light_types, request.exposure)
    if unlit is not None:
        result.info["unlit"] = unlit
    raw = output.format == "jpeg"  # encoded by the worker, overlapping the next frame
    data = result.display.tobytes() if raw else _encode(result, output)
    conn.send(("rendered", job_id, Rendered(b"", request.width, request.height, result.timings.passes,
                                            result.ran, result.frame_ms, result.info, raw=raw)))
    conn.send_bytes(data)


_references: dict[str, Any] = {}
KEPT_REFERENCES = 4
_flips: dict[str, tuple[float, int]] = {}  # by accumulation: the last HDR-FLIP and its samples


def _keep(cache: dict[str, Any], key: str, value: Any) -> None:
    """`value` as the most recent entry of `cache` (insertion order), the oldest dropped past KEPT_REFERENCES."""
    cache.pop(key, None)
    while len(cache) >= KEPT_REFERENCES:
        cache.pop(next(iter(cache)))
    cache[key] = value


def _metrics(result: Any, reference: Any, accumulation: str) -> dict[str, float | None]:
    """A measured frame's metrics against its reference. HDR-FLIP costs about half a second at 512x512
    on a CPU, so it is taken at 1, 2, 4, 8, ... samples of a still view and carried, with the samples it
    was taken at (``flip_samples``), by the frames in between. Non-finite values are null."""
    from renderer.metrics import compare

    samples = int(result.info.get("samples", 1))
    fresh = samples & (samples - 1) == 0
    metrics: dict[str, float | None] = dict(compare(result.linear, reference, with_flip=fresh))
    if fresh:
        _keep(_flips, accumulation, (float(metrics["flip"] or 0.0), samples))
    if accumulation in _flips:
        metrics["flip"], metrics["flip_samples"] = _flips[accumulation]
    return {k: (round(v, 5) if v is not None and math.isfinite(v) else None) for k, v in metrics.items()}


def _reference_of(request: Any) -> Any:
    """The cached reference image of the request's view, if one was path-traced (kept in memory, the
    most recently used few; a disk hit marks the file used for the cache's LRU)."""
    from renderer.methods import RADIANCE_VIEWS
    from renderer.reference import cache_key, find_cached
    from server.reference_cache import touch

    if request.view not in RADIANCE_VIEWS:
        return None
    key = cache_key(request)
    found = _references.get(key)
    if found is None:
        found = find_cached(request)
        if found is None:
            return None
        touch(request)
    _keep(_references, key, found)  # the most recent last
    return found[request.view]


def _encode(result: Any, output: Output) -> bytes:
    from server.encode import encode

    return encode(result, output.format, output.quality)


# -- the reference process --------------------------------------------------------------------------
def reference_main(conn: Connection, cancel_conn: Connection, cache_dir: Path | None) -> None:
    """The reference process: path-trace requests with Mitsuba 3 (through the disk cache). Mitsuba is
    imported by the first job; a job is one long call, stopped by killing this process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    conn.send(("ready", 0, {"renderer": "Mitsuba 3 (path-traced reference)"}))

    def handle(job_id: int, command: str, args: Any) -> bool:
        if command != "reference":
            return False
        from renderer.reference import cached_components

        conn.send(("value", job_id, cached_components(args[0], None, cache_dir)))
        return True

    serve(conn, CancelInbox(cancel_conn), handle)
