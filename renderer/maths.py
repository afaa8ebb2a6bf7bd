"""View and projection matrices (numpy, row-major, column vectors: clip = P @ V @ x)."""

from __future__ import annotations

import math

import numpy as np


def normalize(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """World-to-view matrix (4, 4) float64: the view looks down -z with y up."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    forward = normalize(target - eye)
    right = normalize(np.cross(forward, up))
    true_up = np.cross(right, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = right, true_up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    return view


def any_up(direction: np.ndarray) -> np.ndarray:
    """An up vector not parallel to `direction` (for lights, whose roll does not matter)."""
    direction = normalize(np.asarray(direction, dtype=np.float64))
    return np.array([0.0, 1.0, 0.0]) if abs(direction[1]) < 0.99 else np.array([1.0, 0.0, 0.0])


def perspective(fov_y_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    """OpenGL projection (4, 4) float64 mapping depth [near, far] to NDC [-1, 1]."""
    f = 1.0 / np.tan(np.radians(fov_y_deg) / 2.0)
    proj = np.zeros((4, 4))
    proj[0, 0] = f / aspect
    proj[1, 1] = f
    proj[2, 2] = (far + near) / (near - far)
    proj[2, 3] = 2.0 * far * near / (near - far)
    proj[3, 2] = -1.0
    return proj


def gl_matrix(m: np.ndarray) -> bytes:
    """Bytes of a row-major numpy matrix for a GLSL mat4 uniform (column-major)."""
    return np.ascontiguousarray(m.T, dtype=np.float32).tobytes()


def near_far(eye: np.ndarray, bounds: np.ndarray, scale: float | None = None) -> tuple[float, float]:
    """Depth range that holds the whole scene box seen from `eye`. `scale`: the scene's own size (its
    diagonal before any object moved; default the box's). An object moved far away stretches the box
    and the far plane, not the near plane: with the box's diagonal the Cornell box with a block 1000 m
    away got a 2 m near plane, 0.8 m behind which the camera sat, and rendered black."""
    diagonal = float(np.linalg.norm(bounds[1] - bounds[0])) if scale is None else scale
    far_point = np.maximum(np.abs(bounds[0] - eye), np.abs(bounds[1] - eye))
    far = float(np.linalg.norm(far_point)) * 1.01 + 1e-3
    near = max(far * 1e-6, diagonal * 2e-3, 1e-4)
    return near, far


WORLD_UP = np.array([0.0, 1.0, 0.0])


def rotate(vector: np.ndarray, axis: np.ndarray, degrees: float) -> np.ndarray:
    """Rodrigues' rotation of `vector` about unit `axis`."""
    angle = math.radians(degrees)
    return (vector * math.cos(angle) + np.cross(axis, vector) * math.sin(angle)
            + axis * np.dot(axis, vector) * (1 - math.cos(angle)))


def turn(direction: np.ndarray, yaw: float, pitch: float, view_forward: np.ndarray | None = None) -> np.ndarray:
    """A direction turned by yaw about world up, then pitch about its right axis (degrees).

    With `view_forward` (a camera's), as the drag is seen on screen: yaw toward the view's right,
    pitch about the view's right axis, so a beam follows the mouse whichever way it points (about
    world up and its own right, a spot aimed almost straight down swung sideways on a drag up and
    hardly moved on one across)."""
    direction = np.asarray(direction, dtype=np.float64)
    right = None if view_forward is None else np.cross(np.asarray(view_forward, dtype=np.float64), WORLD_UP)
    if right is None or np.linalg.norm(right) < 1e-9:  # no view, or one looking straight up or down
        direction = rotate(direction, WORLD_UP, -yaw)
        right = np.cross(direction, WORLD_UP)
    else:
        right /= np.linalg.norm(right)
        across = np.cross(direction, right)  # turning about it moves the direction toward the view's right
        if np.linalg.norm(across) > 1e-9:
            direction = rotate(direction, across / np.linalg.norm(across), yaw)
    if np.linalg.norm(right) > 1e-9:
        direction = rotate(direction, right / np.linalg.norm(right), pitch)
    return direction
