"""Scene files: any OBJ+MTL or glTF/GLB file loads through trimesh, with ``Kd`` / ``baseColorFactor``
and the diffuse / base-colour texture, by path or by name in the scene folders. The objects a request
moves are a glTF's nodes and an OBJ's ``o`` / ``g`` groups (else its materials: renderer/scenes/obj_groups.py),
by safe, unique names.

A file is checked before it is parsed (:func:`check_scene_file`: its size, the vertices and triangles
it declares, its textures' dimensions, no reference outside its folder), and whatever goes wrong while
parsing is told in this module's own words: an error may reach a web client, and a loader's own
message can name folders.
"""

from __future__ import annotations

import io
import json
import os
import struct
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from renderer.errors import RequestError, quote
from renderer.scenes.cornell import BUILTIN_SCENES
from renderer.scenes.model import (
    MAX_COORDINATE,
    MAX_TEXTURE_SIZE,
    MAX_TRIANGLES,
    Material,
    Scene,
    SceneLimits,
    make_scene,
    scene_limits,
)
from renderer.scenes.obj_groups import ObjSummary, chosen_groups, group_names, safe_names, scan_obj, tag_of, tagged_text
from renderer.scenes.presets import SCENE_PRESETS, derived_view

REPO_ROOT = Path(__file__).resolve().parents[2]
SCENES_DIR = Path(os.environ.get("ISM_SCENES_DIR", REPO_ROOT / "scenes"))  # the project's scenes/
SCENE_SUFFIXES = (".obj", ".glb", ".gltf")


def _inside(folder: Path, name: str) -> Path | None:
    """`name` (as a file refers to another) resolved inside `folder`, else None (a missing file too)."""
    candidate = (folder / name).resolve()
    return candidate if candidate.is_relative_to(folder.resolve()) and candidate.is_file() else None


def _mtl_statements(folder: Path, libraries: list[str]) -> Iterator[tuple[Path, list[str]]]:
    """(the library's path, a statement's words) of the OBJ's material libraries inside its folder."""
    for library in libraries:
        mtl = _inside(folder, library)
        if mtl is None:
            continue
        for raw in mtl.read_text(errors="replace").splitlines():
            parts = raw.split("#")[0].split()
            if len(parts) >= 2:
                yield mtl, parts


Colours = dict[str, tuple[float, float, float]]


def _read_mtl_colours(obj_path: Path, libraries: list[str]) -> dict[str, Colours]:
    """Exact Kd and Ks values from the OBJ's material libraries, by statement then material (trimesh
    rounds them to 8 bits, and drops Ks)."""
    colours: dict[str, Colours] = {"Kd": {}, "Ks": {}}
    current = None
    for _, parts in _mtl_statements(obj_path.parent, libraries):
        if parts[0] == "newmtl":
            current = parts[1]
        elif len(parts) >= 4 and parts[0] in colours and current is not None:
            colours[parts[0]][current] = (float(parts[1]), float(parts[2]), float(parts[3]))
    return colours


def _specular_note(kd: Colours, ks: Colours) -> tuple[str, ...]:
    """A note naming the materials whose Ks outweighs their Kd (a mirror sphere: Kd 0.01, Ks 0.95):
    this renderer and the reference it is measured against are Lambertian, so those come out dark."""
    names = [name for name, value in ks.items() if max(value) > max(kd.get(name, (0.0,)))]
    if not names:
        return ()
    return (f"{', '.join(names)}: mostly specular (Ks over Kd), shown by their diffuse part only: this "
            "renderer and its reference are Lambertian",)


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
    double_sided = True  # an OBJ knows no sides: both are shaded
    if material is not None and hasattr(material, "baseColorFactor"):  # glTF PBR
        double_sided = bool(getattr(material, "doubleSided", False))  # glTF's default is one-sided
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
    return Material(name, albedo, _texture_array(image), double_sided)


def load_scene_file(path: Path, limits: SceneLimits | None = None) -> Scene:
    """Load an OBJ/glTF/GLB file into a :class:`Scene` through trimesh, within `limits` (default: this
    process's, :func:`renderer.scenes.model.scene_limits`); raises :class:`RequestError` naming ``scene``."""
    if path.suffix.lower() not in SCENE_SUFFIXES:
        raise RequestError("scene", f"{path.name}: unsupported format (use {', '.join(SCENE_SUFFIXES)})")
    obj = check_scene_file(path, limits or scene_limits())
    try:
        return _load_checked(path, obj)
    except RequestError:
        raise
    except Exception as exc:  # the loader's own message may name folders: ours names the file only
        raise load_failure(path, exc) from None


