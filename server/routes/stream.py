"""WebSocket ``/api/stream``: JSON controls in, binary JPEG frames and JSON stats out (the README
lists every control and message; the package server/stream does the work: the controls, their
motion, the session's frame scheduling, the path-traced reference and the wire format).

The endpoint only admits a client: a browser page of an allowed origin (scheme, host and port; the
Host itself is one of the trusted hosts, server/app.py), while there is room, overall and for its
address. A client that stops reading is closed below, by the WebSocket protocol (server/ws_protocol.py).
"""

from __future__ import annotations

import logging
from urllib.parse import urlsplit

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from renderer.errors import RequestError
from server.state import AppState, get_state
from server.stream.session import StreamSession
from server.worker import WorkerStopping

log = logging.getLogger(__name__)
router = APIRouter(prefix="/api")
DEFAULT_PORTS = {"http": 80, "https": 443}

Origin = tuple[str, str, int]


def parse_origin(text: str) -> Origin | None:
    """An origin as (scheme, host, port), the default port filled in; None for anything else ("null")."""
    try:
        parts = urlsplit(text.strip().lower())
        port = parts.port
    except ValueError:
        return None
    if parts.scheme not in DEFAULT_PORTS or not parts.hostname:
        return None
    return parts.scheme, parts.hostname, port or DEFAULT_PORTS[parts.scheme]


def own_origin(websocket: WebSocket) -> Origin | None:
    """The origin the page of this server has: the scheme this connection came in by and its Host."""
    scheme = "https" if websocket.url.scheme == "wss" else "http"
    return parse_origin(f"{scheme}://{websocket.headers.get('host', '')}")


def origin_allowed(websocket: WebSocket, allowed: list[str]) -> bool:
    """A browser's WebSocket must come from the server's own origin or an allowed one, scheme, host and
    port alike. Clients that send no Origin (scripts, curl) are not browsers a page could misuse, and pass."""
    origin = websocket.headers.get("origin")
    if origin is None or "*" in allowed:
        return True
    found = parse_origin(origin)
    return found is not None and (found == own_origin(websocket) or found in {parse_origin(a) for a in allowed})


def refusal(state: AppState, address: str) -> str | None:
    """Why a new stream from `address` cannot be served now, or None."""
    if state.is_draining:
        return "server draining"
    if state.stream_count >= state.settings.max_clients:
        return "too many clients"
    if state.streams_by_address.get(address, 0) >= state.settings.max_clients_per_address:
        return "too many streams from this address"
    return None


@router.websocket("/stream")
async def stream(websocket: WebSocket) -> None:
    state = get_state(websocket)
    if not origin_allowed(websocket, state.settings.allowed_origins):
        # Before accept: the handshake is refused (HTTP 403), a cross-site page gets nothing.
        await websocket.close(code=1008, reason="origin not allowed")
        return
    await websocket.accept()
    address = websocket.client.host if websocket.client is not None else ""
    reason = refusal(state, address)
    if reason is not None:
        if state.metrics is not None:
            state.metrics.refused("stream")
        await websocket.close(code=1013, reason=reason)
        return
    state.stream_count += 1
    state.streams_by_address[address] = state.streams_by_address.get(address, 0) + 1
    assert state.pool is not None, "the render processes start with the app's lifespan"
    worker = state.pool.assign_stream()  # the stream stays on this render process
    session = StreamSession(websocket, state, worker)
    try:
        await session.run()
    except WebSocketDisconnect:
        pass
    except WorkerStopping as exc:  # the server stops or drains: the page reconnects (to another replica)
        await websocket.close(code=1012, reason="server draining" if state.is_draining else "server restarting")
        log.info("stream closed: %s", exc)
    except RequestError as exc:  # it could not start: its default scene failed to load (a file gone bad)
        log.warning("stream could not start: %s: %s", exc.field, exc.reason)
        await websocket.close(code=1011, reason=f"{exc.field}: {exc.reason}"[:120])  # a close reason: 123 bytes
    except RuntimeError as exc:  # sending on a socket that closed meanwhile
        log.info("stream ended: %s", exc)
    finally:
        state.pool.release_stream(worker)
        state.stream_count -= 1
        state.streams_by_address[address] -= 1
        if not state.streams_by_address[address]:
            del state.streams_by_address[address]
        stop_references(session)


def stop_references(session: StreamSession) -> None:
    """A stream that ends stops the reference it asked for (the page's measurement), if still running."""
    task = getattr(getattr(session, "view_reference", None), "task", None)
    if task is not None and not task.done():
        task.cancel()
