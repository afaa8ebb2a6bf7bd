"""``create_app(settings)``: the FastAPI application, its typed state, its lifespan (the supervisor,
the render worker and its render process, the reference process), its error replies, the trusted
hosts, the request body limit, and the routes."""

from __future__ import annotations

import asyncio
import json
import logging
import time
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from fastapi_offline import FastAPIOffline
from starlette.exceptions import HTTPException as StarletteHTTPException

from renderer.errors import MAX_QUOTED, RequestError
from renderer.scenes import BUILTIN_SCENES
from server.hosts import HostCheck
from server.metrics import Metrics
from server.reference_jobs import References
from server.render_pool import RenderPool
from server.render_process import RenderFailed, RenderProcess, RenderProcessError, RenderStopped, ServerStopping
from server.requests import build_request
from server.routes import compare as compare_routes
from server.routes import health as health_routes
from server.routes import render as render_routes
from server.routes import stream as stream_routes
from server.scene_loading import SceneLoads
from server.scenes import SceneCatalogue
from server.settings import Settings
from server.state import AppState
from server.supervisor import Supervisor
from server.worker import QueueFull, RenderWorker

log = logging.getLogger(__name__)
# pydantic's errors of a body as a whole, in words that say what it must be.
BODY_ERRORS = {
    "missing": "the body must be a JSON object of request fields ({} renders the defaults)",
    "model_attributes_type": "the body must be a JSON object of request fields, sent as application/json",
    "dict_type": "the body must be a JSON object of request fields, sent as application/json",
}
WEB_DIR = Path(__file__).resolve().parent.parent / "web"
MAX_ERRORS = 10  # items of a 422 reply


