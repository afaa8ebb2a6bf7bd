"""The scene in Mitsuba 3's terms, and the one a thread loaded last, kept for the next render.

A reference is path traced in chunks: the stream's `reference` method adds one every frame, and each
components call renders the direct light and direct plus bounces. Converting the scene (PLY meshes, the
textures baked into PNGs) and loading it took 1.1 s in Sibenik and 2.4 s in Sponza, twice a call, and
parsing the scene file 1.1 s more: 3.3 s of a 1-spp Sibenik chunk whose path tracing took 0.4 s. So
each thread keeps the scene it loaded last, keyed by everything the loaded scene depends on (the scene
and its moved objects, the camera, the lights, the film's size; not the seed, the samples or the
integrator, which `mi.render` takes as arguments), and renders the next chunk of the same view with it.
"""

from __future__ import annotations

import tempfile
import threading
from pathlib import Path
from typing import Any

import numpy as np

from renderer.request import RenderRequest
from renderer.scenes import Material, Scene
from renderer.scenes.objects import moved_geometry, object_centres, resolve_objects

_last = threading.local()  # .source, .view, .scene: not shared between threads (a scene's sampler)


def _write_ply(path: Path, positions: np.ndarray, normals: np.ndarray | None, uvs: np.ndarray | None) -> None:
    """A triangle soup (T, 3, 3) as a binary PLY, three vertices per triangle."""
    vertices = [positions.reshape(-1, 3)]
    names = ["x", "y", "z"]
    if normals is not None:
        vertices.append(normals.reshape(-1, 3))
        names += ["nx", "ny", "nz"]
    if uvs is not None:
        vertices.append(uvs.reshape(-1, 2))
        names += ["u", "v"]
    data = np.ascontiguousarray(np.concatenate(vertices, axis=1), dtype="<f4")
    count = len(positions)
    faces = np.empty(count, dtype=[("n", "u1"), ("i", "<i4", 3)])
    faces["n"] = 3
    faces["i"] = np.arange(3 * count, dtype=np.int32).reshape(-1, 3)
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(data)}",
              *[f"property float {n}" for n in names], f"element face {count}",
              "property list uchar int vertex_indices", "end_header"]
    with path.open("wb") as out:
        out.write(("\n".join(header) + "\n").encode())
        out.write(data.tobytes())
        out.write(faces.tobytes())


def _write_texture(path: Path, texture: np.ndarray, albedo: tuple[float, float, float]) -> None:
    """The material's albedo times its sRGB texture, baked into one sRGB PNG (rows top first)."""
    from PIL import Image

    from renderer.display import encode_srgb

    rgb = texture[..., :3].astype(np.float64) / 255.0
    linear = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4) * np.asarray(albedo)
    Image.fromarray(np.round(encode_srgb(linear) * 255).astype(np.uint8)).save(path)


def _bsdf(scene: Scene, index: int, folder: Path) -> dict[str, Any]:
    material = scene.materials[index]
    bsdf = _sided(material, _diffuse(material, index, folder))
    if material.texture is None:
        return bsdf
    alpha = material.texture[..., 3]
    if int(alpha.min()) < 128:  # a cut-out, like the rasteriser's alpha test
        from PIL import Image

        alpha_path = folder / f"alpha_{index}.png"
        Image.fromarray(np.where(alpha >= 128, 255, 0).astype(np.uint8)).save(alpha_path)
        bsdf = {"type": "mask", "opacity": {"type": "bitmap", "filename": str(alpha_path), "raw": True,
                                            "filter_type": "nearest"}, "bsdf": bsdf}
    return bsdf


def _diffuse(material: Material, index: int, folder: Path) -> dict[str, Any]:
    if material.texture is None:
        return {"type": "diffuse", "reflectance": {"type": "rgb", "value": list(material.albedo)}}
    texture_path = folder / f"albedo_{index}.png"
    _write_texture(texture_path, material.texture, material.albedo)
    return {"type": "diffuse", "reflectance": {"type": "bitmap", "filename": str(texture_path),
                                               "filter_type": "bilinear"}}


def _sided(material: Material, bsdf: dict[str, Any]) -> dict[str, Any]:
    """Mitsuba's diffuse reflects on its front side only and is black from behind. The rasteriser
    shades both sides of a double-sided material (Material.double_sided: OBJ's, the built-in box's)
    and culls a one-sided one's back faces, so only the double-sided are wrapped in ``twosided``."""
    return {"type": "twosided", "bsdf": bsdf} if material.double_sided else bsdf


def scene_dict(scene: Scene, request: RenderRequest, folder: Path) -> dict[str, Any]:
    """The request as a Mitsuba scene description (files of the meshes and textures in `folder`); the
    integrator, the samples per pixel and the seed are the render call's."""
    import mitsuba as mi

    camera = request.resolve_camera(scene.default_camera)
    lights = request.resolve_lights(scene.default_light)
    # Moved objects: the same transforms as the rasteriser's vertex buffer (renderer/scenes/objects.py).
    positions, normals = moved_geometry(scene, resolve_objects(scene, request.object_transforms()),
                                        object_centres(scene))
    smooth = not np.allclose(scene.normals, scene.normals[:, :1], atol=1e-6)
    description: dict[str, Any] = {
        "type": "scene",
        "camera": {
            "type": "perspective", "fov": camera.fov_y, "fov_axis": "y",
            "to_world": mi.ScalarTransform4f().look_at(origin=list(camera.position), target=list(camera.target),
                                                       up=list(camera.up)),
            "film": {"type": "hdrfilm", "width": request.width, "height": request.height, "pixel_format": "rgb",
                     "rfilter": {"type": "box"}},
            "sampler": {"type": "independent"},
        },
        **{f"light_{i}": light.emitter() for i, light in enumerate(lights)},
    }
    for index, first, count in scene.material_ranges():
        path = folder / f"mesh_{index}_{first}.ply"
        textured = scene.materials[index].texture is not None
        triangles = slice(first, first + count)
        uvs = scene.uvs[triangles] if textured else None
        _write_ply(path, positions[triangles], normals[triangles] if smooth else None, uvs)
        description[f"mesh_{index}_{first}"] = {"type": "ply", "filename": str(path), "face_normals": not smooth,
                                                "bsdf": _bsdf(scene, index, folder)}
    return description


def loaded_scene(scene: Scene, request: RenderRequest, variant: str) -> Any:
    """The Mitsuba scene of `request` in `scene`, loaded once per thread while the view stays: the
    same scene object (an edited file parses into a new one), film size, camera, lights and moved
    objects."""
    import mitsuba as mi

    mi.set_variant(variant)
    view = (variant, request.width, request.height, request.resolve_camera(scene.default_camera),
            request.resolve_lights(scene.default_light), request.objects)
    if getattr(_last, "source", None) is not scene or _last.view != view:
        _last.source = _last.view = _last.scene = None  # the old one goes before the new one loads (memory)
        with tempfile.TemporaryDirectory(prefix="ism-reference-") as folder:
            # Mitsuba reads the meshes and bitmaps while it loads: the folder can go afterwards.
            _last.scene = mi.load_dict(scene_dict(scene, request, Path(folder)))
        _last.source, _last.view = scene, view  # holding the source keeps its identity unique
    return _last.scene


def integrator(max_depth: int) -> Any:
    """The path tracer to `max_depth` (2: the direct light; each bounce adds one), emitters hidden."""
    import mitsuba as mi

    return mi.load_dict({"type": "path", "max_depth": max_depth, "hide_emitters": True})
