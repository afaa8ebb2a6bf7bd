"""``POST /api/compare``: a request's image against its path-traced reference, component by component.

The body is a render request (method ism, ir or rsm). The reply gives, for ``final``, ``direct`` and
``indirect``, the relative RMSE at full resolution and after a 4x box filter, the mean ratio and the
HDR-FLIP mean (renderer/metrics.py), with the time each side took; a metric that is not defined (a
black reference has no relative error) is null, never a non-finite number. ``?image=final`` (or
direct, indirect) returns that component's error view as a PNG instead: the false-colour relative error
(``error=relative``, the default: blue darker, red brighter than the reference, saturating at
``error_view_scale`` of its mean) or the HDR-FLIP map (``error=flip``: FLIP's magma scale, black where a
viewer sees no difference, light yellow where the most).

HDR-FLIP runs in a short-lived process of its own (``python -m renderer.metrics``, at most
FLIP_PROCESSES at once): flip-evaluator holds the interpreter lock for its whole run, which in this
process would stall the event loop. It is killed when its client leaves or its time runs out.
"""

from __future__ import annotations

import asyncio
import io
import logging
import os
import sys
import time
from pathlib import Path
from typing import Any, Literal

import numpy as np
from fastapi import APIRouter, Depends, HTTPException, Query, Request
from fastapi.responses import Response

from renderer.errors import quote
from renderer.methods import RADIANCE_VIEWS, method
from renderer.metrics import ERROR_VIEW_SCALE, compare, error_view, finite_metric, finite_metrics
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
log = logging.getLogger(__name__)
DIGITS = 5  # the reply's metrics are rounded to this many decimals
FLIP_PROCESSES = 2  # HDR-FLIP processes at once (each uses a CPU core for about a second at 512x512)
PROJECT_ROOT = Path(__file__).resolve().parents[2]  # where the renderer package is, for the child


async def flip_in_child(http: Request, pairs: dict[str, tuple[np.ndarray, np.ndarray]], maps: bool,
                        deadline_s: float) -> dict[str, np.ndarray]:
    """HDR-FLIP of each (image, reference) pair in a process of its own: ``flip.<name>`` means and, with
    `maps`, ``map.<name>`` magma views (renderer.metrics.main). Cancelling the caller kills it."""
    slots = getattr(http.app.state, "flip_slots", None)
    if slots is None:
        slots = http.app.state.flip_slots = asyncio.Semaphore(FLIP_PROCESSES)
    arrays: dict[str, Any] = {f"{side}.{name}": array for name, pair in pairs.items()
                              for side, array in zip(("image", "reference"), pair, strict=True)}
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    path = os.pathsep.join(filter(None, [str(PROJECT_ROOT), os.environ.get("PYTHONPATH")]))
    async with slots:
        child = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "renderer.metrics", *(["--maps"] if maps else []), stdin=asyncio.subprocess.PIPE,
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE, env={**os.environ, "PYTHONPATH": path})
        try:
            out, err = await asyncio.wait_for(child.communicate(buffer.getvalue()), deadline_s)
        except BaseException:  # cancelled (the client left) or over its deadline
            child.kill()
            await child.wait()
            raise
    if child.returncode != 0:
        raise RuntimeError(f"HDR-FLIP exited with {child.returncode}: {err.decode(errors='replace')[-300:]}")
    with np.load(io.BytesIO(out), allow_pickle=False) as data:
        return {key: data[key] for key in data.files}


QUERY_PARAMETERS = ("image", "error")


@router.post("/compare", responses={200: {"content": {"application/json": {}, "image/png": {}},
                                          "description": "metrics per component, or the error view"},
                                    **ERROR_REPLIES})
async def compare_with_reference(
    body: RequestBody, http: Request, image: Literal["final", "direct", "indirect"] | None = Query(None),
    error: Literal["relative", "flip"] | None = Query(None, description=(
        "the error view's measure (with image): the relative error's false colour (the default), or the "
        "HDR-FLIP map")),
    state: AppState = Depends(get_state), worker: RenderWorker = Depends(get_worker),
) -> Any:
    """The request against its Mitsuba 3 reference (cached on disk once rendered)."""
    # What this endpoint cannot honour is refused, not ignored: it measures the three radiance views
    # and answers JSON, or with `image` that view's error view as a PNG; a misspelt ?image= would
    # have turned the PNG asked for into JSON.
    for name in http.query_params:
        if name not in QUERY_PARAMETERS:
            # loc ["query", name], as pydantic's own errors of ?image= and ?error= have it
            raise RequestError(f"query.{name[:40]}", f"POST /api/compare reads only "
                                                     f"?{' and ?'.join(QUERY_PARAMETERS)}: send the request's "
                                                     "fields in the JSON body")
    for name in ("format", "quality"):
        if name in body.model_fields_set:
            raise RequestError(name, "POST /api/compare answers JSON, or with ?image= a PNG error view: "
                                     "leave out format and quality")
    view = getattr(body, "view", None)
    if "view" in body.model_fields_set and view not in RADIANCE_VIEWS:
        raise RequestError("view", f"POST /api/compare measures {', '.join(RADIANCE_VIEWS)} (?image= picks "
                                   f"one for the error view), not {quote(view)}")
    if error is not None and image is None:
        raise RequestError("query.error", "picks the error view's measure: give it with ?image= (the JSON "
                                          "reply has every measure)")
    error = error or "relative"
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
    if image is not None and error == "relative":
        return Response(encode_png(error_view(ours[image], references[image])), media_type="image/png")
    views = [image] if image is not None else list(RADIANCE_VIEWS)
    flip_started = time.perf_counter()
    try:
        flip = await until_disconnected(http, flip_in_child(
            http, {view: (ours[view], references[view]) for view in views}, image is not None,
            state.settings.render_deadline_s))
    except (RuntimeError, TimeoutError) as exc:
        log.warning("HDR-FLIP failed: %s", exc)
        if image is not None:
            raise HTTPException(status_code=503, detail="the HDR-FLIP map could not be computed") from None
        flip = {}
    if flip is None:
        return Response(status_code=499)
    if image is not None:
        return Response(encode_png(flip[f"map.{image}"]), media_type="image/png")
    components = {}
    for view in RADIANCE_VIEWS:
        metrics = finite_metrics(compare(ours[view], references[view]), DIGITS)
        metrics["flip"] = finite_metric(float(flip[f"flip.{view}"]), DIGITS) if f"flip.{view}" in flip else None
        components[view] = metrics
    return {
        "method": request.method, "samples": request.samples, "vpl_count": request.vpl_count,
        "reference_spp": request.reference_spp, "width": request.width, "height": request.height,
        "render_ms": round(rendered_ms, 1), "flip_ms": round((time.perf_counter() - flip_started) * 1e3, 1),
        "error_view_scale": ERROR_VIEW_SCALE, "components": components,
    }
