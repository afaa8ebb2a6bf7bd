"""Per-frame state shared by the passes, and the scene's GPU resources.

:class:`Frame` holds what changes as a uniform (camera, light, exposure, biases); :class:`SceneGpu`
holds what a scene uploads once (vertices, material textures, the point cloud).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import moderngl
import numpy as np

from renderer.maths import any_up, gl_matrix, look_at, near_far, perspective
from renderer.points import PointCloud
from renderer.request import Camera, RenderRequest, SpotLight
from renderer.scene import Scene

SRGB8_ALPHA8 = 0x8C43
R_MIN_FRACTION = 0.02  # default r_min: this fraction of the scene diagonal
ISM_BIAS_FRACTION = 0.01  # default ISM depth bias: this fraction of the scene diagonal


def set_uniforms(program: Any, **values: Any) -> None:
    """Set the uniforms a program has; names the compiler optimised away are skipped."""
    for name, value in values.items():
        if name not in program:
            continue
        if isinstance(value, np.ndarray) and value.shape == (4, 4):
            program[name].write(gl_matrix(value))
        elif isinstance(value, np.ndarray):
            program[name].value = tuple(float(v) for v in value)
        else:
            program[name].value = value


def bind_textures(program: Any, textures: dict[str, moderngl.Texture], first_unit: int = 0) -> None:
    """Bind sampler uniforms by name to consecutive texture units."""
    for unit, (name, texture) in enumerate(textures.items(), start=first_unit):
        if name in program:
            texture.use(unit)
            program[name].value = unit


class SceneGpu:
    """A scene's vertex buffer (position, normal, uv per vertex; triangles sorted by material),
    its material textures and its point cloud buffer."""

    def __init__(self, ctx: moderngl.Context, scene: Scene) -> None:
        self.ctx = ctx
        self.scene = scene
        vertices = np.concatenate([scene.positions, scene.normals, scene.uvs], axis=2).reshape(-1, 8)
        self.vertex_buffer = ctx.buffer(np.ascontiguousarray(vertices, dtype=np.float32).tobytes())
        self.ranges = scene.material_ranges()
        # Anisotropic filtering is nearly free on a GPU but doubled the G-buffer and shadow passes of
        # the Sibenik cathedral on llvmpipe (138 -> 62 ms at 800x800).
        self.anisotropy = 1.0 if "llvmpipe" in str(ctx.info["GL_RENDERER"]) else 8.0
        self.textures = [self._upload_texture(m.texture) for m in scene.materials]
        self.cutout = [m.texture is not None and int(m.texture[..., 3].min()) < 128 for m in scene.materials]
        self._vaos: dict[int, moderngl.VertexArray] = {}
        self.points: PointCloud | None = None
        self.points_seed: int | None = None
        self.point_buffer: moderngl.Buffer | None = None

    def _upload_texture(self, image: np.ndarray | None) -> moderngl.Texture:
        if image is None:
            image = np.full((1, 1, 4), 255, dtype=np.uint8)
        # Image rows come top first; OBJ/glTF (as trimesh gives them) put v = 0 at the bottom.
        data = np.ascontiguousarray(image[::-1])
        texture = self.ctx.texture((image.shape[1], image.shape[0]), 4, data.tobytes(), internal_format=SRGB8_ALPHA8)
        texture.build_mipmaps()
        texture.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        texture.anisotropy = self.anisotropy
        return texture

    def vertex_array(self, program: moderngl.Program) -> moderngl.VertexArray:
        key = program.glo
        if key not in self._vaos:
            self._vaos[key] = self.ctx.vertex_array(
                program, [(self.vertex_buffer, "3f 3f 2f", "inPosition", "inNormal", "inUV")], skip_errors=True
            )
        return self._vaos[key]

    def draw(self, program: moderngl.Program) -> None:
        """Draw every material range with its albedo and texture (texture unit 15)."""
        vao = self.vertex_array(program)
        for material_index, first, count in self.ranges:
            material = self.scene.materials[material_index]
            set_uniforms(program, uAlbedo=tuple(material.albedo), uCutout=self.cutout[material_index])
            if "uAlbedoTexture" in program:
                self.textures[material_index].use(15)
                program["uAlbedoTexture"].value = 15
            vao.render(moderngl.TRIANGLES, vertices=3 * count, first=3 * first)

    def set_points(self, points: PointCloud) -> None:
        """Upload the point cloud as vec4s for the ISM splat."""
        if self.point_buffer is not None:
            self.point_buffer.release()
        padded = np.concatenate([points.positions, np.ones((points.count, 1), np.float32)], axis=1)
        self.point_buffer = self.ctx.buffer(np.ascontiguousarray(padded).tobytes())
        self.points = points

    def release(self) -> None:
        for vao in self._vaos.values():
            vao.release()
        for texture in self.textures:
            texture.release()
        self.vertex_buffer.release()
        if self.point_buffer is not None:
            self.point_buffer.release()


@dataclass
class Frame:
    """What one frame's passes need beyond their slots: matrices, light, biases, display settings."""

    request: RenderRequest
    scene_gpu: SceneGpu
    camera: Camera
    light: SpotLight
    eye: np.ndarray
    view_projection: np.ndarray
    light_view_projection: np.ndarray
    light_axis: np.ndarray
    light_tan_half_fov: float
    r_min: float
    ism_bias: float
    interleave: int

    @property
    def scene(self) -> Scene:
        return self.scene_gpu.scene

    @property
    def depth_scale(self) -> float:
        return 1.0 / self.scene.diagonal

    def light_uniforms(self) -> dict[str, Any]:
        light = self.light
        return {
            "uLightPosition": tuple(light.position),
            "uLightAxis": tuple(self.light_axis.tolist()),
            "uLightIntensity": tuple(light.intensity),
            "uLightCutoff": math.radians(light.cutoff_deg),
            "uLightBeam": math.radians(light.beam_deg),
        }


