"""Rendering on a Dask cluster: the client side (a local cluster or an existing scheduler) and the worker
side (one renderer per worker process, built there on first use).

Requests travel to workers as plain JSON data (``RenderRequest.to_dict()``) and are parsed again there;
results come back as numpy arrays and dicts. Nothing GL is ever pickled: each worker process builds its
own :class:`~renderer.renderer.Renderer` lazily, on a thread of its own that owns the GL context (one
thread per context, as the renderer asks, whatever thread Dask runs a task on). The same
:func:`render_case` runs in this process for a serial sweep, so both paths render the same way.

A *device* is an EGL device as :func:`renderer.core.gl.egl_devices` lists it: the GPUs
(:func:`renderer.core.gl.gpu_devices`: the CUDA ones, else other hardware devices) when there are any,
else the one the context would choose (here llvmpipe, one device). ``ISM_EGL_DEVICE`` set: that one.
A local cluster pins worker k to device k mod #devices through a :class:`DevicePlugin`; workers of an
existing scheduler use their own ``ISM_EGL_DEVICE``.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
from collections.abc import Iterator, Mapping
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

try:  # the cluster extra: the serial path and the worker-side renderer need no Dask
    from distributed import WorkerPlugin
except ImportError:  # pragma: no cover - without dask[distributed]
    WorkerPlugin = object  # type: ignore[misc,assignment]

log = logging.getLogger(__name__)
COMPONENTS = ("final", "direct", "indirect")  # the views a path-traced reference has


def render_devices(environ: Mapping[str, str] = os.environ) -> list[int]:
    """The EGL device indices to put one worker on each (see the module docstring)."""
    from renderer.core.gl import choose_device, egl_devices, gpu_devices, requested_device

    requested = requested_device(environ)
    if requested is not None:
        return [requested]
    devices = egl_devices()
    return [d.index for d in gpu_devices(devices)] or [choose_device(devices).index]


def worker_count(workers: int | str) -> int:
    """``auto``: one worker per device; else the number itself (0: serial, in this process)."""
    if workers == "auto":
        return len(render_devices())
    try:
        return int(workers)
    except ValueError:
        raise ValueError(f"--workers must be a number of workers or auto, not {workers!r}") from None


class DevicePlugin(WorkerPlugin):
    """Pins each worker of a local cluster (named 0, 1, ...) to an EGL device, round robin; it runs again
    on a worker that the nanny restarts, so the pinning survives a crash."""

    name = "ism-render-device"

    def __init__(self, devices: list[int]) -> None:
        self.devices = list(devices)

    def setup(self, worker: Any) -> None:
        try:
            position = int(worker.name)
        except (TypeError, ValueError):
            position = 0
        set_device(self.devices[position % len(self.devices)])


@contextmanager
def open_client(workers: int = 0, scheduler: str | None = None) -> Iterator[Any]:
    """A Dask client: of `scheduler` (an address like ``tcp://host:8786``), or of a new local cluster
    of `workers` processes with one thread each, or None for `workers` 0 (render in this process)."""
    if scheduler is None and workers <= 0:
        yield None
        return
    from distributed import Client, LocalCluster

    if scheduler is not None:
        client = Client(scheduler, timeout="30s")
        try:
            yield client
        finally:
            client.close()
        return
    # The scheduler's HTTP routes on a free local port: without an address they take 8787 on every interface.
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        client.register_plugin(DevicePlugin(render_devices()))
        client.wait_for_workers(workers)
        yield client


# -- the worker side ----------------------------------------------------------------------------------
_STATE: dict[str, Any] = {"device": None, "renderer": None, "timing": None, "thread": None}
_LOCK = threading.Lock()


def set_device(index: int | None) -> None:
    """The EGL device this process's renderer is to use (before it is built)."""
    _STATE["device"] = index


def _render_thread() -> ThreadPoolExecutor:
    with _LOCK:
        if _STATE["thread"] is None:
            _STATE["thread"] = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ism-gl")
        return _STATE["thread"]


def _renderer(timing: str) -> Any:
    """This process's renderer (built on the GL thread at the first call; again if `timing` changes)."""
    if _STATE["renderer"] is None or _STATE["timing"] != timing:
        from renderer.core.gl import create_context
        from renderer.renderer import Renderer

        if _STATE["renderer"] is not None:
            _STATE["renderer"].release()
        environ = dict(os.environ)
        if _STATE["device"] is not None:
            environ["ISM_EGL_DEVICE"] = str(_STATE["device"])
            environ.pop("GLCONTEXT_DEVICE_INDEX", None)
        _STATE["renderer"] = Renderer(create_context(environ), timing=timing)
        _STATE["timing"] = timing
    return _STATE["renderer"]


def release_renderer() -> None:
    """Release this process's renderer and its GL thread (a serial sweep's end)."""
    thread = _STATE["thread"]
    if thread is None:
        return
    if _STATE["renderer"] is not None:
        thread.submit(_STATE["renderer"].release).result()
    thread.shutdown()
    _STATE.update(renderer=None, timing=None, thread=None)


def _rasterise(request: Any, warmup: int, timing: str) -> dict[str, Any]:
    """On the GL thread: the case from scratch (every pass reruns, whatever this worker rendered before,
    so neither its image nor its timings depend on the schedule)."""
    renderer = _renderer(timing)
    for _ in range(warmup):
        renderer.render(request, read_linear=False)
    renderer.invalidate()
    result = renderer.render(request, read_linear=True)
    return {"linear": result.linear, "display": result.display, "frame_ms": result.frame_ms,
            "total_ms": result.timings.total_ms, "passes": dict(result.timings.passes),
            "device": renderer.device["renderer"]}


def _path_trace(request: Any, cache_dir: str | None) -> dict[str, Any]:
    """The reference method as a case: Mitsuba 3 (no GL), through the disk cache unless it is None."""
    from renderer.display import radiance_display
    from renderer.reference import cached_components, choose_variant

    start = time.perf_counter()
    linear = cached_components(request, cache_dir=Path(cache_dir) if cache_dir else None)[request.view]
    elapsed = (time.perf_counter() - start) * 1e3
    return {"linear": linear, "display": radiance_display(linear, request),
            "frame_ms": elapsed, "total_ms": elapsed, "passes": {}, "device": f"Mitsuba 3 {choose_variant()}"}


def render_case(payload: dict[str, Any], reference: dict[str, np.ndarray] | None = None) -> dict[str, Any]:
    """Render one sweep case where this runs (a Dask worker, or this process), and measure it.

    `payload`: ``request`` (JSON data), ``base_dir``, ``warmup``, ``timing``, ``cache_dir`` (of the
    reference method's images). `reference`: the path-traced components to measure the view against.
    Returns ``linear`` (H, W, 3) float32, ``display`` (H, W, 3) uint8, ``frame_ms``, ``total_ms``,
    ``passes``, ``metrics`` (or None), ``device`` and ``worker``; or ``error`` for a request this
    renderer refuses (a bound of the device) or a frame it refused (non-finite values)."""
    from renderer.errors import NonFiniteImage
    from renderer.methods import method
    from renderer.metrics import compare, finite_metrics
    from renderer.request import RequestError, parse_request

    worker = f"{socket.gethostname()}:{os.getpid()}"
    try:
        request = parse_request(payload["request"], base_dir=payload.get("base_dir"))
        if method(request.method).path_traced:
            out = _path_trace(request, payload.get("cache_dir"))
        else:
            out = _render_thread().submit(_rasterise, request, int(payload.get("warmup", 0)),
                                          payload.get("timing", "auto")).result()
    except (RequestError, NonFiniteImage) as exc:
        return {"error": str(exc), "worker": worker}
    out["worker"] = worker
    out["metrics"] = None
    if reference is not None and request.view in reference:
        out["metrics"] = finite_metrics(compare(out["linear"], reference[request.view], with_flip=True))
    return out
