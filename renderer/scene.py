"""Scenes: triangle soup sorted by material, Lambertian albedo, a default camera and spot light.

The built-in ``cornell_box`` is the measured Cornell box in metres with a spot light under the ceiling
and needs no files. Any OBJ+MTL or glTF/GLB file loads through trimesh, with ``Kd`` / ``baseColorFactor``
and the diffuse / base-colour texture. The real scenes of ``../shared/scenes`` get hand-set default
views; other files get a camera and light placed from their bounding box.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from renderer.errors import RequestError, quote
from renderer.lights import SpotLight
from renderer.request import Camera

REPO_ROOT = Path(__file__).resolve().parent.parent
SHARED_SCENES_DIR = Path(os.environ.get("ISM_SCENES_DIR", REPO_ROOT.parent / "shared" / "scenes"))
SCENE_SUFFIXES = (".obj", ".glb", ".gltf")
MAX_TRIANGLES = 5_000_000
MAX_TEXTURE_SIZE = 4096

# Reflectances used by physically based renderers for the Cornell box (RGB).
CORNELL_WHITE = (0.725, 0.71, 0.68)
CORNELL_RED = (0.63, 0.065, 0.05)
CORNELL_GREEN = (0.14, 0.45, 0.091)


@dataclass
class Material:
    """A Lambertian material: linear albedo, optionally times an sRGB texture (HxWx4 uint8)."""

    name: str
    albedo: tuple[float, float, float]
    texture: np.ndarray | None = None


@dataclass
class Scene:
    """A triangle scene; triangles are sorted by material so each draws as one range.

    Arrays: ``positions`` (T, 3, 3) float32 metres, ``normals`` (T, 3, 3) float32 unit vertex
    normals, ``uvs`` (T, 3, 2) float32, ``material_ids`` (T,) int32, non-decreasing, ``object_ids``
    (T,) int32 into ``object_names`` (the objects a request can move: see renderer/objects.py).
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

    def material_ranges(self) -> list[tuple[int, int, int]]:
        """(material index, first triangle, triangle count) for each material that has triangles."""
        ids = self.material_ids
        starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
        ends = np.r_[starts[1:], len(ids)]
        return [(int(ids[s]), int(s), int(e - s)) for s, e in zip(starts, ends, strict=True)]


# -- the built-in Cornell box -----------------------------------------------------------------------
# Cornell University's measured data (mm), quads in the order given there.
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
    return _make_scene("cornell_box", tris, None, None, ids, materials, camera, light,
                       "Cornell box: measured data, Cornell University Program of Computer Graphics",
                       objects=(objects, list(CORNELL_OBJECTS)))


BUILTIN_SCENES = {"cornell_box": build_cornell_box}


# -- file scenes ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ScenePreset:
    camera: Camera
    light: SpotLight
    credits: str
    exposure: float = 0.0


SCENE_PRESETS = {
    "cornellbox-original": ScenePreset(
        Camera((0.0, 1.0, 3.4), (0.0, 1.0, 0.0), fov_y=39.3),
        SpotLight((0.0, 1.9, 0.0), (-0.05, 0.0, 0.1), (3.0, 3.0, 3.0), 60.0, 40.0),
        "Cornell box OBJ by Guedis Cardenas and Morgan McGuire (Williams College, 2011), public domain",
    ),
    "cornellbox-sphere": ScenePreset(
        Camera((0.0, 1.0, 3.4), (0.0, 1.0, 0.0), fov_y=39.3),
        SpotLight((0.0, 1.9, 0.0), (-0.05, 0.0, 0.1), (3.0, 3.0, 3.0), 60.0, 40.0),
        "Cornell box OBJ by Guedis Cardenas and Morgan McGuire (Williams College, 2011), public domain",
    ),
    "sibenik": ScenePreset(
        Camera((-17.5, -11.0, 0.0), (0.0, -9.0, 0.0), fov_y=60.0),
        # A wide spot over the nave floor near the crossing: the apse and the vaults above are lit only by
        # the floor's bounce. Indirect is 31% of the final image's mean in Mitsuba (32% here; the spot
        # aimed down the nave before: 21%). Sunlight from outside through the windows would show more
        # (76%) but leaks through the one-sided roof in the ISMs (3.4x Mitsuba's indirect), so not that.
        SpotLight((8.0, -6.0, 0.0), (8.0, -13.5, 0.0), (200.0, 200.0, 200.0), 80.0, 60.0),
        "Sibenik cathedral by Marko Dabrovic (RNA.HR), holes corrected by Kenzie Lamar, textures by "
        "Morgan McGuire (non-commercial use)",
        exposure=1.5,
    ),
    "sponza": ScenePreset(
        Camera((-13.0, 2.0, 0.0), (0.0, 3.5, 0.0), fov_y=60.0),
        SpotLight((8.0, 12.0, 0.5), (-2.0, 0.0, 0.0), (300.0, 300.0, 300.0), 45.0, 30.0),
        "Sponza atrium by Marko Dabrovic",
    ),
}


