"""``create_app(settings)``: the FastAPI application, its typed state, its lifespan (one render worker
thread) and routes."""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles

from renderer.request import RequestError
from server.routes import render as render_routes
from server.routes import stream as stream_routes
from server.scenes import SceneCatalogue
from server.settings import Settings
from server.state import AppState
from server.worker import RenderWorker

log = logging.getLogger(__name__)
WEB_DIR = Path(__file__).resolve().parent.parent / "web"


def create_app(settings: Settings | None = None, worker: RenderWorker | None = None) -> FastAPI:
    """The demo application. `worker` replaces the render worker (tests); it is started and stopped
    by the app's lifespan like the default one."""
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        render_worker = worker or RenderWorker(timing=settings.timing, rest_limit=settings.rest_queue)
        render_worker.start()
        state.worker = render_worker
        log.info("render worker on %s", render_worker.device.get("renderer"))
        try:
            yield
        finally:
            render_worker.stop()

    app = FastAPI(title="ISM global illumination", version="0.1.0", lifespan=lifespan,
                  description="Real-time one-bounce GI with imperfect shadow maps: REST renders and a "
                              "WebSocket stream.")
    state = AppState(settings=settings, scenes=SceneCatalogue(settings.scene_dirs))
    app.state.ism = state

    @app.exception_handler(RequestError)
    async def request_error(_: Request, exc: RequestError) -> JSONResponse:
        return JSONResponse(status_code=422, content={"detail": [{"loc": exc.field.split("."), "msg": exc.reason}]})

    @app.exception_handler(RequestValidationError)
    async def validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
        detail = [{"loc": [str(p) for p in e["loc"] if p != "body"], "msg": e["msg"]} for e in exc.errors()]
        return JSONResponse(status_code=422, content={"detail": detail})

    app.include_router(render_routes.router)
    app.include_router(stream_routes.router)

    @app.get("/", include_in_schema=False)
    async def index() -> FileResponse:
        return FileResponse(WEB_DIR / "index.html")

    app.mount("/static", StaticFiles(directory=WEB_DIR), name="static")
    return app
