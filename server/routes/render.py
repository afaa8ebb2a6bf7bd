"""REST: ``POST /api/render`` (PNG, JPEG or linear .npy), ``GET /api/scenes``."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from fastapi import APIRouter, Depends, HTTPException, Request
from fastapi.responses import Response

from renderer.display import radiance_display
from renderer.errors import RequestError
from renderer.methods import method
from renderer.request import RenderRequest
from server.encode import MEDIA_TYPES, encode_jpeg, encode_npy, encode_png
from server.models import RequestBody, request_fields
from server.reference_jobs import reference_components
from server.render_process import Output
from server.rendering import ERROR_REPLIES, Message, render_for_client, until_disconnected
from server.requests import build_request, check_geometry
from server.state import AppState, get_state, get_worker
from server.worker import RenderWorker

router = APIRouter(prefix="/api")
# The wildcards stand for the default, PNG.
ACCEPT_FORMATS = {"image/png": "png", "image/jpeg": "jpeg", "application/x-npy": "npy",
                  "application/octet-stream": "npy", "image/*": "png", "*/*": "png"}


def choose_format(explicit: str | None, accept: str | None) -> str:
    """The body's ``format``, else the Accept header's most preferred format (its q-values, ties in
    the header's order), else png. q=0 is "not this" (RFC 9110, 12.4.2): a header that refuses every
    format, PNG included, gets 406; one that names none of them gets PNG. A weight that is no number
    in [0, 1] is refused (400) rather than guessed."""
    if explicit:
        return explicit
    offers: list[tuple[float, int, str]] = []
    refused: set[str] = set()
    for order, part in enumerate((accept or "").split(",")):
        media, *parameters = (item.strip().lower() for item in part.split(";"))
        q = 1.0
        for parameter in parameters:
            name, _, value = parameter.partition("=")
            if name.strip() == "q":
                try:
                    q = float(value)
                except ValueError:
                    q = math.nan
                if not 0.0 <= q <= 1.0:  # NaN too
                    raise HTTPException(400, f"Accept: {part.strip()[:60]!r} has a weight that is not a number "
                                             "from 0 to 1")
        if media in ACCEPT_FORMATS:
            if q > 0.0:
                offers.append((-q, order, ACCEPT_FORMATS[media]))
            else:
                refused.add(ACCEPT_FORMATS[media])
    if offers:
        return min(offers)[2]
    if "png" in refused:
        raise HTTPException(406, "Accept refuses every format this endpoint has: image/png, image/jpeg, "
                                 "application/x-npy (or set the body's format)")
    return "png"


def check_encoding(http: Request, fmt: str, quality_set: bool) -> None:
    """Nothing of the encoding is silently ignored: no query parameters (the body holds every
    field), and ``quality`` only for JPEG."""
    for name in http.query_params:
        raise RequestError(name[:40], "POST /api/render reads no query parameters: send it as a field of the "
                                      "JSON body (format and quality too)")
    if quality_set and fmt != "jpeg":
        raise RequestError("quality", f"is the JPEG quality: it does not apply to {fmt} (set format: jpeg, or "
                                      "leave quality out)")


@router.post("/render", response_class=Response,
             responses={200: {"content": {m: {} for m in MEDIA_TYPES.values()}, "description": "the image"},
                        406: {"model": Message, "description": "the Accept header refuses every format"},
                        **ERROR_REPLIES})
async def render(body: RequestBody, http: Request, state: AppState = Depends(get_state),
                 worker: RenderWorker = Depends(get_worker)) -> Response:
    """Render one image. The body is the renderer's request format plus ``format`` and ``quality``.
    A client that disconnects stops its render."""
    fmt = choose_format(body.format, http.headers.get("accept"))
    check_encoding(http, fmt, "quality" in body.model_fields_set)
    request = build_request(state, request_fields(body))
    await check_geometry(state, request)
    if method(request.method).path_traced:
        components = await until_disconnected(http, reference_components(state, request))
        if components is None:
            return Response(status_code=499)  # the client went away: its reference is stopped
        image = components[request.view]
        return Response(encode_linear(image, fmt, request, body.quality), media_type=MEDIA_TYPES[fmt])
    rendered = await render_for_client(state, worker, http, request, Output(fmt, body.quality))
    if rendered is None:
        return Response(status_code=499)  # the client went away; nobody reads this
    unlit = rendered.info.get("unlit")  # a black frame with nothing lit says why (renderer/display.py)
    return Response(rendered.data, media_type=MEDIA_TYPES[fmt], headers={"X-ISM-Unlit": unlit} if unlit else None)


def encode_linear(image: np.ndarray, fmt: str, request: RenderRequest, quality: int) -> bytes:
    """A linear radiance image (the reference's) in the response format."""
    if fmt == "npy":
        return encode_npy(image)
    display = radiance_display(image, request)
    return encode_jpeg(display, quality) if fmt == "jpeg" else encode_png(display)


@router.get("/scenes")
async def scenes(state: AppState = Depends(get_state), worker: RenderWorker = Depends(get_worker)) -> dict[str, Any]:
    """Built-in scenes and scene files of the configured folders; send ``name`` as a request's scene.
    Never waits on a load: each scene has its ``status`` (``ready`` with its ``objects``, the names
    ``objects`` of a request can move; ``failed`` with its ``error``; ``loading``; ``unloaded``), and
    the scenes not known yet start loading in the render process, one at a time (then remembered)."""
    assert state.scene_loads is not None
    listing = state.scenes.listing()
    sources = [state.scenes.resolve(str(entry["name"])) for entry in listing]
    for entry, source in zip(listing, sources, strict=True):
        entry.update(state.scene_loads.describe(source))
    state.scene_loads.load_in_background(worker, sources)
    return {"default": state.settings.default_scene, "scenes": listing}

