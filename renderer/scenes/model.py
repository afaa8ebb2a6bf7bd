"""The scene model: triangle soup sorted by material, Lambertian albedo, named objects, the default
camera, spot light and exposure a scene is first shown with, and the bounds on what a scene file may
hold (checked before it is parsed: renderer/scenes/loaders.py)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from renderer.camera import Camera
from renderer.errors import RequestError, quote
from renderer.lights import SpotLight

MAX_TRIANGLES = 5_000_000
MAX_TEXTURE_SIZE = 4096  # larger textures are downscaled to this
MAX_COORDINATE = 1.0e5  # metres: a scene's camera and light, placed around it, stay within the request's 1e6


@dataclass(frozen=True)
class SceneLimits:
    """What a scene file may declare, checked before it is parsed (the server sets its own: ISM_MAX_SCENE_*).
    The defaults keep a load here under about 15 s and 1.5 GB (a million triangles of OBJ: 13 s, 1.3 GB)."""

    max_bytes: int = 128 << 20  # the file itself
    max_triangles: int = 1_000_000  # OBJ faces after fan triangulation; glTF indices / 3, per node instance
    max_vertices: int = 3_000_000
    max_texture_side: int = 8192  # pixels, before the downscale to MAX_TEXTURE_SIZE
    load_s: float = 30.0  # the render process stops a load that takes longer (server/render_child.py)

    def check_counts(self, scene: str, vertices: int, triangles: int) -> None:
        """Raise :class:`RequestError` naming ``scene`` for a file that declares too much geometry."""
        for count, bound, what, setting in ((triangles, self.max_triangles, "triangles", "TRIANGLES"),
                                            (vertices, self.max_vertices, "vertices", "VERTICES")):
            if count > bound:
                raise RequestError("scene", f"{scene} declares {count} {what}; this server loads at most "
                                            f"{bound} (ISM_MAX_SCENE_{setting})")

    def check_texture(self, scene: str, name: str, width: int, height: int) -> None:
        if max(width, height) > self.max_texture_side:
            raise RequestError("scene", f"{scene}: texture {quote(name)} is {width}x{height}; this server loads "
                                        f"textures of at most {self.max_texture_side} pixels a side "
                                        "(ISM_MAX_TEXTURE_SIDE)")


_limits = [SceneLimits()]


def scene_limits() -> SceneLimits:
    """The bounds scene files are loaded under (this process's)."""
    return _limits[0]


def set_scene_limits(limits: SceneLimits) -> None:
    """Load scene files under `limits` from now on (the render process sets the server's at its start)."""
    _limits[0] = limits


@dataclass
class Material:
    """A Lambertian material: linear albedo, optionally times an sRGB texture (HxWx4 uint8).

    ``double_sided`` False: the surface is seen from its front only (counter-clockwise), as a glTF
    material without ``doubleSided`` is, and the camera's G-buffer culls its back faces. The lights'
    maps and the ISMs still draw both sides, so a one-sided wall seen from behind by a light occludes."""

    name: str
    albedo: tuple[float, float, float]
    texture: np.ndarray | None = None
    double_sided: bool = True


@dataclass
class Scene:
    """A triangle scene; triangles are sorted by material so each draws as one range.

    Arrays: ``positions`` (T, 3, 3) float32 metres, ``normals`` (T, 3, 3) float32 unit vertex
    normals, ``uvs`` (T, 3, 2) float32, ``material_ids`` (T,) int32, non-decreasing, ``object_ids``
    (T,) int32 into ``object_names`` (the objects a request can move: see renderer/scenes/objects.py).
    """

    name: str
    positions: np.ndarray
    normals: np.ndarray
    uvs: np.ndarray
    material_ids: np.ndarray
    materials: list[Material]
    default_camera: Camera
    default_light: SpotLight
    credits: str = ""
    key: str = field(default="")
    notes: tuple[str, ...] = ()  # what a viewer should know of how the file is shown (specular materials)
    default_exposure: float = 0.0  # stops: what the demo page starts the scene with
    object_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    object_names: list[str] = field(default_factory=lambda: ["scene"])

    def __post_init__(self) -> None:
        if len(self.object_ids) != len(self.positions):
            self.object_ids = np.zeros(len(self.positions), np.int32)

    @property
    def triangle_count(self) -> int:
        return int(self.positions.shape[0])

    @cached_property
    def bounds(self) -> np.ndarray:
        """(2, 3) float64: min and max corner."""
        flat = self.positions.reshape(-1, 3).astype(np.float64)
        return np.stack([flat.min(axis=0), flat.max(axis=0)])

    @property
    def diagonal(self) -> float:
        return float(np.linalg.norm(self.bounds[1] - self.bounds[0]))

    @cached_property
    def triangle_areas(self) -> np.ndarray:
        """(T,) float64 world-space triangle areas, m^2."""
        p = self.positions.astype(np.float64)
        return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)

    def vertex_rows(self, positions: np.ndarray | None = None, normals: np.ndarray | None = None) -> np.ndarray:
        """(T * 3, 8) float32 soup vertices, position, normal and uv each, as the GPU buffers hold them:
        of this scene's triangles, or of `positions` and `normals` (objects moved) with its uvs."""
        positions = self.positions if positions is None else positions
        normals = self.normals if normals is None else normals
        rows = np.concatenate([positions, normals, self.uvs], axis=2).reshape(-1, 8)
        return np.ascontiguousarray(rows, dtype=np.float32)

    @cached_property
    def shared_vertices(self) -> tuple[np.ndarray, np.ndarray]:
        """The soup as indexed vertices, for drawing: (V,) the soup vertex (of T * 3) that stands for each
        distinct vertex, in order of first use, and (T * 3,) uint32 indices into those. Vertices are one
        only where position, normal, uv and object are equal bit for bit, so a moved object moves every
        use of a vertex alike. llvmpipe shades a vertex once per use in a soup: indexed, Sponza's 199,335
        soup vertices are 66,336 (its whole scene drawn at 512x512, 20.8 -> 16.0 ms)."""
        soup = self.vertex_rows()
        keys = np.empty((len(soup), 9), np.uint32)
        keys[:, :8] = soup.view(np.uint32)
        keys[:, 8] = np.repeat(self.object_ids, 3)
        _, first, inverse = np.unique(keys.view(np.dtype((np.void, 36))).ravel(), return_index=True,
                                      return_inverse=True)
        order = np.argsort(first)
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        return first[order], rank[inverse.ravel()].astype(np.uint32)

    def material_ranges(self) -> list[tuple[int, int, int]]:
        """(material index, first triangle, triangle count) for each material that has triangles."""
        ids = self.material_ids
        starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
        ends = np.r_[starts[1:], len(ids)]
        return [(int(ids[s]), int(s), int(e - s)) for s, e in zip(starts, ends, strict=True)]


