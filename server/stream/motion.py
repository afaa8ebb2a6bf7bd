"""The stream's motion controls as pure functions: a camera, light or object dict in, a new one out.

Cameras and lights are the request's dicts (``position``, ``target``, ``up``, ``fov_y`` for a camera;
``position``, ``target`` for a light); angles are degrees, image-plane moves are fractions of the
view height at the target. Nothing here touches GL or the network, so each is unit-tested alone.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from renderer.errors import RequestError
from renderer.lights import LIGHT_TYPES, LightType
from renderer.maths import WORLD_UP, turn

POLE_LIMIT = 0.995  # |cos| of the view direction to world up beyond which orbiting stops
MIN_ZOOM_DISTANCE = 1e-3  # metres from the target
NEAREST_DRAG_DEPTH = 0.1  # of the target's depth: a light dragged at the eye's depth still moves


def parse_vector(value: Any, name: str, length: int = 2) -> list[float]:
    """A control's list of finite numbers, or an error naming the control."""
    if (not isinstance(value, list | tuple) or len(value) != length
            or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
        raise RequestError(name, f"must be a list of {length} finite numbers")
    return [float(v) for v in value]


def _point(item: dict[str, Any], key: str) -> np.ndarray:
    return np.array(item[key], dtype=np.float64)


# A moved camera, light or object keeps this many decimals (micrometres; a millionth of a unit
# direction): far below a pixel, and the float noise of a turn does not pile up, so a view dragged
# out and back, or by a key and its opposite, comes back to the same numbers (and the page's URL to
# the same short text).
DECIMALS = 6


def _tuple(vector: Any) -> tuple[float, ...]:
    return tuple(round(float(v), DECIMALS) + 0.0 for v in vector)  # + 0.0: no -0.0


def _rounded(item: dict[str, Any]) -> dict[str, Any]:
    """A light's vector fields as _tuple gives them."""
    return {key: _tuple(value) if isinstance(value, list | tuple | np.ndarray) else value
            for key, value in item.items()}


def orbit(camera: dict[str, Any], yaw: float, pitch: float) -> dict[str, Any]:
    """The eye turned around the target (:func:`turn` of the offset from the target), stopping short
    of the poles where the view would flip: there only the yaw is taken."""
    target = _point(camera, "target")
    offset = turn(_point(camera, "position") - target, yaw, 0.0)
    pitched = turn(offset, 0.0, pitch)
    if abs(np.dot(pitched / np.linalg.norm(pitched), WORLD_UP)) < POLE_LIMIT:
        offset = pitched
    return {**camera, "position": _tuple(target + offset), "up": (0.0, 1.0, 0.0)}


def pivot_on_axis(camera: dict[str, Any], bounds: Any) -> dict[str, Any]:
    """The camera with its target moved along its view axis to the axis point nearest the centre of
    `bounds` ((min, max) corners), so that an orbit turns about the middle of what it sees; the view is
    the same. Unchanged when `bounds` is None or the eye is inside the box (the scene surrounds it)."""
    if bounds is None:
        return camera
    low, high = np.asarray(bounds, dtype=np.float64)
    eye = _point(camera, "position")
    if np.all(eye >= low) and np.all(eye <= high):
        return camera
    axis = _point(camera, "target") - eye
    axis /= np.linalg.norm(axis)
    depth = float(np.dot((low + high) / 2.0 - eye, axis))
    if depth <= MIN_ZOOM_DISTANCE:  # the scene is behind the eye: keep the target
        return camera
    return {**camera, "target": _tuple(eye + depth * axis)}


def image_plane_shift(camera: dict[str, Any], dx: float, dy: float, at: Any = None) -> np.ndarray:
    """World vector for a move of (dx, dy) in the camera's image plane (x right, y down), in
    fractions of the view height at the target, or at point `at`'s depth (a dragged light follows
    the mouse at its own depth: at the target's, one behind it lagged, 110 px for a 150 px drag)."""
    forward = _point(camera, "target") - _point(camera, "position")
    distance = np.linalg.norm(forward)
    if at is not None:  # its depth along the view; a point beside or behind the eye moves as one near it
        distance = max(float(np.dot(np.asarray(at, dtype=np.float64) - _point(camera, "position"), forward))
                       / distance, NEAREST_DRAG_DEPTH * distance)
    right = np.cross(forward, np.array(camera.get("up", (0.0, 1.0, 0.0)), dtype=np.float64))
    right /= max(np.linalg.norm(right), 1e-12)
    true_up = np.cross(right, forward / np.linalg.norm(forward))
    height = 2.0 * distance * math.tan(math.radians(camera["fov_y"]) / 2)
    return (dx * right - dy * true_up) * height


def translate(item: dict[str, Any], shift: np.ndarray) -> dict[str, Any]:
    """A camera or light with its position and target moved together by `shift`."""
    return {**item, "position": _tuple(_point(item, "position") + shift),
            "target": _tuple(_point(item, "target") + shift)}


def pan(camera: dict[str, Any], dx: float, dy: float) -> dict[str, Any]:
    """Eye and target moved sideways so the scene follows the mouse; dx, dy as in image_plane_shift."""
    return translate(camera, -image_plane_shift(camera, dx, dy))


def zoom(camera: dict[str, Any], factor: float) -> dict[str, Any]:
    """The eye's distance to the target scaled by `factor` (< 1 moves closer), never to zero."""
    if not 0.01 <= factor <= 100:
        raise RequestError("zoom", "must be between 0.01 and 100")
    target = _point(camera, "target")
    offset = (_point(camera, "position") - target) * factor
    length = float(np.linalg.norm(offset))
    if length < MIN_ZOOM_DISTANCE:
        offset *= MIN_ZOOM_DISTANCE / max(length, 1e-12)
    return {**camera, "position": _tuple(target + offset)}


def light_type(light: dict[str, Any]) -> type[LightType] | None:
    """The class of a light dict's type (none given: a spot, the scene's light); None for a type the
    request refuses (naming ``light.type``): the motion leaves such a light as it is."""
    name = light.get("type", "spot")
    return LIGHT_TYPES.get(name) if isinstance(name, str) else None


def move_light(light: dict[str, Any], camera: dict[str, Any], dx: float, dy: float) -> dict[str, Any]:
    """The light moved in the camera's image plane, like pan, as its type moves (a spot's position and
    aim point together, a point light's position; a directional light has none: it turns)."""
    kind = light_type(light)
    if kind is None:
        return dict(light)
    forward = _point(camera, "target") - _point(camera, "position")
    return _rounded(kind.moved(light, image_plane_shift(camera, dx, dy, light.get("position")), (dx, dy), forward))


def aim_light(light: dict[str, Any], yaw: float, pitch: float, camera: dict[str, Any] | None = None) -> dict[str, Any]:
    """The light turned as its type turns: a spot's axis, a directional light's direction (a point
    light shines everywhere and stays). With the `camera`, as the drag is seen on screen: yaw toward
    the camera's right, pitch about its right axis (renderer.maths.turn); without, yaw about world up
    and pitch about the light's own right axis."""
    kind = light_type(light)
    if kind is None:
        return dict(light)
    forward = None if camera is None else _point(camera, "target") - _point(camera, "position")
    return _rounded(kind.aimed(light, yaw, pitch, forward))


def move_object(transform: dict[str, Any], camera: dict[str, Any], dx: float, dy: float) -> dict[str, Any]:
    """An object's translate moved along the floor plane (y stays) so that it follows the mouse:
    the image-plane shift of pan, with its vertical part turned into depth along the view."""
    shift = image_plane_shift(camera, dx, dy)
    forward = _point(camera, "target") - _point(camera, "position")
    forward[1] = 0.0
    if np.linalg.norm(forward) > 1e-9:
        forward /= np.linalg.norm(forward)
        # Mouse up (dy < 0) pushes the object away from the viewer across the floor.
        right = np.cross(forward, WORLD_UP)
        height = np.linalg.norm(image_plane_shift(camera, 0.0, 1.0))
        shift = right * float(np.dot(shift, right)) - forward * dy * height
    shift[1] = 0.0
    translate = np.array(transform.get("translate", (0.0, 0.0, 0.0)), dtype=np.float64) + shift
    return {**transform, "translate": _tuple(translate)}


def rotate_object(transform: dict[str, Any], degrees: float) -> dict[str, Any]:
    """An object turned about the vertical axis through its centre."""
    rotate = list(transform.get("rotate_deg", (0.0, 0.0, 0.0)))
    rotate[1] = (rotate[1] + degrees + 180.0) % 360.0 - 180.0
    return {**transform, "rotate_deg": tuple(rotate)}
