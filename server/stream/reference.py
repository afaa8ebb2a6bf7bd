"""The stream's path-traced frames and references, in the reference pool (never the render process,
never the event loop).

- A frame of a path-traced method (the ``reference`` method) is one chunk of samples per pixel with
  its own seed, path traced as a short job (a drag waits for at most one chunk) and averaged here with
  the earlier chunks of the same view (:class:`ProgressiveReference`): the reference converges while
  the view stays, as the raster path's accumulation does, and counts its samples the same way.
- The ``reference`` control path-traces the current view in the background (:class:`ViewReference`):
  once it exists, the render process finds it in the reference cache and the frames carry metrics.
"""

from __future__ import annotations

import asyncio
import math
import time
from typing import Any

import numpy as np

from renderer.display import radiance_display
from renderer.methods import PATH_TRACED, method
from renderer.reference import SEED_STRIDE
from renderer.request import FIELDS, RenderRequest, RequestError
from server.encode import encode_jpeg
from server.reference_jobs import reference_components
from server.render_process import Rendered
from server.state import AppState
from server.stream.accumulation import Accumulation
from server.stream.protocol import MIN_FITTED_SPP, encode_message

PREVIEW_SPP = 4  # samples per pixel of a drag's frames
CHUNK_SPP = 16  # samples per pixel of a still view's chunks, once it has as many


def path_traced(name: str) -> bool:
    """Frames of the method `name` are path traced here, not rendered by the render process."""
    return method(name).kind == PATH_TRACED


def fit_paths(fields: dict[str, Any], max_paths: float) -> None:
    """A path-traced view's `fields` (width, height, reference_spp) made to fit the server's path
    budget by the largest frame of the same shape that does (16 pixels a side at least): the page
    shows it scaled, instead of a refusal; the samples per pixel stay as asked."""
    width, height = int(fields.get("width", 512)), int(fields.get("height", 512))
    spp = int(fields.get("reference_spp") or FIELDS["reference_spp"].default)
    if width * height * spp <= max_paths:
        return
    scale = math.sqrt(max_paths / (width * height * spp))
    fields["width"], fields["height"] = max(16, int(width * scale + 1e-9)), max(16, int(height * scale + 1e-9))


