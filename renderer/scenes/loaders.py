"""Scene files: any OBJ+MTL or glTF/GLB file loads through trimesh, with ``Kd`` / ``baseColorFactor``
and the diffuse / base-colour texture, by path or by name in the scene folders."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from renderer.camera import Camera
from renderer.errors import RequestError, quote
from renderer.lights import SpotLight
from renderer.scenes.cornell import BUILTIN_SCENES
from renderer.scenes.model import MAX_TEXTURE_SIZE, MAX_TRIANGLES, Material, Scene, make_scene
from renderer.scenes.presets import SCENE_PRESETS

REPO_ROOT = Path(__file__).resolve().parents[2]
SCENES_DIR = Path(os.environ.get("ISM_SCENES_DIR", REPO_ROOT / "scenes"))  # the project's scenes/
SCENE_SUFFIXES = (".obj", ".glb", ".gltf")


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
    return make_scene(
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



def resolve_scene_path(name: str, base_dir: str | None = None) -> Path:
    """Find a scene file: as given, then relative to the request's folder, then the project's scenes/."""
    candidates = [Path(name)]
    if base_dir is not None:
        candidates.append(Path(base_dir) / name)
    candidates.append(SCENES_DIR / name)
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise RequestError("scene", f"{quote(name)} is neither a built-in scene ({', '.join(BUILTIN_SCENES)}) nor a file")


def load_scene(name: str, base_dir: str | None = None) -> Scene:
    """A built-in scene by name, or a scene file by path."""
    if name in BUILTIN_SCENES:
        return BUILTIN_SCENES[name]()
    return load_scene_file(resolve_scene_path(name, base_dir))
