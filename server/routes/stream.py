"""WebSocket ``/api/stream``: JSON controls in, binary JPEG frames and JSON stats out (the README
lists every control and message; the package server/stream does the work: the controls, their
motion, the session's frame scheduling, the path-traced reference and the wire format).

The endpoint only admits a client: a browser page of an allowed origin, while there is room.
"""

from __future__ import annotations

import logging
from urllib.parse import urlsplit

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from server.state import get_state
from server.stream.session import StreamSession
from server.worker import WorkerStopping

log = logging.getLogger(__name__)
router = APIRouter(prefix="/api")


def origin_allowed(websocket: WebSocket, allowed: list[str]) -> bool:
    """A browser's WebSocket must come from the server's own origin or an allowed one. Clients
    that send no Origin (scripts, curl) are not browsers a page could misuse, and pass."""
    origin = websocket.headers.get("origin")
    if origin is None or "*" in allowed or origin in allowed:
        return True
    host = websocket.headers.get("host", "")
    return urlsplit(origin).netloc == host


@router.websocket("/stream")
async def stream(websocket: WebSocket) -> None:
    state = get_state(websocket)
    if not origin_allowed(websocket, state.settings.allowed_origins):
        # Before accept: the handshake is refused (HTTP 403), a cross-site page gets nothing.
        await websocket.close(code=1008, reason="origin not allowed")
        return
    await websocket.accept()
    if state.stream_count >= state.settings.max_clients:
        await websocket.close(code=1013, reason="too many clients")
        return
    state.stream_count += 1
    try:
        await StreamSession(websocket, state).run()
    except WebSocketDisconnect:
        pass
    except WorkerStopping:
        await websocket.close(code=1012, reason="server restarting")
    except RuntimeError as exc:  # sending on a socket that closed meanwhile
        log.info("stream ended: %s", exc)
    finally:
        state.stream_count -= 1
