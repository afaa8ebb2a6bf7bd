"""``POST /api/compare``: a request's image against its path-traced reference, component by component.

The body is a render request (method ism, ir or rsm). The reply gives, for ``final``, ``direct`` and
``indirect``, the relative RMSE at full resolution and after a 4x box filter and the mean ratio
(renderer/metrics.py), with the time each side took. ``?image=final`` (or direct, indirect) returns
the false-colour error view of that component as a PNG instead (blue darker, red brighter than the
reference, saturating at ``error_view_scale`` of its mean).
"""

from __future__ import annotations

import asyncio
import io
import time
from typing import Any, Literal

import numpy as np
from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import Response

from renderer.methods import RADIANCE_VIEWS, method
from renderer.metrics import ERROR_VIEW_SCALE, compare, error_view
from renderer.request import RequestError
from server.cost import check_reference_cost
from server.encode import encode_png
from server.models import RequestBody, request_fields
from server.reference_jobs import reference_components
from server.render_process import Output
from server.rendering import ERROR_REPLIES, render_for_client, until_disconnected
from server.requests import build_request, check_geometry
from server.state import AppState, get_state, get_worker
from server.worker import RenderWorker

router = APIRouter(prefix="/api")


@router.post("/compare", responses={200: {"content": {"application/json": {}, "image/png": {}},
                                          "description": "metrics per component, or the error view"},
                                    **ERROR_REPLIES})
async def compare_with_reference(
    body: RequestBody, http: Request, image: Literal["final", "direct", "indirect"] | None = Query(None),
    state: AppState = Depends(get_state), worker: RenderWorker = Depends(get_worker),
) -> Any:
    """The request against its Mitsuba 3 reference (cached on disk once rendered)."""
    request = build_request(state, request_fields(body))
    if method(request.method).path_traced:
        raise RequestError("method", "compare a rasterised method (ism, ir or rsm) with the reference")
    check_reference_cost(request, state.settings)  # priced like the reference method, before anything runs
    await check_geometry(state, request)
    started = time.perf_counter()
    reference_task = asyncio.ensure_future(reference_components(state, request))
    reference_task.add_done_callback(lambda task: task.cancelled() or task.exception())
    try:
        ours: dict[str, np.ndarray] = {}
        for view in RADIANCE_VIEWS:  # after the first, only the present pass reruns
            rendered = await render_for_client(state, worker, http, request.with_overrides(view=view),
                                               Output("npy"))
            if rendered is None:
                return Response(status_code=499)
            ours[view] = np.load(io.BytesIO(rendered.data))
        rendered_ms = (time.perf_counter() - started) * 1e3
        references = await until_disconnected(http, reference_task)
        if references is None:
            return Response(status_code=499)  # the client went away: its reference is stopped
    finally:
        reference_task.cancel()  # a compare that failed or was left stops its reference (no-op when done)
    if image is not None:
        return Response(encode_png(error_view(ours[image], references[image])), media_type="image/png")
    return {
        "method": request.method, "samples": request.samples, "vpl_count": request.vpl_count,
        "reference_spp": request.reference_spp, "width": request.width, "height": request.height,
        "render_ms": round(rendered_ms, 1), "error_view_scale": ERROR_VIEW_SCALE,
        "components": {view: {k: round(v, 5) for k, v in compare(ours[view], references[view]).items()}
                       for view in RADIANCE_VIEWS},
    }
