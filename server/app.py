"""``create_app(settings)``: the FastAPI application, its typed state, its lifespan (the render worker
and its render process), its error replies, the request body limit, and the routes."""

from __future__ import annotations

import asyncio
import json
import logging
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles

from renderer.errors import MAX_QUOTED, RequestError
from server.routes import compare as compare_routes
from server.routes import render as render_routes
from server.routes import stream as stream_routes
from server.scenes import SceneCatalogue
from server.settings import Settings
from server.state import AppState
from server.worker import RenderWorker

log = logging.getLogger(__name__)
WEB_DIR = Path(__file__).resolve().parent.parent / "web"
MAX_ERRORS = 10  # items of a 422 reply


def create_app(settings: Settings | None = None, worker: RenderWorker | None = None) -> FastAPI:
    """The demo application. `worker` replaces the render worker (tests); it is started and stopped
    by the app's lifespan like the default one."""
    settings = settings or Settings()
    state = AppState(settings=settings, scenes=SceneCatalogue(settings.scene_dirs))

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        render_worker = worker or RenderWorker(timing=settings.timing, rest_limit=settings.rest_queue,
                                               deadline_s=settings.render_deadline_s,
                                               stale_after_ms=settings.stale_after_ms)
        await asyncio.to_thread(render_worker.start)  # the render process takes a few seconds to start
        state.worker = render_worker
        state.shutdown = asyncio.Event()
        log.info("render worker on %s", render_worker.device.get("renderer"))
        try:
            yield
        finally:
            state.shutdown.set()
            if state.reference is not None:
                state.reference.shutdown()
            await asyncio.to_thread(render_worker.stop)

    app = FastAPI(title="ISM global illumination", version="0.2.0", lifespan=lifespan,
                  description="Real-time GI with imperfect shadow maps: REST renders and a WebSocket stream.")
    app.state.ism = state

    @app.exception_handler(RequestError)
    async def request_error(_: Request, exc: RequestError) -> JSONResponse:
        message = state.scenes.redact(exc.reason)
        return JSONResponse(status_code=422, content={"detail": [
            {"loc": exc.field.split("."), "msg": message, "type": "value_error"}]})

    @app.exception_handler(RequestValidationError)
    async def validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
        # Names and messages only, cut short: a reply never echoes a client's (possibly huge) input.
        detail = [{"loc": [str(p)[:MAX_QUOTED] for p in e["loc"] if p != "body"], "msg": str(e["msg"])[:200],
                   "type": str(e["type"])} for e in exc.errors()[:MAX_ERRORS]]
        return JSONResponse(status_code=422, content={"detail": detail})

    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)
    app.include_router(render_routes.router)
    app.include_router(compare_routes.router)
    app.include_router(stream_routes.router)

    @app.get("/", include_in_schema=False)
    async def index() -> FileResponse:
        return FileResponse(WEB_DIR / "index.html")

    app.mount("/static", StaticFiles(directory=WEB_DIR), name="static")
    return app


class BodyLimit:
    """ASGI middleware: a request body over `limit` bytes gets 413 before the route sees it (by its
    Content-Length, or while it streams in)."""

    def __init__(self, app: Callable[..., Awaitable[None]], limit: int) -> None:
        self.app = app
        self.limit = limit

    async def __call__(self, scope: dict[str, Any], receive: Callable[[], Awaitable[dict[str, Any]]],
                       send: Callable[[dict[str, Any]], Awaitable[None]]) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope.get("headers") or []).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.limit:
            await self._reject(send)
            return
        received = 0
        started = False

        async def limited_receive() -> dict[str, Any]:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.limit:
                    raise BodyTooLarge
            return message

        async def tracking_send(message: dict[str, Any]) -> None:
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, limited_receive, tracking_send)
        except BodyTooLarge:
            if not started:
                await self._reject(send)

    async def _reject(self, send: Callable[[dict[str, Any]], Awaitable[None]]) -> None:
        body = json.dumps({"detail": f"the request body is over {self.limit} bytes"}).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})


class BodyTooLarge(Exception):
    pass
