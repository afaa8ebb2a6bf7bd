"""The scenes' triangles in the web process: what the stream answers without the render process.

A pick (``{"pick": [x, y]}``) is a ray cast over the triangles as drawn (moved objects moved) here, so
it never waits behind a frame in the render process (a still view's accumulation step can take
seconds there); each object's outline (its box in the file, moved as drawn) for the page to draw over
the frame; and the scene's box, whose centre is the orbit's pivot (controls.py).

CPU only, no GL: the triangles and their object ids are loaded once per scene in a thread and kept
without the materials and textures (a few MB for Sibenik or Sponza). The renderer's own pick casts
the same ray (renderer/scenes/objects.py); this one reads the camera from the controls.
"""

from __future__ import annotations

import math
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from renderer.scenes import load_scene
from renderer.scenes.objects import ObjectTransform, object_matrix, ray_triangle_distances

Json = dict[str, Any]
CACHED_SCENES = 4  # scenes kept (the triangles only)

_loader = ThreadPoolExecutor(max_workers=1, thread_name_prefix="scene-geometry")
_lock = threading.Lock()
_cache: dict[str, Future] = {}


@dataclass(frozen=True)
class SceneGeometry:
    """One scene's triangles as in its file, by object."""

    positions: np.ndarray  # (T, 3, 3) float64
    object_ids: np.ndarray  # (T,) int: index into object_names
    object_names: tuple[str, ...]
    boxes: np.ndarray  # (objects, 2, 3): each object's min and max corner in the file

    @cached_property
    def bounds(self) -> np.ndarray:
        """(2, 3): the scene's box in the file (min, max). Once, when loaded: every control message asks
        for it (the orbit's pivot), and in Sibenik it took 10 ms of the event loop each time."""
        corners = self.positions.reshape(-1, 3)
        return np.stack([corners.min(axis=0), corners.max(axis=0)])

    def matrix(self, name: str, objects: dict[str, Json]) -> np.ndarray:
        """(4, 4): the object's transform in `objects` (the controls' dicts), identity if unmoved."""
        transform = objects.get(name) or {}
        box = self.boxes[self.object_names.index(name)]
        moved = ObjectTransform(tuple(transform.get("translate", (0.0, 0.0, 0.0))),  # type: ignore[arg-type]
                                tuple(transform.get("rotate_deg", (0.0, 0.0, 0.0))),  # type: ignore[arg-type]
                                float(transform.get("scale", 1.0)))
        return object_matrix(moved, (box[0] + box[1]) / 2.0)

    def drawn(self, objects: dict[str, Json]) -> np.ndarray:
        """(T, 3, 3): the triangles with every moved object where `objects` puts it."""
        positions = self.positions
        for name in objects:
            if name not in self.object_names:
                continue
            if positions is self.positions:
                positions = positions.copy()
            mine = self.object_ids == self.object_names.index(name)
            matrix = self.matrix(name, objects)
            positions[mine] = self.positions[mine] @ matrix[:3, :3].T + matrix[:3, 3]
        return positions

    def outline(self, name: str, objects: dict[str, Json]) -> list[list[float]]:
        """The 8 corners of the object's box in the file, moved as `objects` moves it (x fastest, then
        y, then z: corner i has bit 0 for max x, bit 1 for max y, bit 2 for max z)."""
        low, high = self.boxes[self.object_names.index(name)]
        corners = np.array([[(high if i & bit else low)[axis] for axis, bit in enumerate((1, 2, 4))]
                            for i in range(8)])
        matrix = self.matrix(name, objects)
        return [[round(float(c), 5) for c in corner] for corner in corners @ matrix[:3, :3].T + matrix[:3, 3]]

    def pick(self, camera: Json, aspect: float, x: float, y: float,
             objects: dict[str, Json]) -> tuple[str | None, list[float] | None]:
        """The object seen at (x, y) (fractions of the frame from its top left) and the point hit,
        or (None, None) for the background."""
        origin, direction = view_ray(camera, aspect, x, y)
        distances = ray_triangle_distances(origin, direction, self.drawn(objects))
        nearest = int(np.argmin(distances)) if len(distances) else 0
        if not len(distances) or not np.isfinite(distances[nearest]):
            return None, None
        point = origin + distances[nearest] * direction
        return self.object_names[int(self.object_ids[nearest])], [round(float(v), 5) for v in point]


def view_ray(camera: Json, aspect: float, x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
    """The camera's ray through image point (x, y) (fractions from the top left), as the renderer's
    perspective and look-at matrices draw it: origin and direction (not unit length)."""
    eye = np.array(camera["position"], dtype=np.float64)
    forward = np.array(camera["target"], dtype=np.float64) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.array(camera.get("up", (0.0, 1.0, 0.0)), dtype=np.float64))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    half = math.tan(math.radians(camera["fov_y"]) / 2.0)
    return eye, forward + (2.0 * x - 1.0) * half * aspect * right + (1.0 - 2.0 * y) * half * up


def _load(source: str) -> SceneGeometry:
    scene = load_scene(source)
    positions = scene.positions.astype(np.float64)
    ids = np.asarray(scene.object_ids)
    boxes = np.zeros((len(scene.object_names), 2, 3))
    for index in range(len(scene.object_names)):
        mine = positions[ids == index].reshape(-1, 3)
        if len(mine):
            boxes[index] = mine.min(axis=0), mine.max(axis=0)
    geometry = SceneGeometry(positions, ids, tuple(scene.object_names), boxes)
    geometry.bounds  # noqa: B018 -- computed here, in the loader's thread, not on the event loop
    return geometry


def load(source: str) -> Future:
    """The scene's geometry (a future: loaded once in a thread, kept for the next sessions)."""
    with _lock:
        future = _cache.get(source)
        if future is None or (future.done() and future.exception() is not None):
            future = _cache[source] = _loader.submit(_load, source)
            while len(_cache) > CACHED_SCENES:
                _cache.pop(next(iter(_cache)))
        return future