def fit_reference_spp(request: RenderRequest, max_paths: float) -> RenderRequest:
    """The reference a view is measured against, at the view's own size (the metrics are per pixel), with
    fewer samples per pixel where the path budget asks for it (Fit's 640x640 gets 163 of 256 spp under
    the default 2^26 paths). Under MIN_FITTED_SPP it stays as asked and is refused, naming the budget.
    The page fits its error view's request the same way (web/js/store.js: fittedReferenceSpp)."""
    spp = min(request.reference_spp, int(max_paths // (request.width * request.height)))
    return request.with_overrides(reference_spp=spp) if MIN_FITTED_SPP <= spp < request.reference_spp else request


def chunk_request(request: RenderRequest, samples: int, preview: bool) -> RenderRequest:
    """The request of the next chunk of a view that has `samples` per pixel so far.

    A still view's chunks double from 1 spp up to CHUNK_SPP (1, 1, 2, 4, 8, 16, 16, ...), as the raster
    path's samples do, and the last one stops at ``reference_spp``: the first path-traced frame shows
    in a sixteenth of a whole chunk's time (Cornell at 640x640 on two cores: 16 spp took 5.3 s, and
    the last raster frame stood under the new method until then). The chunk of samples [s, s + n) is
    seeded seed * 1009 + SEED_STRIDE * s: split on workers, its parts take the seeds SEED_STRIDE apart
    after it (renderer/reference.py: split_plan), so no two samples of a view share a seed."""
    if preview:
        spp, start = PREVIEW_SPP, 0
    else:
        spp, start = max(1, min(CHUNK_SPP, samples, request.reference_spp - samples)), samples
    return request.with_overrides(reference_spp=spp, seed=(request.seed * 1009 + SEED_STRIDE * start) % 2**31)


class ProgressiveReference:
    """The running mean of one stream's path-traced chunks: chunk images x their spp, summed."""

    def __init__(self, state: AppState) -> None:
        self.state = state
        self.sum: np.ndarray | None = None
        self.count = 0  # the samples per pixel in `sum`
        self.before: tuple[np.ndarray, int] | None = None  # `sum` and `count` before the last chunk

    async def frame(self, request: RenderRequest, quality: int, accumulation: Accumulation | None,
                    scene_info: dict[str, Any] | None = None) -> Rendered:
        """One chunk path traced, added to the view's mean unless `accumulation` is None (a preview)
        or its view changed meanwhile, and encoded off the event loop; `scene_info` (credits, objects,
        light presets) goes into its info as the render process's frames carry it."""
        started = time.perf_counter()
        generation = accumulation.generation if accumulation is not None else None
        image = (await reference_components(self.state, request))[request.view].astype(np.float64)
        spp = request.reference_spp
        if accumulation is not None and generation == accumulation.generation:
            # A cancel while a chunk was encoded rolls the count back to the frame shown, with that chunk
            # already in the sum; this chunk's seeds follow the count, so the sum goes back to match it.
            if self.count != accumulation.samples and self.before and self.before[1] == accumulation.samples:
                self.sum, self.count = self.before  # (one chunk is in flight at a time)
            if accumulation.samples == 0 or self.sum is None or self.count != accumulation.samples:
                self.sum, self.count, accumulation.samples = np.zeros_like(image), 0, 0
            self.before = (self.sum.copy(), self.count)
            self.sum += image * spp
            accumulation.samples += spp
            self.count = accumulation.samples
            image = self.sum / accumulation.samples
            spp = accumulation.samples
        display = radiance_display(image.astype(np.float32), request)
        jpeg = await asyncio.to_thread(encode_jpeg, display, quality)
        return Rendered(jpeg, request.width, request.height, {}, ["reference"], (time.perf_counter() - started) * 1e3,
                        {**(scene_info or {}), "samples": spp, "reference_spp": spp})


class ViewReference:
    """The reference of a stream's current view, path traced in the background on request: it says
    when it starts (``started``, with an estimate), when it is ready or failed (``reference``, status
    ``ready`` or ``failed``), and can be cancelled (status ``cancelled``) (the page then
    stops waiting; a Mitsuba job already running in the pool finishes there and fills the cache)."""

    paths_per_s: float | None = None  # measured on the last reference that took a while (all streams)

    def __init__(self, state: AppState) -> None:
        self.state = state
        self.task: asyncio.Future | None = None
        self.request: RenderRequest | None = None
        self.started = 0.0

    def start(self, request: RenderRequest) -> str:
        """Path-trace `request`'s reference, with the samples per pixel the path budget allows
        (fit_reference_spp; an earlier one still running is cancelled); the message that says so."""
        request = fit_reference_spp(request, self.state.settings.max_reference_paths)
        self.cancel()
        self.task = asyncio.ensure_future(reference_components(self.state, request))
        self.task.add_done_callback(lambda f: f.cancelled() or f.exception())
        self.request = request
        self.started = time.perf_counter()
        paths = request.width * request.height * request.reference_spp
        rate = ViewReference.paths_per_s
        return encode_message("started", job="reference", reference_spp=request.reference_spp,
                              width=request.width, height=request.height, paths=paths,
                              estimate_s=round(paths / rate, 1) if rate else None)

    def cancel(self) -> str | None:
        """Stop waiting for the reference in progress; the message that says so (None: none ran)."""
        if self.task is None or self.task.done():
            return None
        self.task.cancel()
        self.task = None
        return encode_message("reference", status="cancelled")

    def finish(self) -> tuple[bool, str]:
        """Whether the finished reference exists, and the message that tells the client."""
        task, self.task = self.task, None
        assert task is not None
        try:
            task.result()
        except Exception as exc:
            field = exc.field if isinstance(exc, RequestError) else "reference"
            return False, encode_message("reference", status="failed", field=field, message=f"reference failed: {exc}")
        elapsed = time.perf_counter() - self.started
        request = self.request
        if request is not None and elapsed > 1.0:  # path traced here, not found in the cache
            ViewReference.paths_per_s = request.width * request.height * request.reference_spp / elapsed
        spp = request.reference_spp if request else None
        return True, encode_message("reference", status="ready", reference_spp=spp,
                                    elapsed_s=round(elapsed, 1))