def load_failure(path: Path, exc: BaseException) -> RequestError:
    """The project's words for what went wrong loading `path` (never the loader's text)."""
    text = str(exc)
    if "escapes resolver root" in text or isinstance(exc, PermissionError):
        why = "it refers to a file outside its folder"
    elif isinstance(exc, FileNotFoundError | KeyError):
        why = "it refers to a file or buffer that is missing"
    elif isinstance(exc, json.JSONDecodeError | UnicodeDecodeError):
        why = "it is not valid JSON or text"
    elif isinstance(exc, MemoryError):
        why = "it does not fit in this server's memory"
    else:
        why = f"its data could not be read ({type(exc).__name__})"
    return RequestError("scene", f"could not load {path.name}: {why}")


def _load_trimesh(path: Path, obj: ObjSummary | None) -> tuple[Any, Callable[[str], int], list[str]]:
    """The file through trimesh, a loaded part's object index from its geometry name, the names of
    those objects (empty: the parts' material names); an OBJ's groups as in renderer/scenes/obj_groups.py."""
    import trimesh

    chosen = chosen_groups(obj) if obj is not None else None
    if chosen is None or len(chosen[1]) == 1:  # trimesh's parts: per material (a glTF: per node)
        names = group_names(chosen[1], path.stem) if chosen else []
        return trimesh.load(str(path), force="scene", process=False), lambda _: 0, names
    kind, groups = chosen
    tagged = io.BytesIO(tagged_text(path.read_bytes(), kind, groups))
    loaded = trimesh.load(tagged, file_type="obj", force="scene", process=False, split_objects=True,
                          resolver=trimesh.resolvers.FilePathResolver(str(path)))

    def object_of(geometry: str) -> int:
        tag = tag_of(geometry)
        if tag is None or not 0 <= tag < len(groups):
            raise ValueError(f"an OBJ part without its group ({geometry[:40]})")
        return tag

    return loaded, object_of, group_names(groups, path.stem)


def _load_checked(path: Path, obj: ObjSummary | None) -> Scene:
    import trimesh

    loaded, object_of, object_names = _load_trimesh(path, obj)
    colours = _read_mtl_colours(path, obj.libraries) if obj is not None else {"Kd": {}, "Ks": {}}
    exact_kd = colours["Kd"]
    materials: list[Material] = []
    index_of: dict[tuple[str, int], int] = {}
    parts: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, str | int]] = []
    for node in loaded.graph.nodes_geometry:
        transform, geometry_name = loaded.graph[node]
        mesh = loaded.geometry[geometry_name]
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            continue
        material = getattr(mesh.visual, "material", None)
        key = (str(getattr(material, "name", None) or "default"), id(material))
        if key not in index_of:  # a material shared by several parts is converted (its texture too) once
            index_of[key] = len(materials)
            materials.append(_material_of(mesh.visual, exact_kd))
        vertices = trimesh.transform_points(mesh.vertices, transform)
        normal_matrix = np.linalg.inv(transform[:3, :3]).T
        normals = mesh.vertex_normals @ normal_matrix.T
        uv = getattr(mesh.visual, "uv", None)
        uv = np.zeros((len(mesh.vertices), 2)) if uv is None or len(uv) != len(mesh.vertices) else uv
        # A mirroring transform turns counter-clockwise faces clockwise (glTF: the determinant's sign
        # gives the winding); reversed, every front face is counter-clockwise in world space.
        faces = mesh.faces if np.linalg.det(transform[:3, :3]) >= 0 else mesh.faces[:, ::-1]
        owner = object_of(geometry_name) if object_names else str(node) if obj is None else key[0]
        parts.append((index_of[key], vertices[faces], normals[faces], np.asarray(uv)[faces], owner))
    if not parts:
        raise RequestError("scene", f"{path.name} holds no triangles")
    if not object_names:  # glTF nodes, or an OBJ's materials (one material: the file)
        raw = [str(p[4]) for p in parts] if obj is None or len(index_of) > 1 else [path.stem] * len(parts)
        distinct = list(dict.fromkeys(raw))
        if obj is not None:  # an OBJ's materials in the order its faces first use them
            rank = {name: i for i, name in enumerate(obj.materials)}
            distinct.sort(key=lambda name: rank.get(name, len(rank)))
        object_names = safe_names(distinct)
        part_objects = [distinct.index(name) for name in raw]
    else:
        part_objects = [int(p[4]) for p in parts]
    order = sorted(range(len(parts)), key=lambda i: parts[i][0])  # stable: by material, then file order
    parts, part_objects = [parts[i] for i in order], [part_objects[i] for i in order]
    tris = np.concatenate([p[1] for p in parts])
    if len(tris) > MAX_TRIANGLES:
        raise RequestError("scene", f"{path.name} has {len(tris)} triangles; at most {MAX_TRIANGLES} are supported")
    _check_geometry(path, tris)
    ids = np.concatenate([np.full(len(p[1]), p[0]) for p in parts])
    preset = SCENE_PRESETS.get(path.stem.lower())
    camera, light, exposure = (preset.camera, preset.light, preset.exposure) if preset else derived_view(tris)
    return make_scene(
        path.stem, tris, np.concatenate([p[2] for p in parts]), np.concatenate([p[3] for p in parts]), ids,
        materials, camera, light, preset.credits if preset else "", key=str(path.resolve()),
        objects=(np.concatenate([np.full(len(p[1]), o) for p, o in zip(parts, part_objects, strict=True)]),
                 object_names), exposure=exposure,
        notes=_specular_note(exact_kd, colours["Ks"]),
    )