def _read_mtl_albedos(obj_path: Path) -> dict[str, tuple[float, float, float]]:
    """Exact Kd values from the OBJ's material libraries (trimesh rounds them to 8 bits)."""
    albedos: dict[str, tuple[float, float, float]] = {}
    for line in obj_path.read_text(errors="replace").splitlines():
        if not line.startswith("mtllib"):
            continue
        mtl = obj_path.parent / line.split(maxsplit=1)[1].strip()
        if not mtl.is_file():
            continue
        current = None
        for raw in mtl.read_text(errors="replace").splitlines():
            parts = raw.split("#")[0].split()
            if len(parts) >= 2 and parts[0] == "newmtl":
                current = parts[1]
            elif len(parts) >= 4 and parts[0] == "Kd" and current is not None:
                albedos[current] = (float(parts[1]), float(parts[2]), float(parts[3]))
    return albedos


def _texture_array(image: object) -> np.ndarray | None:
    """A PIL image as HxWx4 uint8 rows top-first, downscaled to MAX_TEXTURE_SIZE."""
    if image is None:
        return None
    from PIL import Image

    assert isinstance(image, Image.Image)
    image = image.convert("RGBA")
    if max(image.size) > MAX_TEXTURE_SIZE:
        image.thumbnail((MAX_TEXTURE_SIZE, MAX_TEXTURE_SIZE))
    return np.asarray(image, dtype=np.uint8)


def _material_of(visual: object, exact_kd: dict[str, tuple[float, float, float]]) -> Material:
    material = getattr(visual, "material", None)
    name = str(getattr(material, "name", None) or "default")
    albedo: tuple[float, float, float] = (0.8, 0.8, 0.8)
    image = None
    if material is not None and hasattr(material, "baseColorFactor"):  # glTF PBR
        factor = material.baseColorFactor
        if factor is not None:
            factor = np.asarray(factor, dtype=np.float64)
            factor = factor / 255.0 if factor.dtype.kind != "f" or factor.max() > 1.0 else factor
            albedo = (float(factor[0]), float(factor[1]), float(factor[2]))
        else:
            albedo = (1.0, 1.0, 1.0)
        image = material.baseColorTexture
    elif material is not None:
        if name in exact_kd:
            albedo = exact_kd[name]
        elif getattr(material, "diffuse", None) is not None:
            albedo = tuple(float(c) / 255.0 for c in material.diffuse[:3])  # type: ignore[assignment]
        image = getattr(material, "image", None)
    return Material(name, albedo, _texture_array(image))


def load_scene_file(path: Path) -> Scene:
    """Load an OBJ/glTF/GLB file into a :class:`Scene` through trimesh."""
    import trimesh

    if path.suffix.lower() not in SCENE_SUFFIXES:
        raise RequestError("scene", f"{path.name}: unsupported format (use {', '.join(SCENE_SUFFIXES)})")
    is_obj = path.suffix.lower() == ".obj"
    obj_groups = _obj_groups(path) if is_obj else []
    # An OBJ with several o/g groups loads one part per group, so each group can move as an object;
    # trimesh does not keep their names, so they are matched to the file's groups by order and
    # triangle count (see _part_names). Otherwise parts are per material, as trimesh merges them.
    split = len(obj_groups) > 1
    try:
        loaded = trimesh.load(str(path), force="scene", process=False,
                              **({"group_material": False, "split_object": True} if split else {}))
    except Exception as exc:
        # Only the file's name: the message may reach a web client, the folder must not.
        reason = str(exc).replace(str(path.resolve()), path.name).replace(str(path), path.name)
        raise RequestError("scene", f"could not load {path.name}: {quote(reason, 200)}") from None
    exact_kd = _read_mtl_albedos(path) if path.suffix.lower() == ".obj" else {}
    materials: list[Material] = []
    index_of: dict[tuple[str, int], int] = {}
    parts: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, str]] = []
    for node in loaded.graph.nodes_geometry:
        transform, geometry_name = loaded.graph[node]
        mesh = loaded.geometry[geometry_name]
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            continue
        material = _material_of(mesh.visual, exact_kd)
        key = (material.name, id(getattr(mesh.visual, "material", None)))
        if key not in index_of:
            index_of[key] = len(materials)
            materials.append(material)
        vertices = trimesh.transform_points(mesh.vertices, transform)
        normal_matrix = np.linalg.inv(transform[:3, :3]).T
        normals = mesh.vertex_normals @ normal_matrix.T
        uv = getattr(mesh.visual, "uv", None)
        uv = np.zeros((len(mesh.vertices), 2)) if uv is None or len(uv) != len(mesh.vertices) else uv
        faces = mesh.faces
        parts.append((index_of[key], vertices[faces], normals[faces], np.asarray(uv)[faces], str(node)))
    if not parts:
        raise RequestError("scene", f"{path.name} holds no triangles")
    names = _part_names(parts, obj_groups, split, is_obj, path.stem, materials)
    object_names = list(dict.fromkeys(names))
    part_objects = [object_names.index(n) for n in names]
    order = sorted(range(len(parts)), key=lambda i: parts[i][0])  # stable: by material, then file order
    parts, part_objects = [parts[i] for i in order], [part_objects[i] for i in order]
    tris = np.concatenate([p[1] for p in parts])
    if len(tris) > MAX_TRIANGLES:
        raise RequestError("scene", f"{path.name} has {len(tris)} triangles; at most {MAX_TRIANGLES} are supported")
    ids = np.concatenate([np.full(len(p[1]), p[0]) for p in parts])
    preset = SCENE_PRESETS.get(path.stem.lower())
    camera, light = (preset.camera, preset.light) if preset else _auto_camera_light(tris)
    return _make_scene(
        path.stem, tris, np.concatenate([p[2] for p in parts]), np.concatenate([p[3] for p in parts]), ids,
        materials, camera, light, preset.credits if preset else "", key=str(path.resolve()),
        objects=(np.concatenate([np.full(len(p[1]), o) for p, o in zip(parts, part_objects, strict=True)]),
                 object_names), exposure=preset.exposure if preset else 0.0,
    )