def create_app(settings: Settings | None = None) -> FastAPI:
    """The demo application."""
    settings = settings or Settings()
    supervisor = Supervisor()
    metrics = Metrics()
    references = References(settings, supervisor, metrics)
    scene_loads = SceneLoads(settings.scene_load_deadline_s)
    state = AppState(settings=settings, scenes=SceneCatalogue(settings.scene_dirs), supervisor=supervisor,
                     references=references, scene_loads=scene_loads, metrics=metrics)
    check_stream_defaults(state)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        pool = render_pool(settings, supervisor, state.metrics)
        state.pool = pool
        state.shutdown, state.draining, state.loop = asyncio.Event(), asyncio.Event(), asyncio.get_running_loop()
        try:
            try:
                await asyncio.to_thread(pool.start)  # a render process takes a few seconds to start
            except RenderProcessError as exc:  # no GL, a device that is not there: said in a line
                log.error("%s", exc)
                raise StartupFailed(str(exc)) from None
            for row in pool.status():
                log.info("render process %d on %s", row["index"], row["device"].get("renderer"))
            # The built-in scenes and the default one, known before anyone asks (GET /api/scenes lists them).
            defaults = [*BUILTIN_SCENES, state.scenes.entries[settings.default_scene].source] \
                if settings.default_scene in state.scenes.entries else list(BUILTIN_SCENES)
            scene_loads.load_in_background(pool.primary, defaults)
            yield
        finally:
            state.shutdown.set()
            references.abort()
            await asyncio.to_thread(pool.stop)
            await asyncio.to_thread(references.stop)
            await asyncio.to_thread(supervisor.stop)  # whatever child is left: terminated and reaped

    # /docs and /redoc from the package's own copies of Swagger UI and ReDoc, not a CDN: a lab or a
    # cluster without internet access gets its API pages too (FastAPI's own pages were blank there).
    app = FastAPIOffline(title="ISM global illumination", version="0.2.0", lifespan=lifespan,
                         description="Real-time GI with imperfect shadow maps: REST renders and a WebSocket stream.")
    app.state.ism = state

    @app.exception_handler(RequestError)
    async def request_error(_: Request, exc: RequestError) -> JSONResponse:
        state.metrics.refused(exc.field)  # type: ignore[union-attr]
        # The message as the project built it: no path in it, and nothing of the client's rewritten (a
        # guessed path must get the answer any unknown name gets).
        return JSONResponse(status_code=getattr(exc, "status", 422), content={"detail": [
            {"loc": exc.location, "msg": exc.reason, "type": "value_error"}]})

    @app.exception_handler(QueueFull)
    @app.exception_handler(RenderStopped)
    @app.exception_handler(RenderProcessError)
    async def render_stopped(_: Request, exc: Exception) -> JSONResponse:
        # Work the server could not do (a full queue, the deadline, a dead render process, shutdown): 503.
        if isinstance(exc, QueueFull):
            state.metrics.refused("queue")  # type: ignore[union-attr]
        prefix = "" if isinstance(exc, QueueFull) else "render stopped: "
        # A full queue drains in about a frame's time, and a stopping replica's balancer sends the next try
        # to another one: a client may try again soon (RFC 9110, 10.2.3). A deadline or a crash is no
        # reason to: the same render would fail again, on this replica or another, draining or not.
        headers = {"Retry-After": "1"} if isinstance(exc, QueueFull | ServerStopping) else None
        return JSONResponse(status_code=503, content={"detail": prefix + str(exc)}, headers=headers)

    @app.exception_handler(RenderFailed)
    async def render_failed(_: Request, exc: RenderFailed) -> JSONResponse:
        log.error("a render failed: %s", exc)
        reason = state.scenes.redact(str(exc))[:300]  # the child's one line; no scene file's path
        return JSONResponse(status_code=500, content={"detail": f"the render failed: {reason}"})

    @app.exception_handler(RequestValidationError)
    async def validation_error(http: Request, exc: RequestValidationError) -> JSONResponse:
        # Names and messages only, cut short: a reply never echoes a client's (possibly huge) input.
        errors = exc.errors()[:MAX_ERRORS]
        detail = [{"loc": [str(p)[:MAX_QUOTED] for p in e["loc"] if p != "body"], "msg": str(e["msg"])[:200],
                   "type": str(e["type"])} for e in errors]
        for item, error in zip(detail, errors, strict=True):
            if item["type"] == "json_invalid":  # its loc is a character offset, not a field
                reason = str((error.get("ctx") or {}).get("error", "")).split(":")[0][:80]
                item["loc"], item["msg"] = [], (f"the body is not valid JSON ({reason or 'decode error'}, at "
                                                      f"character {item['loc'][0] if item['loc'] else 0})")
            elif not item["loc"] and item["type"] in BODY_ERRORS:  # the body as a whole: what it must be
                item["msg"] = BODY_ERRORS[item["type"]]
                sent = http.headers.get("content-type", "").split(";")[0].strip().lower()
                json_type = sent == "application/json" or sent.endswith("+json")  # as FastAPI reads bodies
                if item["type"] != "missing" and sent and not json_type:  # curl -d's form type
                    item["msg"] = f"the body must be sent as Content-Type: application/json, not {sent[:60]}"
        if detail:  # the first refused field counts
            state.metrics.refused(".".join(detail[0]["loc"]) or None)  # type: ignore[union-attr]
        return JSONResponse(status_code=422, content={"detail": detail})

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> Response:
        # FastAPI answers a body json.loads cannot take for a reason other than its syntax (bytes that are
        # not UTF-8, nesting past the recursion limit, an integer of over 4300 digits) with a bare 400:
        # answered as any other body that is not JSON.
        if exc.status_code == 400 and exc.detail == "There was an error parsing the body":
            state.metrics.refused(None)  # type: ignore[union-attr]
            return JSONResponse(status_code=422, content={"detail": [{
                "loc": [], "type": "json_invalid",
                "msg": "the body is not valid JSON (UTF-8, nested under 1000 levels, integers under 4300 digits)"}]})
        return await http_exception_handler(request, exc)

    app.add_middleware(BodyLimit, limit=settings.max_body_bytes, timeout_s=settings.body_timeout_s)
    app.add_middleware(ReplicaHeader, name=settings.replica)
    # Outermost: a request for another host name (DNS rebinding) gets 400 before anything reads it.
    app.add_middleware(HostCheck, allowed_hosts=settings.trusted_hosts, www_redirect=False)
    app.include_router(render_routes.router)
    app.include_router(health_routes.router)
    app.include_router(compare_routes.router)
    app.include_router(stream_routes.router)

    @app.get("/", include_in_schema=False)
    async def index() -> FileResponse:
        return FileResponse(WEB_DIR / "index.html")

    app.mount("/static", StaticFiles(directory=WEB_DIR), name="static")
    app.openapi = lambda: openapi_with_scenes(app, list(state.scenes.entries))  # type: ignore[method-assign]
    return app


class SettingsProblem(ValueError):
    """The settings start no working server (python -m server says so in a line and exits 2)."""


class StartupFailed(RuntimeError):
    """A render process could not start (logged in a line; python -m server keeps its traceback out)."""


STREAM_SETTINGS = {"scene": "ISM_DEFAULT_SCENE", "width": "ISM_STREAM_WIDTH", "height": "ISM_STREAM_HEIGHT",
                   "vpl_count": "ISM_STREAM_VPL_COUNT"}