def _check_geometry(path: Path, tris: np.ndarray) -> None:
    """Finite coordinates within MAX_COORDINATE and some triangle with an area (the scene's camera and
    light are placed from its box)."""
    if not np.isfinite(tris).all() or float(np.abs(tris).max()) > MAX_COORDINATE:
        raise RequestError("scene", f"{path.name} has coordinates that are not finite or beyond "
                                    f"+-{MAX_COORDINATE:g} m")
    edges = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    if not (np.linalg.norm(edges, axis=1) > 1e-12).any():
        raise RequestError("scene", f"{path.name} holds no triangle with an area")


# -- before parsing: what the file declares -------------------------------------------------------
def check_scene_file(path: Path, limits: SceneLimits) -> ObjSummary | None:
    """Refuse a file over `limits` before it is parsed (RequestError naming ``scene``); an OBJ's summary."""
    size = path.stat().st_size
    if size > limits.max_bytes:
        raise RequestError("scene", f"{path.name} is {size / 2**20:.0f} MiB; this server loads at most "
                                    f"{limits.max_bytes / 2**20:.0f} MiB (ISM_MAX_SCENE_BYTES)")
    if path.suffix.lower() == ".obj":
        obj = scan_obj(path, limits)
        counts = (obj.vertices, obj.triangles)
        textures = _mtl_textures(path.parent, obj.libraries)
    else:
        obj = None
        gltf, binary = _read_gltf(path)
        counts = _gltf_counts(gltf)
        textures = _gltf_textures(path, gltf, binary)
    limits.check_counts(path.name, *counts)
    for name, source in textures:
        _check_texture(path.name, name, source, limits)
    return obj


def _mtl_textures(folder: Path, libraries: list[str]) -> list[tuple[str, Any]]:
    """The image files the material libraries name (inside the OBJ's folder; trimesh reads no other)."""
    images = [(parts[-1], _inside(mtl.parent, parts[-1])) for mtl, parts in _mtl_statements(folder, libraries)
              if parts[0].startswith("map_") or parts[0] in ("bump", "disp", "decal")]
    return [(name, image) for name, image in images if image is not None]


def _read_gltf(path: Path) -> tuple[dict[str, Any], bytes]:
    """A glTF's JSON and, for a GLB, its binary chunk."""
    data = path.read_bytes()
    binary = b""
    if path.suffix.lower() == ".glb":
        if len(data) < 20 or data[:4] != b"glTF":
            raise RequestError("scene", f"could not load {path.name}: it is not a GLB file")
        length, kind = struct.unpack_from("<I4s", data, 12)
        text, rest = data[20:20 + length], data[20 + length:]
        if kind != b"JSON":
            raise RequestError("scene", f"could not load {path.name}: its first chunk is not JSON")
        if len(rest) >= 8 and rest[4:8] == b"BIN\x00":
            binary = rest[8:8 + struct.unpack_from("<I", rest)[0]]
    else:
        text = data
    try:
        gltf = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise load_failure(path, exc) from None
    if not isinstance(gltf, dict):
        raise RequestError("scene", f"could not load {path.name}: it is not a glTF object")
    return gltf, binary