def _obj_groups(path: Path) -> list[tuple[str, int]]:
    """The OBJ's o/g groups that hold faces, in file order: (name, triangles after fan triangulation)."""
    groups: list[tuple[str, int]] = []
    name, triangles = path.stem, 0
    with path.open(errors="replace") as lines:
        for line in lines:
            if line.startswith(("o ", "g ")):
                if triangles:
                    groups.append((name, triangles))
                name, triangles = line[2:].strip() or path.stem, 0
            elif line.startswith("f "):
                triangles += max(len(line.split()) - 3, 0)
    if triangles:
        groups.append((name, triangles))
    return groups


def _part_names(parts: list, obj_groups: list[tuple[str, int]], split: bool, is_obj: bool, stem: str,
                materials: list[Material]) -> list[str]:
    """Object names of the loaded parts: glTF node names; an OBJ's group names where the parts match
    the file's groups one to one in order and triangle count; where they do not (a file whose groups
    and materials interleave), its materials' names; a single-group OBJ is one object."""
    if not is_obj:
        return [p[4] for p in parts]
    if not split:
        return [stem] * len(parts)
    if [len(p[1]) for p in parts] == [count for _, count in obj_groups]:
        return [name for name, _ in obj_groups]
    return [materials[p[0]].name for p in parts]


def _auto_camera_light(tris: np.ndarray) -> tuple[Camera, SpotLight]:
    """A view from the +z side of the bounding box and a spot light above its centre, aimed down."""
    lo, hi = tris.reshape(-1, 3).min(axis=0), tris.reshape(-1, 3).max(axis=0)
    centre, size = (lo + hi) / 2, hi - lo
    diagonal = float(np.linalg.norm(size))
    eye = centre + np.array([0.0, 0.1 * size[1], 0.5 * size[2] + 1.2 * max(size[0], size[1])])
    camera = Camera(tuple(eye.tolist()), tuple(centre.tolist()), fov_y=50.0)  # type: ignore[arg-type]
    light_pos = centre + np.array([0.0, 0.45 * size[1], 0.0])
    power = max(diagonal, 1e-3) ** 2
    light = SpotLight(
        tuple(light_pos.tolist()), tuple((centre - np.array([0, size[1], 0])).tolist()),  # type: ignore[arg-type]
        (power, power, power), 60.0, 45.0,
    )
    return camera, light


def _make_scene(
    name: str, tris: np.ndarray, normals: np.ndarray | None, uvs: np.ndarray | None, ids: np.ndarray,
    materials: list[Material], camera: Camera, light: SpotLight, credits: str, key: str = "",
    objects: tuple[np.ndarray, list[str]] | None = None, exposure: float = 0.0,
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
        default_camera=camera, default_light=light, credits=credits, key=key or name,
        object_ids=np.asarray(object_ids)[keep].astype(np.int32), object_names=list(object_names),
        default_exposure=exposure,
    )


def resolve_scene_path(name: str, base_dir: str | None = None) -> Path:
    """Find a scene file: as given, then relative to the request's folder, then the shared scenes."""
    candidates = [Path(name)]
    if base_dir is not None:
        candidates.append(Path(base_dir) / name)
    candidates.append(SHARED_SCENES_DIR / name)
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise RequestError("scene", f"{quote(name)} is neither a built-in scene ({', '.join(BUILTIN_SCENES)}) nor a file")


def load_scene(name: str, base_dir: str | None = None) -> Scene:
    """A built-in scene by name, or a scene file by path."""
    if name in BUILTIN_SCENES:
        return BUILTIN_SCENES[name]()
    return load_scene_file(resolve_scene_path(name, base_dir))
