"""The frame: the one carrier of what a frame's passes need beyond their slots.

:func:`build_frame` resolves a request against its scene once: the :class:`Layout` (what sizes the
resources), the camera and its matrices, the lights and their projections, the gather's constants
and the display settings. Passes read these fields, never the raw request.

Aspects are the named, comparable parts of a frame that passes declare as their dependencies
(``RenderPass.depends``); the pipeline reruns a pass only when one of them or an input slot changed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from renderer.camera import Camera
from renderer.core.coherence import CoherentVpls
from renderer.core.sampling import gather_offset, pixel_jitter
from renderer.layout import Layout, gather_interleave, layout_of
from renderer.lights import MAX_LIGHT_VIEWS, MAX_LIGHTS, Light, LightView
from renderer.maths import look_at, near_far, perspective
from renderer.methods import method
from renderer.request import DISPLAY_FIELDS, RenderRequest
from renderer.scenes import Scene
from renderer.scenes.gpu import SceneGpu

R_MIN_FRACTION = 0.02  # default r_min: this fraction of the scene diagonal


# What each aspect is made of; passes name these in `depends`.
ASPECTS = {
    "camera": "the resolved camera (position, target, up, field of view)",
    "lights": "every light's parameters",
    "seed": "the seed of the VPL pattern and of each ISM's point subset, and the accumulated sample",
    "gather": "r_min, ism_bias, visibility_jitter, the interleave factor and the near field",
    "display": "the request's display fields (DISPLAY_FIELDS: exposure, tone map)",
    "view": "the requested view (and an ISM atlas view's one tile)",
    "vpl_history": "the stream's persisting VPL set, if the frame has one (renderer/core/coherence.py)",
}


@dataclass(frozen=True)
class Frame:
    """One frame, resolved: see the module docstring. Matrices are (4, 4) float64, row-major."""

    layout: Layout
    scene_gpu: SceneGpu
    view: str
    camera: Camera
    eye: np.ndarray
    view_projection: np.ndarray
    lights: tuple[Light, ...]
    light_views: tuple[LightView, ...]
    seed: int
    r_min: float
    ism_bias: float
    interleave: int
    visibility_jitter: float
    near_field: float  # blur windows (renderer/passes/near_field.py)
    exposure: float
    tone_map: str
    ism_tile: int = -1  # an atlas view's one tile (-1: the whole atlas)
    sample: int = 0  # the accumulated sample this frame is (renderer/core/sampling.py)
    jitter: tuple[float, float] = (0.0, 0.0)
    vpl_history: CoherentVpls | None = field(default=None, compare=False)  # a stream's persisting VPLs

    @property
    def scene(self) -> Scene:
        return self.scene_gpu.scene

    @property
    def gather_offset(self) -> tuple[int, int]:
        """The pixel of each indirect_scale^2 block this sample's gather shades (the gather, the blur and
        the upsampling all map low-resolution pixels to full-resolution ones with it)."""
        return gather_offset(self.layout.indirect_scale, self.sample)

    @property
    def depth_scale(self) -> float:
        """ISM depths are stored as distance over the scene diagonal."""
        return 1.0 / self.scene.diagonal

    def light_uniforms(self) -> dict[str, Any]:
        """The uniform arrays of lights.glsl, padded to their declared lengths."""
        records = [light.record() for light in self.lights]
        first_views, count = [], 0
        for i in range(len(self.lights)):
            first_views.append(count)
            count += sum(1 for view in self.light_views if view.light == i)
        pad = MAX_LIGHTS - len(records)

        def packed(key: str, dtype: str, width: int = 1) -> bytes:
            values = np.array([r[key] for r in records], dtype=np.float64).reshape(len(records), width)
            return np.concatenate([values, np.zeros((pad, width))]).astype(dtype).tobytes()

        return {
            "uLightCount": len(records), "uLightType": packed("type", "i4"),
            "uLightPosition": packed("position", "f4", 3), "uLightAxis": packed("axis", "f4", 3),
            "uLightIntensity": packed("intensity", "f4", 3), "uLightCutoff": packed("cutoff", "f4"),
            "uLightBeam": packed("beam", "f4"),
            "uLightFirstView": np.array(first_views + [0] * pad, dtype="i4").tobytes(),
        }

    def light_view_uniforms(self, tile: int) -> dict[str, Any]:
        """Per-view arrays for shadow lookups into an atlas of `tile`-texel tiles (direct.frag)."""
        pad = MAX_LIGHT_VIEWS - len(self.light_views)
        matrices = [view.view_projection.T for view in self.light_views] + [np.zeros((4, 4))] * pad
        texel = [max(view.extent) / tile if view.orthographic else 2.0 * view.tan_half_fov / tile
                 for view in self.light_views]
        return {
            "uViewProjection": np.array(matrices, dtype="f4").tobytes(),
            "uViewTexel": np.array(texel + [0.0] * pad, dtype="f4").tobytes(),
            "uViewOrthographic": np.array([int(v.orthographic) for v in self.light_views] + [0] * pad,
                                          dtype="i4").tobytes(),
            "uShadowTile": tile, "uShadowTilesPerRow": self.layout.light_tiles_per_row,
        }

    def aspect(self, name: str) -> Any:
        """The comparable value of one aspect (see ASPECTS)."""
        if name == "camera":
            return (self.camera, self.jitter)
        if name == "lights":
            return self.lights
        if name == "seed":
            return (self.seed, self.sample)
        if name == "gather":
            return (self.r_min, self.ism_bias, self.visibility_jitter, self.interleave, self.near_field)
        if name == "display":
            return tuple(getattr(self, name) for name in DISPLAY_FIELDS)
        if name == "view":
            return (self.view, self.ism_tile)
        if name == "vpl_history":
            return None if self.vpl_history is None else id(self.vpl_history)
        raise KeyError(f"unknown frame aspect {name!r} (known: {', '.join(ASPECTS)})")

    def scene_input_versions(self) -> dict[str, Any]:
        return self.scene_gpu.input_versions()

    def ism_uniforms(self) -> dict[str, Any]:
        """The uniforms every ISM lookup and splat takes (ism.glsl), stated once."""
        layout = self.layout
        return {
            "uTileSize": layout.ism_size, "uTilesPerRow": layout.tiles_per_row, "uDepthScale": self.depth_scale,
            "uDepthBias": self.ism_bias * self.depth_scale, "uAtlasWidth": layout.atlas_size[0],
        }


def build_frame(request: RenderRequest, scene_gpu: SceneGpu, sample: int = 0,
                vpl_history: CoherentVpls | None = None) -> Frame:
    """Resolve the request against its scene and compute the frame's matrices; `sample` > 0 is an
    accumulated sample with its pixel jitter and VPL rotation; `vpl_history` a stream's persisting
    VPL set that this frame updates instead of drawing fresh VPLs."""
    scene = scene_gpu.scene
    camera = request.resolve_camera(scene.default_camera)
    lights = request.resolve_lights(scene.default_light)
    eye = np.array(camera.position, dtype=np.float64)
    # The scene's box as drawn (objects moved) for the far plane, its own size for the near one.
    near, far = near_far(eye, scene_gpu.bounds, scene.diagonal)
    jitter = pixel_jitter(sample)
    view_projection = jittered(perspective(camera.fov_y, request.width / request.height, near, far), jitter,
                               request.width, request.height) @ look_at(eye, np.array(camera.target),
                                                                        np.array(camera.up))
    diagonal = scene.diagonal
    return Frame(
        layout=layout_of(request), scene_gpu=scene_gpu, view=request.view, camera=camera, eye=eye,
        view_projection=view_projection, lights=lights,
        light_views=tuple(view for i, light in enumerate(lights)
                          for view in light.views(i, scene_gpu.bounds, scene.diagonal)),
        seed=request.seed,
        r_min=sample_r_min(request.r_min if request.r_min is not None else R_MIN_FRACTION * diagonal, sample),
        ism_bias=request.ism_bias if request.ism_bias is not None else (
            method(request.method).bias_fraction * diagonal),
        interleave=gather_interleave(request), visibility_jitter=request.visibility_jitter,
        near_field=request.near_field, exposure=request.exposure,
        tone_map=request.tone_map, ism_tile=request.ism_tile, sample=sample, jitter=jitter, vpl_history=vpl_history,
    )


def sample_r_min(r_min: float, sample: int) -> float:
    """The distance clamp of accumulated sample s: r_min / sqrt(s + 1).

    The clamp trades the 1/r^2 spikes next to each VPL for lost energy in corners (bias). One frame
    needs it at full size; averaged samples average the spikes away, so later samples clamp less (as
    progressive photon mapping shrinks its radius) and the mean converges towards the unclamped sum.
    Measured at 256x256, 16 samples, 1024 VPLs against Mitsuba: 0.050 -> 0.040 rel RMSE (4x box).
    """
    return r_min / math.sqrt(sample + 1)


def jittered(projection: np.ndarray, jitter: tuple[float, float], width: int, height: int) -> np.ndarray:
    """The projection shifted by `jitter` pixels in the image plane (a shift of NDC by 2 jitter / size,
    applied in clip space so it scales with w)."""
    if jitter == (0.0, 0.0):
        return projection
    shift = np.eye(4)
    shift[0, 3], shift[1, 3] = 2.0 * jitter[0] / width, 2.0 * jitter[1] / height
    return shift @ projection
