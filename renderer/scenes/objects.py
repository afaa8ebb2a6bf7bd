"""Moving objects: a request's ``objects`` transforms, as matrices and as moved vertices.

A vertex v of an object moves to R (s (v - c)) + c + t: c the centre of the object's bounding box in
the scene file, s the uniform ``scale``, R = Rz Ry Rx from ``rotate_deg`` (X first, then Y, then Z),
t ``translate``. Normals turn with R (a uniform scale keeps them). The moved vertices replace the
object's triangles in the scene's vertex buffer (scene_gpu.py), so every pass that draws the scene
(G-buffer, shadow maps, RSMs, exact paraboloid maps) sees them, and the point-cloud pass recomputes
the cloud from its triangle ids and barycentrics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from renderer.errors import RequestError, quote
from renderer.scenes import Scene

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class ObjectTransform:
    translate: Vec3 = (0.0, 0.0, 0.0)
    rotate_deg: Vec3 = (0.0, 0.0, 0.0)
    scale: float = 1.0

    @property
    def is_identity(self) -> bool:
        return self == ObjectTransform()


def rotation(rotate_deg: Vec3) -> np.ndarray:
    """R = Rz Ry Rx (3, 3): X first, then Y, then Z, angles in degrees."""
    x, y, z = (math.radians(a) for a in rotate_deg)
    rx = np.array([[1, 0, 0], [0, math.cos(x), -math.sin(x)], [0, math.sin(x), math.cos(x)]])
    ry = np.array([[math.cos(y), 0, math.sin(y)], [0, 1, 0], [-math.sin(y), 0, math.cos(y)]])
    rz = np.array([[math.cos(z), -math.sin(z), 0], [math.sin(z), math.cos(z), 0], [0, 0, 1]])
    return rz @ ry @ rx


def object_matrix(transform: ObjectTransform, centre: np.ndarray) -> np.ndarray:
    """The (4, 4) matrix of v -> R (s (v - c)) + c + t."""
    matrix = np.eye(4)
    linear = rotation(transform.rotate_deg) * transform.scale
    matrix[:3, :3] = linear
    matrix[:3, 3] = centre + np.asarray(transform.translate) - linear @ centre
    return matrix


def object_centres(scene: Scene) -> np.ndarray:
    """(objects, 3) float64: the centre of each object's bounding box, as in the file."""
    centres = np.zeros((len(scene.object_names), 3))
    corners = scene.positions.astype(np.float64)
    for index in range(len(scene.object_names)):
        mine = corners[scene.object_ids == index].reshape(-1, 3)
        if len(mine):
            centres[index] = (mine.min(axis=0) + mine.max(axis=0)) / 2.0
    return centres


def resolve_objects(scene: Scene, objects: dict[str, ObjectTransform]) -> dict[int, ObjectTransform]:
    """The request's transforms by object index; a name the scene lacks is an error naming it."""
    resolved = {}
    for name, transform in objects.items():
        if name not in scene.object_names:
            listing = ", ".join(scene.object_names[:20]) + (" ..." if len(scene.object_names) > 20 else "")
            raise RequestError(f"objects.{name}", f"no object {quote(name)} in scene {scene.name} (its objects: "
                                                  f"{listing})")
        if not transform.is_identity:
            resolved[scene.object_names.index(name)] = transform
    return resolved


def moved_geometry(scene: Scene, transforms: dict[int, ObjectTransform],
                   centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The scene's (T, 3, 3) positions and normals with each transformed object moved (float32)."""
    positions, normals = scene.positions.copy(), scene.normals.copy()
    for index, transform in transforms.items():
        mine = scene.object_ids == index
        matrix = object_matrix(transform, centres[index])
        moved = positions[mine].astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
        positions[mine] = moved.astype(np.float32)
        normals[mine] = (normals[mine].astype(np.float64) @ rotation(transform.rotate_deg).T).astype(np.float32)
    return positions, normals


def ray_triangle_distances(origin: np.ndarray, direction: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Möller-Trumbore over (T, 3, 3) triangles: the ray parameter of each hit, inf where it misses."""
    tri = triangles.astype(np.float64)
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    p = np.cross(direction, e2)
    det = np.einsum("tc,tc->t", e1, p)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origin - tri[:, 0]
    u = np.einsum("tc,tc->t", s, p) * inv
    q = np.cross(s, e1)
    v = (q @ direction) * inv
    t = np.einsum("tc,tc->t", e2, q) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9)
    return np.where(hit, t, np.inf)


def pick_object(scene: Scene, positions: np.ndarray, view_projection: np.ndarray, x: float, y: float) -> str | None:
    """The object seen at image point (x, y) (fractions of the width and height, from the top left) of
    a camera, over the scene's triangles as drawn; None where the ray hits nothing."""
    inverse = np.linalg.inv(view_projection)
    ndc = np.array([2.0 * x - 1.0, 1.0 - 2.0 * y])
    near = inverse @ np.array([*ndc, -1.0, 1.0])
    far = inverse @ np.array([*ndc, 1.0, 1.0])
    origin, end = near[:3] / near[3], far[:3] / far[3]
    distances = ray_triangle_distances(origin, end - origin, positions)
    nearest = int(np.argmin(distances))
    if not np.isfinite(distances[nearest]):
        return None
    return scene.object_names[int(scene.object_ids[nearest])]
