"""Turning client input into the renderer's request: the scene name through the catalogue, the
server's own bounds on top of the renderer's (size, cost), and the camera and light resolved
against the scene's defaults so that a degenerate or overflowing one is refused before rendering.
Every route builds its requests here."""

from __future__ import annotations

from typing import Any

from renderer.errors import RequestError, quote
from renderer.lights import Light, light_type
from renderer.request import Camera, RenderRequest, parse_request
from server.cost import check_cost, check_exact_cost
from server.state import AppState


def build_request(state: AppState, fields: dict[str, Any]) -> RenderRequest:
    """A validated renderer request within the server's bounds; raises :class:`RequestError` naming
    the field."""
    fields = dict(fields)
    fields["scene"] = state.scenes.resolve(fields.get("scene", state.settings.default_scene))
    request = parse_request(fields)
    if request.width * request.height > state.settings.max_pixels:
        raise RequestError("width", f"width * height must be <= {state.settings.max_pixels} (ISM_MAX_PIXELS)")
    check_cost(request, state.settings)
    return request


async def scene_defaults(state: AppState, source: str, key: str | None = None) -> dict[str, Any]:
    """A scene's default camera and light, from the render process's scene cache (loaded there once,
    remembered here with its failures: server/scene_loading.py). `key` (the caller's) is not needed:
    one load serves every caller of a scene."""
    assert state.worker is not None and state.scene_loads is not None, "set by the app's lifespan"
    return await state.scene_loads.get(state.worker, source)


def default_camera(defaults: dict[str, Any]) -> Camera:
    """The scene's camera from its defaults (as :func:`scene_defaults` gives them)."""
    return Camera(**defaults["camera"])


def default_light(defaults: dict[str, Any]) -> Light:
    """The scene's light from its defaults, of its own type."""
    light = defaults["light"]
    return light_type(light.get("type", "spot"))(**light)


async def check_geometry(state: AppState, request: RenderRequest, key: str | None = None) -> None:
    """The request's camera and light resolved against the scene's: finite, not degenerate."""
    defaults = await scene_defaults(state, request.scene, key)
    request.resolve_camera(default_camera(defaults))
    request.resolve_lights(default_light(defaults))
    check_objects(request, defaults)
    check_exact_cost(request, defaults, state.settings)  # needs the scene's triangles


def check_objects(request: RenderRequest, defaults: dict[str, Any]) -> None:
    """Every moved object is one of the scene's, else an error naming it (before any render)."""
    known = defaults.get("objects", [])
    for name, _ in request.objects:
        if name not in known:
            listing = ", ".join(known[:20]) + (" ..." if len(known) > 20 else "")
            raise RequestError(f"objects.{name}", f"no object {quote(name)} in this scene (its objects: {listing})")
