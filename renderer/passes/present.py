"""Presentation: the selected view as linear values (the .npy output) and as display sRGB (PNG).

Reads the slot the view names; writes ``present.linear`` (radiance views: unexposed radiance; buffer
views: their fixed [0, 1] mapping) and ``present.display`` (exposure, tone map and sRGB encoding for
radiance views).
"""

from __future__ import annotations

import math

import moderngl

from renderer.frame import Frame, bind_textures, set_uniforms
from renderer.passes._fullscreen import draw_fullscreen, fullscreen_vao, output_framebuffer
from renderer.pipeline import Gpu, Layout, RenderPass, Resources, Slot

# view name -> (slot it reads, present.frag uMode)
PRESENT_MODES = {
    "final": ("final.radiance", 0),
    "direct": ("direct.radiance", 0),
    "indirect": ("indirect.radiance", 0),
    "gbuffer.position": ("gbuffer.position", 1),
    "gbuffer.normal": ("gbuffer.normal", 2),
    "gbuffer.albedo": ("gbuffer.albedo", 3),
    "gbuffer.depth": ("gbuffer.depth", 4),
    "shadow.depth": ("shadow.depth", 5),
    "rsm.position": ("rsm.position", 1),
    "rsm.normal": ("rsm.normal", 2),
    "rsm.flux": ("rsm.flux", 6),
    "vpl.positions": ("vpl.positions", 3),
    "ism.raw": ("ism.raw", 7),
    "ism.filled": ("ism.filled", 7),
}
TONE_MAP_CODES = {"clamp": 0, "reinhard": 1, "aces": 2}


class PresentPass(RenderPass):
    name = "present"
    inputs = tuple(dict.fromkeys(slot for slot, _ in PRESENT_MODES.values()))
    outputs = (
        Slot("present.linear", "rgba32f", "screen", "the view's linear values"),
        Slot("present.display", "rgba8", "screen", "the view for display, sRGB"),
    )

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.program = gpu.shaders.program("fullscreen.vert", "present.frag")
        self.vao = fullscreen_vao(gpu.ctx, self.program)
        self.framebuffer = output_framebuffer(gpu.ctx, resources, self.outputs)

    def execute(self, frame: Frame, resources: Resources) -> None:
        request = frame.request
        slot, mode = PRESENT_MODES[request.view]
        source = resources.texture(slot)
        if slot == "shadow.depth":
            source.compare_func = ""  # read depth values, not comparisons
        self.framebuffer.use()
        self.ctx.disable(moderngl.DEPTH_TEST)
        bind_textures(self.program, {"sourceSlot": source})
        scene = frame.scene
        light = frame.light
        # RSM flux shown relative to a texel on the axis seen head-on: rho f cos^3 in [0, 1].
        texel_angle = 2.0 * frame.light_tan_half_fov / request.rsm_size
        axis_flux = max(max(light.intensity), 1e-30) * texel_angle**2
        eye_range = scene.diagonal + math.dist(frame.eye, scene.bounds.mean(0))
        set_uniforms(
            self.program, uMode=mode, uExposure=2.0**request.exposure, uToneMap=TONE_MAP_CODES[request.tone_map],
            uBoundsMin=scene.bounds[0], uBoundsSize=scene.bounds[1] - scene.bounds[0],
            uScale=1.0 / axis_flux if mode == 6 else 1.0 / eye_range,
        )
        draw_fullscreen(self.vao)

    def release(self) -> None:
        self.framebuffer.release()
        self.vao.release()