def build_frame(request: RenderRequest, scene_gpu: SceneGpu) -> Frame:
    """Resolve the request against its scene and compute the frame's matrices."""
    scene = scene_gpu.scene
    camera = request.resolve_camera(scene.default_camera)
    light = request.resolve_light(scene.default_light)
    eye = np.array(camera.position, dtype=np.float64)
    near, far = near_far(eye, scene.bounds)
    view_projection = perspective(camera.fov_y, request.width / request.height, near, far) @ look_at(
        eye, np.array(camera.target), np.array(camera.up)
    )
    light_pos = np.array(light.position, dtype=np.float64)
    axis = np.array(light.target, dtype=np.float64) - light_pos
    axis /= np.linalg.norm(axis)
    light_near, light_far = near_far(light_pos, scene.bounds)
    # The RSM and shadow map cover the cone: FOV = 2 * cutoff, square.
    light_view_projection = perspective(2.0 * light.cutoff_deg, 1.0, light_near, light_far) @ look_at(
        light_pos, light_pos + axis, any_up(axis)
    )
    diagonal = scene.diagonal
    # k x k groups need at least k^2 VPLs; k stays a power of two (shifts, not divisions, in the shaders).
    interleave = 1 << (min(request.interleave, math.isqrt(request.vpl_count)).bit_length() - 1)
    return Frame(
        request=request, scene_gpu=scene_gpu, camera=camera, light=light, eye=eye,
        view_projection=view_projection, light_view_projection=light_view_projection, light_axis=axis,
        light_tan_half_fov=math.tan(math.radians(light.cutoff_deg)),
        r_min=request.r_min if request.r_min is not None else R_MIN_FRACTION * diagonal,
        ism_bias=request.ism_bias if request.ism_bias is not None else ISM_BIAS_FRACTION * diagonal,
        interleave=interleave,
    )
