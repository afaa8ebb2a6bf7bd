"""The web layer: FastAPI app, one render worker thread, REST and WebSocket routes."""

from server.app import create_app
from server.settings import Settings

__all__ = ["Settings", "create_app"]
