"""The application's typed state: what the lifespan builds and the routes use."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from starlette.requests import HTTPConnection

if TYPE_CHECKING:
    from renderer.reference import ReferencePool
    from server.scenes import SceneCatalogue
    from server.settings import Settings
    from server.worker import RenderWorker


@dataclass
class AppState:
    settings: Settings
    scenes: SceneCatalogue
    worker: RenderWorker | None = None  # set by the lifespan
    stream_count: int = 0
    reference: ReferencePool | None = None  # the reference's process pool (server/reference_jobs.py), made on first use
    shutdown: asyncio.Event | None = None  # set when the server stops: streams close with 1012
    # Scene defaults (camera, light, credits) by catalogue source, as the renderer gave them.
    scene_defaults: dict[str, dict] = field(default_factory=dict)


def get_state(connection: HTTPConnection) -> AppState:
    """The state of the app serving this request or WebSocket (a FastAPI dependency)."""
    state: AppState = connection.app.state.ism
    return state


def get_worker(connection: HTTPConnection) -> RenderWorker:
    worker = get_state(connection).worker
    assert worker is not None, "the render worker starts with the app's lifespan"
    return worker
