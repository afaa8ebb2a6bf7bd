"""REST: ``POST /api/render`` (PNG, JPEG or linear .npy), ``GET /api/scenes``, ``GET /api/health``."""

from __future__ import annotations

import asyncio
import uuid
from typing import Any

from fastapi import APIRouter, Depends, HTTPException, Request
from fastapi.responses import Response

from renderer.request import RequestError
from server.encode import MEDIA_TYPES, encode
from server.models import RenderRequestModel, request_fields
from server.requests import build_request
from server.state import AppState, get_state, get_worker
from server.worker import QueueFull, RenderWorker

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


@router.post("/render", responses={200: {"content": {m: {} for m in MEDIA_TYPES.values()}}})
async def render(body: RenderRequestModel, http: Request, state: AppState = Depends(get_state),
                 worker: RenderWorker = Depends(get_worker)) -> Response:
    """Render one image. The body is the renderer's request format plus ``format`` and ``quality``."""
    fmt = choose_format(body.format, http.headers.get("accept"))
    request = build_request(state, request_fields(body))
    try:
        future = worker.submit(f"rest:{uuid.uuid4().hex}", request, lambda r: encode(r, fmt, body.quality),
                               read_linear=fmt == "npy", rest=True)
    except QueueFull as exc:
        raise HTTPException(status_code=503, detail=str(exc)) from None
    try:
        payload = await asyncio.wrap_future(future)
    except RequestError:
        raise
    except Exception as exc:
        raise HTTPException(status_code=500, detail=f"render failed: {exc}") from None
    return Response(payload, media_type=MEDIA_TYPES[fmt])


@router.get("/scenes")
async def scenes(state: AppState = Depends(get_state)) -> dict[str, Any]:
    """Built-in scenes and scene files of the configured folders; send ``name`` as a request's scene."""
    return {"default": state.settings.default_scene, "scenes": state.scenes.listing()}


@router.get("/health")
async def health(state: AppState = Depends(get_state), worker: RenderWorker = Depends(get_worker)) -> dict[str, Any]:
    return {"status": "ok" if worker.alive else "down", "device": worker.device, "waiting": worker.waiting(),
            "frames_rendered": worker.frames_rendered, "streams": state.stream_count}