def _items(gltf: dict[str, Any], key: str) -> list[dict[str, Any]]:
    items = gltf.get(key)
    return [i if isinstance(i, dict) else {} for i in items] if isinstance(items, list) else []


def _gltf_counts(gltf: dict[str, Any]) -> tuple[int, int]:
    """Vertices and triangles the glTF declares, each mesh counted once per node that draws it."""
    accessors = _items(gltf, "accessors")

    def count(index: Any) -> int:
        ok = isinstance(index, int) and 0 <= index < len(accessors) and isinstance(accessors[index].get("count"), int)
        return max(int(accessors[index]["count"]), 0) if ok else 0

    meshes = []
    for mesh in _items(gltf, "meshes"):
        vertices = triangles = 0
        for primitive in _items(mesh, "primitives"):
            attributes = primitive.get("attributes")
            positions = count(attributes.get("POSITION")) if isinstance(attributes, dict) else 0
            indices = count(primitive.get("indices")) if "indices" in primitive else positions
            mode = primitive.get("mode", 4)
            vertices += positions
            triangles += indices // 3 if mode == 4 else max(indices - 2, 0) if mode in (5, 6) else 0
        meshes.append((vertices, triangles))
    uses = [node["mesh"] for node in _items(gltf, "nodes") if isinstance(node.get("mesh"), int)]
    drawn = [meshes[i] for i in uses if 0 <= i < len(meshes)] or meshes
    return sum(v for v, _ in drawn), sum(t for _, t in drawn)


def _gltf_textures(path: Path, gltf: dict[str, Any], binary: bytes) -> list[tuple[str, Any]]:
    """The glTF's images as (name, file path or bytes); a file outside the glTF's folder is refused."""
    import base64

    views = _items(gltf, "bufferViews")
    found: list[tuple[str, Any]] = []
    for index, image in enumerate(_items(gltf, "images")):
        name = f"image {index}"
        uri, view = image.get("uri"), image.get("bufferView")
        if isinstance(uri, str) and uri.startswith("data:"):
            found.append((name, base64.b64decode(uri.partition(",")[2] + "==", validate=False)))
        elif isinstance(uri, str):
            from urllib.parse import unquote

            file = (path.parent / unquote(uri)).resolve()
            if not file.is_relative_to(path.parent.resolve()):
                raise RequestError("scene", f"could not load {path.name}: it refers to a file outside its folder")
            if file.is_file():
                found.append((name, file))
        elif isinstance(view, int) and 0 <= view < len(views) and views[view].get("buffer", 0) == 0 and binary:
            start = int(views[view].get("byteOffset", 0) or 0)
            found.append((name, binary[start:start + int(views[view].get("byteLength", 0) or 0)]))
    return found


def _check_texture(scene: str, name: str, source: Any, limits: SceneLimits) -> None:
    """A texture's dimensions from its header (nothing decoded) within the limits."""
    from PIL import Image

    try:
        with Image.open(io.BytesIO(source) if isinstance(source, bytes) else source) as image:
            size = image.size
    except Exception:  # not an image PIL reads: trimesh skips it as well
        return
    limits.check_texture(scene, Path(name).name, *size)


def resolve_scene_path(name: str, base_dir: str | None = None) -> Path:
    """Find a scene file: as given, then relative to the request's folder, then the project's scenes/."""
    candidates = [Path(name)]
    if base_dir is not None:
        candidates.append(Path(base_dir) / name)
    candidates.append(SCENES_DIR / name)
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    stem = Path(name).stem.lower()  # "sibenik": the project's sibenik/sibenik.obj is what was meant
    near = sorted(str(path.relative_to(SCENES_DIR)) for path in SCENES_DIR.glob("**/*")
                  if path.suffix.lower() in SCENE_SUFFIXES and stem in (path.stem.lower(), path.parent.name.lower()))
    hint = f" (the project's scenes/ has {', '.join(near[:4])})" if near and stem else ""
    raise RequestError("scene", f"{quote(name)} is neither a built-in scene ({', '.join(BUILTIN_SCENES)}) nor a "
                                f"file{hint}")


def load_scene(name: str, base_dir: str | None = None) -> Scene:
    """A built-in scene by name, or a scene file by path."""
    if name in BUILTIN_SCENES:
        return BUILTIN_SCENES[name]()
    return load_scene_file(resolve_scene_path(name, base_dir))
