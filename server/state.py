"""The application's typed state: what the lifespan builds and the routes use."""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from starlette.requests import HTTPConnection

if TYPE_CHECKING:
    from server.metrics import Metrics
    from server.reference_jobs import References
    from server.render_pool import RenderPool
    from server.scene_loading import SceneLoads
    from server.scenes import SceneCatalogue
    from server.settings import Settings
    from server.supervisor import Supervisor
    from server.worker import RenderWorker


@dataclass
class AppState:
    settings: Settings
    scenes: SceneCatalogue
    pool: RenderPool | None = None  # the render processes (set by the lifespan)
    supervisor: Supervisor | None = None  # owns every child process (set by create_app)
    stream_count: int = 0
    rest_renders: int = 0  # REST renders in flight (a SIGTERM's drain waits for them, as for streams)
    streams_by_address: dict[str, int] = field(default_factory=dict)  # open streams per client address
    references: References | None = None  # the path-traced reference (server/reference_jobs.py)
    shutdown: asyncio.Event | None = None  # set when the server stops: streams close with 1012
    scene_loads: SceneLoads | None = None  # scene defaults and failures by source (server/scene_loading.py)
    draining: asyncio.Event | None = None  # set on SIGTERM: no new streams, open ones close after their frame
    metrics: Metrics | None = None  # the /metrics counters (server/metrics.py)
    loop: asyncio.AbstractEventLoop | None = None  # the server's loop (a signal handler sets events through it)

    @property
    def worker(self) -> RenderWorker | None:
        """The first render process's worker: scene defaults, and the server's device."""
        return self.pool.primary if self.pool is not None else None

    @property
    def is_draining(self) -> bool:
        return self.draining is not None and self.draining.is_set()

    def drain(self) -> None:
        """Start draining (any thread, a signal handler too)."""
        if self.loop is not None and self.draining is not None and not self.loop.is_closed():
            self.loop.call_soon_threadsafe(self.draining.set)


def get_state(connection: HTTPConnection) -> AppState:
    """The state of the app serving this request or WebSocket (a FastAPI dependency)."""
    state: AppState = connection.app.state.ism
    return state


def get_pool(connection: HTTPConnection) -> RenderPool:
    pool = get_state(connection).pool
    assert pool is not None, "the render processes start with the app's lifespan"
    return pool


def get_worker(connection: HTTPConnection) -> Iterator[RenderWorker]:
    """The worker a REST request renders on: whichever is free now, held for it until it is answered."""
    pool = get_pool(connection)
    worker = pool.for_rest()
    try:
        yield worker
    finally:
        pool.release_rest(worker)
