"""For operators and balancers: ``GET /api/health`` (liveness: the server's state), ``GET /api/ready``
(readiness: 503 while draining or without a free stream slot, so a balancer sends new users
elsewhere while this replica stays alive) and ``GET /metrics`` (Prometheus). All three are answered
from the web process alone and never wait on a render."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends
from fastapi.responses import JSONResponse, Response

from server.metrics import CONTENT_TYPE
from server.render_pool import RenderPool
from server.state import AppState, get_pool, get_state

router = APIRouter()
STATUS_ORDER = ("down", "restarting", "stopping", "ok")  # the server's status: its worst process's


@router.get("/api/health")
async def health(state: AppState = Depends(get_state), pool: RenderPool = Depends(get_pool)) -> dict[str, Any]:
    """The server's state: the first render process (``device``, ``render_process``, ...), every render
    process (``render_processes``: device, streams, queue, restarts), the reference process
    (``reference``; null before the first reference), the streams, the replica and whether it drains."""
    processes = pool.status()
    primary = pool.primary.status()
    worst = min((row["status"] for row in processes), key=lambda s: STATUS_ORDER.index(s) if s in STATUS_ORDER else 0)
    references = state.references.status() if state.references is not None else None
    return {**primary, "status": worst, "waiting": sum(row["waiting"] for row in processes),
            "render_processes": processes, "reference": references, "streams": state.stream_count,
            "replica": state.settings.replica, "draining": state.is_draining}


def not_ready(state: AppState) -> str | None:
    """Why this replica should get no new users now, or None."""
    if state.is_draining:
        return "draining"
    if state.pool is None or state.shutdown is None:
        return "starting"
    if state.shutdown.is_set():
        return "draining"
    if not state.pool.alive:
        return "no render process"
    if state.stream_count >= state.settings.max_clients:
        return "no free stream slot"
    return None


@router.get("/api/ready", responses={503: {"description": "draining, full, or no render process"}})
async def ready(state: AppState = Depends(get_state)) -> JSONResponse:
    """200 while this replica takes new streams, 503 (with the ``reason``) while it does not."""
    reason = not_ready(state)
    body: dict[str, Any] = {"ready": reason is None, "replica": state.settings.replica}
    if reason is None:
        body["free_streams"] = state.settings.max_clients - state.stream_count
    else:
        body["reason"] = reason
    return JSONResponse(body, status_code=200 if reason is None else 503)


@router.get("/metrics", include_in_schema=False)
async def metrics(state: AppState = Depends(get_state)) -> Response:
    assert state.metrics is not None, "set by create_app"
    return Response(state.metrics.scrape(state), media_type=CONTENT_TYPE)
