"""Turning client input into the renderer's request: the scene name through the catalogue, the
server's own bounds on top of the renderer's. Every route builds its requests here."""

from __future__ import annotations

from typing import Any

from renderer.request import RenderRequest, RequestError, parse_request
from server.state import AppState


def build_request(state: AppState, fields: dict[str, Any]) -> RenderRequest:
    """A validated renderer request; raises :class:`RequestError` naming the field."""
    fields = dict(fields)
    fields["scene"] = state.scenes.resolve(fields.get("scene", state.settings.default_scene))
    request = parse_request(fields)
    if request.width * request.height > state.settings.max_pixels:
        raise RequestError("width", f"width * height must be <= {state.settings.max_pixels}")
    return request
