"""Presentation: the selected view as linear values (the .npy output) and as display sRGB (PNG).

Reads the slot the view names (the views are the slots of the method's passes that declare a view
mapping), or for the final view what the compose pass reads (it composes itself: one full-screen
pass and two float render targets fewer per frame); writes ``present.linear`` (radiance views:
unexposed radiance; buffer views: their fixed [0, 1] mapping) and ``present.display`` (exposure, tone
map and sRGB encoding for radiance views).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import moderngl
import numpy as np

from renderer.core.gl import bind_textures, set_uniforms
from renderer.core.pipeline import VIEW_MAPPINGS, Gpu, Layout, RenderPass, Resources, Slot, view_slots
from renderer.methods import VISIBILITY_MAP_VIEWS
from renderer.passes.base import FullscreenPass
from renderer.passes.compose import ComposePass

if TYPE_CHECKING:
    from renderer.core.frame import Frame

TONE_MAP_CODES = {"clamp": 0, "reinhard": 1, "aces": 2}
# present.frag names the tables' codes (MAPPING_RADIANCE, TONE_MAP_ACES, ...) instead of repeating them.
PRESENT_DEFINES = {**{f"MAPPING_{name.upper()}": code for name, code in VIEW_MAPPINGS.items()},
                   **{f"TONE_MAP_{name.upper()}": code for name, code in TONE_MAP_CODES.items()}}
OUTPUT_SLOTS = ("present.linear", "present.display")
FUSED_VIEW = "final"  # the view whose composition this pass does itself


def brightest_texel_flux(frame: Frame, rsm_size: int) -> float:
    """The flux of the brightest RSM texel any light could give (on the axis, head-on, albedo 1): the
    RSM flux view shows rho f cos^3 (perspective) or rho cos (orthographic) in [0, 1] against it."""
    brightest = 1e-30
    for view in frame.light_views:
        light = frame.lights[view.light]
        rgb = light.emission
        area = (view.extent[0] * view.extent[1] if view.orthographic else (2.0 * view.tan_half_fov) ** 2)
        brightest = max(brightest, max(rgb) * area / rsm_size**2)
    return brightest


class PresentPass(FullscreenPass):
    name = "present"
    depends = ("view", "display", "camera", "lights")
    fragment = "present.frag"
    outputs = (
        Slot("present.linear", "rgba32f", "screen", "the view's linear values"),
        Slot("present.display", "rgba8", "screen", "the view for display, sRGB"),
    )

    def __init__(self, upstream: Sequence[RenderPass]) -> None:
        self.views = view_slots(upstream)
        # The final view fuses the composition: this pass reads what the compose pass reads and
        # composes itself, so showing `final` runs no compose pass (the indirect view still does).
        self.compose = next((p for p in upstream if isinstance(p, ComposePass)), None)
        fused = self.compose.inputs if self.compose is not None else ()
        self.inputs = tuple(dict.fromkeys([*(slot.name for slot in self.views.values()), *fused]))

    def defines(self, layout: Layout) -> dict[str, Any]:
        return PRESENT_DEFINES

    def fuses(self, view: str) -> bool:
        return self.compose is not None and view == FUSED_VIEW

    def reads(self, view: str) -> tuple[str, ...]:
        if self.fuses(view):
            assert self.compose is not None
            return self.compose.inputs
        return (self.views[view].name,)

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        super().setup(gpu, layout, resources)
        self.composing_program = None
        if self.compose is not None:
            self.composing_program = gpu.shaders.program(
                "fullscreen.vert", self.fragment, {"COMPOSE": 1, **self.compose.defines(layout), **PRESENT_DEFINES})
            self.composing_vao = gpu.ctx.vertex_array(self.composing_program, [])

    def execute(self, frame: Frame, resources: Resources) -> None:
        if not self.fuses(frame.view):
            super().execute(frame, resources)
            return
        assert self.compose is not None and self.composing_program is not None
        self.framebuffer.use()
        self.ctx.disable(moderngl.DEPTH_TEST)
        bind_textures(self.composing_program, self.compose.textures(frame, resources))
        set_uniforms(self.composing_program, **self.compose.uniforms(frame), **self.uniforms(frame))
        self.composing_vao.render(moderngl.TRIANGLES, vertices=3)

    def textures(self, frame: Frame, resources: Resources) -> dict[str, moderngl.Texture]:
        source = resources.texture(self.views[frame.view].name)
        if source.depth:
            source.compare_func = ""  # read depth values, not comparisons
        return {"sourceSlot": source}

    def uniforms(self, frame: Frame) -> dict[str, Any]:
        mapping = self.views[frame.view].view
        assert mapping is not None
        scene = frame.scene
        axis_flux = brightest_texel_flux(frame, self.layout.rsm_size)
        eye_range = scene.diagonal + math.dist(frame.eye, scene.bounds.mean(0))
        return {
            "uMode": VIEW_MAPPINGS[mapping], "uExposure": 2.0**frame.exposure,
            "uToneMap": TONE_MAP_CODES[frame.tone_map], "uBoundsMin": scene.bounds[0],
            # A flat scene's box has no height: that axis maps to 0 across it, not 0 / 0 = NaN.
            "uBoundsSize": np.maximum(scene.bounds[1] - scene.bounds[0], 1e-6 * max(scene.diagonal, 1e-30)),
            "uScale": 1.0 / axis_flux if mapping == "flux" else 1.0 / eye_range,
            "uShadowNearFar": (0.0, 0.0) if frame.light_views[0].orthographic else frame.light_views[0].depth_range,
            "uSourceRect": self.source_rect(frame),
        }

    def source_rect(self, frame: Frame) -> tuple[float, float, float, float]:
        """The part of the view's texture shown, in UV (offset, size): an ISM atlas view's one tile when
        the request names it (``ism_tile``; tiles as common.glsl's atlasTileOrigin lays them), else all."""
        if frame.ism_tile < 0 or frame.view not in VISIBILITY_MAP_VIEWS:
            return (0.0, 0.0, 1.0, 1.0)
        layout = frame.layout
        columns, (width, height) = layout.tiles_per_row, layout.atlas_size
        column, row = frame.ism_tile % columns, frame.ism_tile // columns
        size = layout.ism_size
        return (column * size / width, row * size / height, size / width, size / height)

    def release(self) -> None:
        super().release()
        if self.composing_program is not None:
            self.composing_vao.release()


class MeanPresenter:
    """An accumulated mean shown as the present pass shows a frame: the mean (formed on the CPU) goes
    back to the GPU and through present.frag's own exposure, tone map and sRGB encoding. The CPU twin
    (renderer/display.py) took 24-32 ms at 512x512 on llvmpipe's 2 cores, most of it in the sRGB power,
    for every accumulated frame shown and every exposure change of a still view; this is an upload,
    one full-screen triangle and a read of the bytes (8 ms there). A 1-sample mean comes out as its frame's display
    image, bit for bit (tested)."""

    def __init__(self, ctx: moderngl.Context, shaders: Any, idle: moderngl.Framebuffer) -> None:
        self.ctx = ctx
        self.idle = idle  # bound while the targets are remade (see renderer.core.pipeline.Gpu)
        self.program = shaders.program("fullscreen.vert", "present.frag", PRESENT_DEFINES)
        self.vao = ctx.vertex_array(self.program, [])
        self.size: tuple[int, int] | None = None
        self.source: moderngl.Texture | None = None
        self.targets: list[moderngl.Texture] = []
        self.framebuffer: moderngl.Framebuffer | None = None

    def _resize(self, size: tuple[int, int]) -> None:
        if self.size == size:
            return
        self.idle.use()
        self._release_targets()
        self.source = self.ctx.texture(size, 3, dtype="f4")
        self.source.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.targets = [self.ctx.texture(size, 4, dtype="f4"), self.ctx.texture(size, 4, dtype="f1")]
        self.framebuffer = self.ctx.framebuffer(self.targets)
        self.size = size

    def display(self, mean: np.ndarray, radiance: bool, exposure: float, tone_map: str) -> np.ndarray:
        """(H, W, 3) float32 linear, top row first -> (H, W, 3) uint8 sRGB, top row first."""
        height, width = mean.shape[:2]
        self._resize((width, height))
        assert self.source is not None and self.framebuffer is not None
        self.source.write(np.ascontiguousarray(mean[::-1], dtype=np.float32))
        self.framebuffer.use()
        self.ctx.disable(moderngl.DEPTH_TEST)
        self.source.use(0)
        # A radiance view gets exposure and the tone map; a buffer view's mean is mapped already, so it
        # passes through as the albedo mapping does.
        set_uniforms(self.program, sourceSlot=0, uMode=VIEW_MAPPINGS["radiance" if radiance else "albedo"],
                     uExposure=2.0**exposure, uToneMap=TONE_MAP_CODES[tone_map], uSourceRect=(0.0, 0.0, 1.0, 1.0))
        self.vao.render(moderngl.TRIANGLES, vertices=3)
        data = self.framebuffer.read(components=3, dtype="f1", attachment=1)
        return np.frombuffer(data, dtype=np.uint8).reshape(height, width, 3)[::-1].copy()

    def _release_targets(self) -> None:
        for item in (self.framebuffer, self.source, *self.targets):
            if item is not None:
                item.release()
        self.framebuffer, self.source, self.targets, self.size = None, None, [], None

    def release(self) -> None:
        self._release_targets()
        self.vao.release()
