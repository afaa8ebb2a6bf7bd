"""The built-in ``cornell_box``: the measured Cornell box in metres (seven named objects) with a spot
light under the ceiling; it needs no files."""

from __future__ import annotations

import numpy as np

from renderer.camera import Camera
from renderer.lights import SpotLight
from renderer.scenes.model import Material, Scene, make_scene

# Reflectances used by physically based renderers for the Cornell box (RGB).
CORNELL_WHITE = (0.725, 0.71, 0.68)
CORNELL_RED = (0.63, 0.065, 0.05)
CORNELL_GREEN = (0.14, 0.45, 0.091)


_CORNELL_QUADS_MM = {
    "floor": ([552.8, 0, 0], [0, 0, 0], [0, 0, 559.2], [549.6, 0, 559.2]),
    "ceiling": ([556.0, 548.8, 0], [556.0, 548.8, 559.2], [0, 548.8, 559.2], [0, 548.8, 0]),
    "back": ([549.6, 0, 559.2], [0, 0, 559.2], [0, 548.8, 559.2], [556.0, 548.8, 559.2]),
    "green": ([0, 0, 559.2], [0, 0, 0], [0, 548.8, 0], [0, 548.8, 559.2]),
    "red": ([552.8, 0, 0], [549.6, 0, 559.2], [556.0, 548.8, 559.2], [556.0, 548.8, 0]),
}
_CORNELL_WALL_NAMES = {"floor": "floor", "ceiling": "ceiling", "back": "back_wall", "green": "left_wall",
                       "red": "right_wall"}
CORNELL_OBJECTS = ("floor", "ceiling", "back_wall", "left_wall", "right_wall", "short_block", "tall_block")
_SHORT_BLOCK_MM = [[130, 165, 65], [82, 165, 225], [240, 165, 272], [290, 165, 114]]
_TALL_BLOCK_MM = [[423, 330, 247], [265, 330, 296], [314, 330, 456], [472, 330, 406]]


def _block_quads(top: list[list[float]]) -> list[np.ndarray]:
    """The top and four sides of a block standing on the floor."""
    top_arr = np.array(top, dtype=np.float64)
    bottom = top_arr.copy()
    bottom[:, 1] = 0.0
    quads = [top_arr]
    for i in range(4):
        j = (i + 1) % 4
        quads.append(np.array([bottom[i], top_arr[i], top_arr[j], bottom[j]]))
    return quads


def _oriented_quad_triangles(quad: np.ndarray, toward: np.ndarray, outward: bool) -> np.ndarray:
    """Two triangles of a planar quad, wound so the normal faces `toward` (or away, if outward)."""
    tris = np.array([[quad[0], quad[1], quad[2]], [quad[0], quad[2], quad[3]]])
    normal = np.cross(quad[1] - quad[0], quad[2] - quad[0])
    facing = np.dot(normal, toward - quad.mean(axis=0)) > 0
    if facing == outward:
        tris = tris[:, ::-1]
    return tris


def build_cornell_box() -> Scene:
    """The measured Cornell box (metres), white/red/green walls, two blocks, a spot under the ceiling."""
    centre = np.array([278.0, 274.4, 279.6])
    materials = [Material("white", CORNELL_WHITE), Material("red", CORNELL_RED), Material("green", CORNELL_GREEN)]
    groups: dict[int, list[tuple[int, np.ndarray]]] = {0: [], 1: [], 2: []}  # material: (object, triangles)
    for name, quad in _CORNELL_QUADS_MM.items():
        material = {"red": 1, "green": 2}.get(name, 0)
        triangles = _oriented_quad_triangles(np.array(quad, dtype=np.float64), centre, False)
        groups[material].append((CORNELL_OBJECTS.index(_CORNELL_WALL_NAMES[name]), triangles))
    for name, block in (("short_block", _SHORT_BLOCK_MM), ("tall_block", _TALL_BLOCK_MM)):
        block_centre = np.mean(np.array(block, dtype=np.float64), axis=0) * np.array([1, 0.5, 1])
        for quad in _block_quads(block):
            groups[0].append((CORNELL_OBJECTS.index(name), _oriented_quad_triangles(quad, block_centre, True)))
    tris = np.concatenate([t for m in (0, 1, 2) for _, t in groups[m]]) / 1000.0
    ids = np.concatenate([np.full(len(t), m) for m in (0, 1, 2) for _, t in groups[m]])
    objects = np.concatenate([np.full(len(t), o) for m in (0, 1, 2) for o, t in groups[m]])
    camera = Camera(position=(0.278, 0.273, -0.8), target=(0.278, 0.273, 0.0), fov_y=39.3)
    light = SpotLight(
        position=(0.278, 0.53, 0.28), target=(0.25, 0.0, 0.30), intensity=(1.0, 1.0, 1.0),
        cutoff_deg=60.0, beam_deg=40.0,
    )
    return make_scene("cornell_box", tris, None, None, ids, materials, camera, light,
                       "Cornell box: measured data, Cornell University Program of Computer Graphics",
                       objects=(objects, list(CORNELL_OBJECTS)))


BUILTIN_SCENES = {"cornell_box": build_cornell_box}
