"""REST: ``POST /api/render`` (PNG, JPEG or linear .npy), ``GET /api/scenes``, ``GET /api/health``."""

from __future__ import annotations

import uuid
from typing import Any

import numpy as np
from fastapi import APIRouter, Depends, Request
from fastapi.responses import Response

from renderer.display import to_display
from renderer.methods import method
from renderer.request import RenderRequest, RequestError
from server.encode import MEDIA_TYPES, encode_jpeg, encode_npy, encode_png
from server.models import RenderRequestModel, request_fields
from server.reference_jobs import reference_components
from server.render_process import Output
from server.rendering import ERROR_REPLIES, render_for_client
from server.requests import build_request, check_geometry, scene_defaults
from server.state import AppState, get_state, get_worker
from server.worker import RenderWorker

router = APIRouter(prefix="/api")
ACCEPT_FORMATS = {"image/png": "png", "image/jpeg": "jpeg", "application/x-npy": "npy",
                  "application/octet-stream": "npy"}


def choose_format(explicit: str | None, accept: str | None) -> str:
    if explicit:
        return explicit
    for part in (accept or "").split(","):
        media = part.split(";")[0].strip().lower()
        if media in ACCEPT_FORMATS:
            return ACCEPT_FORMATS[media]
    return "png"


@router.post("/render", responses={200: {"content": {m: {} for m in MEDIA_TYPES.values()},
                                         "description": "the image"}, **ERROR_REPLIES})
async def render(body: RenderRequestModel, http: Request, state: AppState = Depends(get_state),
                 worker: RenderWorker = Depends(get_worker)) -> Response:
    """Render one image. The body is the renderer's request format plus ``format`` and ``quality``.
    A client that disconnects stops its render."""
    fmt = choose_format(body.format, http.headers.get("accept"))
    request = build_request(state, request_fields(body))
    await check_geometry(state, request)
    if method(request.method).path_traced:
        image = (await reference_components(state, request))[request.view]
        return Response(encode_linear(image, fmt, request, body.quality), media_type=MEDIA_TYPES[fmt])
    rendered = await render_for_client(state, worker, http, request, Output(fmt, body.quality))
    if rendered is None:
        return Response(status_code=499)  # the client went away; nobody reads this
    return Response(rendered.data, media_type=MEDIA_TYPES[fmt])


def encode_linear(image: np.ndarray, fmt: str, request: RenderRequest, quality: int) -> bytes:
    """A linear radiance image (the reference's) in the response format."""
    if fmt == "npy":
        return encode_npy(image)
    display = to_display(image, True, request.exposure, request.tone_map)
    return encode_jpeg(display, quality) if fmt == "jpeg" else encode_png(display)


@router.get("/scenes")
async def scenes(state: AppState = Depends(get_state)) -> dict[str, Any]:
    """Built-in scenes and scene files of the configured folders; send ``name`` as a request's scene.
    Each lists its ``objects`` (the names ``objects`` of a request can move), loading the scene in the
    render process the first time (then remembered)."""
    listing = state.scenes.listing()
    for entry in listing:
        try:
            defaults = await scene_defaults(state, state.scenes.resolve(str(entry["name"])), uuid.uuid4().hex)
            entry["objects"] = defaults.get("objects", [])
        except RequestError as exc:  # a file that does not load: listed, with why
            entry["objects"], entry["error"] = [], exc.reason
    return {"default": state.settings.default_scene, "scenes": listing}


@router.get("/health")
async def health(state: AppState = Depends(get_state), worker: RenderWorker = Depends(get_worker)) -> dict[str, Any]:
    """The server's state, answered from the web process alone (never waits on a render)."""
    return {**worker.status(), "streams": state.stream_count}
