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
import time

import numpy as np

from renderer.display import to_display
from renderer.methods import PATH_TRACED, method
from renderer.request import RenderRequest, RequestError
from server.encode import encode_jpeg
from server.reference_jobs import reference_components
from server.render_process import Rendered
from server.state import AppState
from server.stream.accumulation import Accumulation
from server.stream.protocol import encode_message, error_message

PREVIEW_SPP = 4  # samples per pixel of a drag's frames
CHUNK_SPP = 16  # samples per pixel of each chunk of a still view


def path_traced(name: str) -> bool:
    """Frames of the method `name` are path traced here, not rendered by the render process."""
    return method(name).kind == PATH_TRACED


def chunk_request(request: RenderRequest, samples: int, preview: bool) -> RenderRequest:
    """The request of the next chunk of a view that has `samples` per pixel so far."""
    spp = PREVIEW_SPP if preview else min(CHUNK_SPP, request.reference_spp)
    chunk = 0 if preview else samples // CHUNK_SPP
    return request.with_overrides(reference_spp=spp, seed=(request.seed * 1009 + chunk) % 2**31)


class ProgressiveReference:
    """The running mean of one stream's path-traced chunks: chunk images x their spp, summed."""

    def __init__(self, state: AppState) -> None:
        self.state = state
        self.sum: np.ndarray | None = None

    async def frame(self, request: RenderRequest, quality: int, accumulation: Accumulation | None) -> Rendered:
        """One chunk path traced, added to the view's mean unless `accumulation` is None (a preview)
        or its view changed meanwhile, and encoded off the event loop."""
        started = time.perf_counter()
        generation = accumulation.generation if accumulation is not None else None
        image = (await reference_components(self.state, request))[request.view].astype(np.float64)
        spp = request.reference_spp
        if accumulation is not None and generation == accumulation.generation:
            if accumulation.samples == 0 or self.sum is None:
                self.sum = np.zeros_like(image)
            self.sum += image * spp
            accumulation.samples += spp
            image = self.sum / accumulation.samples
            spp = accumulation.samples
        display = to_display(image.astype(np.float32), True, request.exposure, request.tone_map)
        jpeg = await asyncio.to_thread(encode_jpeg, display, quality)
        return Rendered(jpeg, request.width, request.height, {}, ["reference"], (time.perf_counter() - started) * 1e3,
                        {"samples": spp, "reference_spp": spp})


class ViewReference:
    """The reference of a stream's current view, path traced in the background on request."""

    def __init__(self, state: AppState) -> None:
        self.state = state
        self.task: asyncio.Future | None = None
        self.request: RenderRequest | None = None

    def start(self, request: RenderRequest) -> None:
        """Path-trace `request` (an earlier one still running is cancelled)."""
        if self.task is not None and not self.task.done():
            self.task.cancel()
        self.task = asyncio.ensure_future(reference_components(self.state, request))
        self.task.add_done_callback(lambda f: f.cancelled() or f.exception())
        self.request = request

    def finish(self) -> tuple[bool, str]:
        """Whether the finished reference exists, and the message that tells the client."""
        task, self.task = self.task, None
        assert task is not None
        try:
            task.result()
        except Exception as exc:
            field = exc.field if isinstance(exc, RequestError) else "reference"
            return False, error_message(field, f"reference failed: {exc}")
        spp = self.request.reference_spp if self.request else None
        return True, encode_message("reference", status="ready", reference_spp=spp)
