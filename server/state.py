"""The application's typed state: what the lifespan builds and the routes use."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from starlette.requests import HTTPConnection

if TYPE_CHECKING:
    from server.reference_jobs import References
    from server.scene_loading import SceneLoads
    from server.scenes import SceneCatalogue
    from server.settings import Settings
    from server.supervisor import Supervisor
    from server.worker import RenderWorker


@dataclass
class AppState:
    settings: Settings
    scenes: SceneCatalogue
    worker: RenderWorker | None = None  # set by the lifespan
    supervisor: Supervisor | None = None  # owns every child process (set by create_app)
    stream_count: int = 0
    streams_by_address: dict[str, int] = field(default_factory=dict)  # open streams per client address
    references: References | None = None  # the path-traced reference (server/reference_jobs.py)
    shutdown: asyncio.Event | None = None  # set when the server stops: streams close with 1012
    scene_loads: SceneLoads | None = None  # scene defaults and failures by source (server/scene_loading.py)


def get_state(connection: HTTPConnection) -> AppState:
    """The state of the app serving this request or WebSocket (a FastAPI dependency)."""
    state: AppState = connection.app.state.ism
    return state


def get_worker(connection: HTTPConnection) -> RenderWorker:
    worker = get_state(connection).worker
    assert worker is not None, "the render worker starts with the app's lifespan"
    return worker