def check_stream_defaults(state: AppState) -> None:
    """A new stream's first frame within the server's own bounds: a default scene it does not list, or a
    default frame over ISM_MAX_PIXELS or a cost bound, started a server whose every stream failed."""
    settings = state.settings
    for folder in settings.scene_dirs:
        if not folder.is_dir():
            log.warning("ISM_SCENE_DIRS: %s is not a folder; its scenes are not listed", folder)
    fields = {"scene": settings.default_scene, "width": settings.stream_width, "height": settings.stream_height,
              "vpl_count": settings.stream_vpl_count}
    try:
        build_request(state, fields)
    except RequestError as exc:
        name = STREAM_SETTINGS.get(exc.field.split(".")[0])
        where = name or "the stream's default frame (ISM_DEFAULT_SCENE, ISM_STREAM_WIDTH, _HEIGHT, _VPL_COUNT)"
        raise SettingsProblem(f"{where}: {exc.reason}") from None


def render_pool(settings: Settings, supervisor: Supervisor, metrics: Metrics | None = None) -> RenderPool:
    """One worker and render process per entry of ISM_RENDER_DEVICES (default: one, device chosen),
    counting their renders in `metrics`."""
    devices: list[int | None] = list(settings.render_devices) if settings.render_devices else [None]
    workers = [RenderWorker(timing=settings.timing, rest_limit=settings.rest_queue,
                            deadline_s=settings.render_deadline_s, stale_after_ms=settings.stale_after_ms,
                            process=RenderProcess(settings.timing, supervisor=supervisor,
                                                  args=(settings.timing, settings.scene_limits, device)),
                            metrics=metrics)
               for device in devices]
    return RenderPool(workers, devices)


def openapi_with_scenes(app: FastAPI, names: list[str]) -> dict[str, Any]:
    """The OpenAPI document, its request's ``scene`` listing this server's catalogue (an enum)."""
    if app.openapi_schema is None:
        schema = FastAPI.openapi(app)
        for model in schema.get("components", {}).get("schemas", {}).values():
            scene = model.get("properties", {}).get("scene")
            if scene is not None and scene.get("type") == "string":
                scene["enum"] = names
        app.openapi_schema = schema
    return app.openapi_schema


class ReplicaHeader:
    """ASGI middleware: every HTTP answer names the replica that gave it (``X-ISM-Replica``), so a
    client behind a balancer, and its tests, can tell where it landed."""

    def __init__(self, app: Callable[..., Awaitable[None]], name: str) -> None:
        self.app = app
        self.header = (b"x-ism-replica", name.encode("latin-1", "replace"))

    async def __call__(self, scope: dict[str, Any], receive: Callable[[], Awaitable[dict[str, Any]]],
                       send: Callable[[dict[str, Any]], Awaitable[None]]) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def named(message: dict[str, Any]) -> None:
            if message["type"] == "http.response.start":
                message = {**message, "headers": [*message.get("headers", []), self.header]}
            await send(message)

        await self.app(scope, receive, named)


class BodyLimit:
    """ASGI middleware: a request body over `limit` bytes gets 413 before the route sees it, by its
    Content-Length or, chunked, as it streams in. The body is read here (at most `limit` bytes) and
    handed on whole: a route reading it itself would turn the error into a 400."""

    def __init__(self, app: Callable[..., Awaitable[None]], limit: int, timeout_s: float = 30.0) -> None:
        self.app = app
        self.limit = limit
        self.timeout_s = timeout_s  # the whole body within this, else 408: a half-sent body holds nothing long

    async def __call__(self, scope: dict[str, Any], receive: Callable[[], Awaitable[dict[str, Any]]],
                       send: Callable[[dict[str, Any]], Awaitable[None]]) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope.get("headers") or []).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.limit:
            await self._reject(send)
            return
        chunks, size = [], 0
        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                message = await asyncio.wait_for(receive(), max(0.0, deadline - time.monotonic()))
            except TimeoutError:
                await self._reject(send, 408, f"the request body did not arrive within {self.timeout_s:g} s")
                return
            if message["type"] != "http.request":
                return  # the client left before its body was in: nobody to answer
            chunks.append(message.get("body", b""))
            size += len(chunks[-1])
            if size > self.limit:
                await self._reject(send)
                return
            if not message.get("more_body", False):
                break
        body: dict[str, Any] | None = {"type": "http.request", "body": b"".join(chunks), "more_body": False}

        async def replay() -> dict[str, Any]:
            nonlocal body
            if body is not None:
                message, body = body, None
                return message
            return await receive()  # then the client's disconnect, when it goes

        await self.app(scope, replay, send)

    async def _reject(self, send: Callable[[dict[str, Any]], Awaitable[None]], status: int = 413,
                      detail: str | None = None) -> None:
        body = json.dumps({"detail": detail or f"the request body is over {self.limit} bytes"}).encode()
        await send({"type": "http.response.start", "status": status,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})
