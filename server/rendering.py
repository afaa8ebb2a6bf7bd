"""What the REST routes share: one render for a client through the worker (stopped when the client
leaves), and the error replies they document."""

from __future__ import annotations

import asyncio
import uuid
from collections.abc import Awaitable
from typing import Any, TypeVar

from fastapi import Request
from pydantic import BaseModel

from renderer.request import RenderRequest
from server.render_process import Output, Rendered
from server.state import AppState
from server.worker import RenderWorker

T = TypeVar("T")


class Message(BaseModel):
    detail: str


ERROR_REPLIES: dict[int | str, dict[str, Any]] = {
    # A body that is not UTF-8 JSON is a 422 like any other refusal (loc [], type json_invalid).
    400: {"model": Message, "description": "the Host header names no host this server answers to "
                                          "(ISM_ALLOWED_HOSTS), or an Accept weight is no number from 0 to 1"},
    408: {"model": Message, "description": "the request body did not arrive within ISM_BODY_TIMEOUT_S"},
    413: {"model": Message, "description": "the request body is over the server's limit (ISM_MAX_BODY_BYTES)"},
    500: {"model": Message, "description": "the render failed (its reason in detail)"},
    503: {"model": Message, "description": "too many renders or references waiting, the server is stopping, "
                                          "the render was stopped (deadline, render process restarted), or "
                                          "the scene could not be loaded for a reason of the server's"},
}
DISCONNECT_POLL_S = 0.2


async def wait_for_disconnect(http: Request) -> None:
    while not await http.is_disconnected():
        await asyncio.sleep(DISCONNECT_POLL_S)


async def until_disconnected(http: Request, awaitable: Awaitable[T]) -> T | None:
    """`awaitable`'s result, or None when the client disconnects first (it is then cancelled)."""
    task = asyncio.ensure_future(awaitable)
    watcher = asyncio.create_task(wait_for_disconnect(http))
    try:
        await asyncio.wait({task, watcher}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        watcher.cancel()
    if not task.done():
        task.cancel()
        return None
    return task.result()


async def render_for_client(state: AppState, worker: RenderWorker, http: Request, request: RenderRequest,
                            output: Output) -> Rendered | None:
    """One REST render through the worker; None when the client disconnected (its render is stopped).
    A stopped render raises RenderStopped or RenderProcessError (503, server/app.py)."""
    key = f"rest:{uuid.uuid4().hex}"
    # A full queue (QueueFull) and a stopping server (WorkerStopping, a RenderStopped) go to their 503
    # handler in server/app.py, which counts the refusal and says when to try again.
    future = asyncio.wrap_future(worker.submit(key, request, output, rest=True))
    state.rest_renders += 1
    try:
        rendered = await until_disconnected(http, future)
    finally:
        state.rest_renders -= 1
    if rendered is None:
        worker.cancel(key)  # stop its render between passes
    return rendered