# -- the built-in Cornell box -----------------------------------------------------------------------
# Cornell University's measured data (mm), quads in the order given there.


def make_scene(
    name: str, tris: np.ndarray, normals: np.ndarray | None, uvs: np.ndarray | None, ids: np.ndarray,
    materials: list[Material], camera: Camera, light: SpotLight, credits: str, key: str = "",
    objects: tuple[np.ndarray, list[str]] | None = None, exposure: float = 0.0, notes: tuple[str, ...] = (),
) -> Scene:
    """Drop degenerate triangles, fill missing normals with face normals, fix dtypes."""
    tris = np.asarray(tris, dtype=np.float64)
    face_normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    area2 = np.linalg.norm(face_normals, axis=1)
    keep = area2 > 1e-12
    face_normals = face_normals[keep] / area2[keep, None]
    tris = tris[keep]
    if normals is None:
        normals = np.repeat(face_normals[:, None, :], 3, axis=1)
    else:
        normals = np.asarray(normals, dtype=np.float64)[keep]
        length = np.linalg.norm(normals, axis=2, keepdims=True)
        bad = ~np.isfinite(length) | (length < 1e-8)
        normals = np.where(bad, face_normals[:, None, :], normals / np.maximum(length, 1e-8))
    uvs = np.zeros((len(tris), 3, 2)) if uvs is None else np.asarray(uvs)[keep]
    object_ids, object_names = objects if objects is not None else (np.zeros(len(keep), np.int32), [name])
    return Scene(
        name=name, positions=tris.astype(np.float32), normals=normals.astype(np.float32),
        uvs=uvs.astype(np.float32), material_ids=np.asarray(ids)[keep].astype(np.int32), materials=materials,
        default_camera=camera, default_light=light, credits=credits, key=key or name, notes=tuple(notes),
        object_ids=np.asarray(object_ids)[keep].astype(np.int32), object_names=list(object_names),
        default_exposure=exposure,
    )

