"""Geometry-aware blur (method step "interleaved sampling"): averages each k x k window, which holds
every VPL group once, over neighbours of similar depth and normal.

Reads ``indirect.interleaved`` and the G-buffer; writes ``indirect.irradiance`` (W/m^2). With k = 1 it
passes the gathered irradiance through unchanged.
"""

from __future__ import annotations

import moderngl

from renderer.frame import Frame, bind_textures, set_uniforms
from renderer.passes._fullscreen import draw_fullscreen, fullscreen_vao, output_framebuffer
from renderer.passes.indirect import sub_image_size
from renderer.pipeline import Gpu, Layout, RenderPass, Resources, Slot

DEPTH_TOLERANCE = 0.05  # relative depth difference of neighbours that are averaged
NORMAL_TOLERANCE = 0.9  # minimum cosine between their normals


class BlurPass(RenderPass):
    name = "blur"
    inputs = ("indirect.interleaved", "gbuffer.normal")
    outputs = (Slot("indirect.irradiance", "rgba32f", "screen", "one-bounce irradiance E1, W/m^2"),)

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.program = gpu.shaders.program("fullscreen.vert", "blur.frag")
        self.vao = fullscreen_vao(gpu.ctx, self.program)
        self.framebuffer = output_framebuffer(gpu.ctx, resources, self.outputs)
        self.layout = layout

    def execute(self, frame: Frame, resources: Resources) -> None:
        self.framebuffer.use()
        self.ctx.disable(moderngl.DEPTH_TEST)
        bind_textures(self.program, {
            "indirectInterleaved": resources.texture("indirect.interleaved"),
            "gbufferNormal": resources.texture("gbuffer.normal"),
        })
        set_uniforms(
            self.program, uInterleave=frame.interleave, uInterleaveShift=frame.interleave.bit_length() - 1,
            uSubSize=sub_image_size(self.layout, frame.interleave),
            uDepthTolerance=DEPTH_TOLERANCE, uNormalTolerance=NORMAL_TOLERANCE,
        )
        draw_fullscreen(self.vao)

    def release(self) -> None:
        self.framebuffer.release()
        self.vao.release()
