"""Indirect light (method step "deferred indirect shading"): every pixel gathers its VPL group with
ISM visibility.

Reads the G-buffer, ``vpl.lights`` and ``ism.filled``; writes ``indirect.interleaved``: one-bounce
irradiance E1 (W/m^2) estimated from the pixel's interleaved group, scaled to all VPLs. The blur
pass turns it into a full estimate.
"""

from __future__ import annotations

import moderngl

from renderer.frame import Frame, bind_textures, set_uniforms
from renderer.passes._fullscreen import draw_fullscreen, fullscreen_vao, output_framebuffer
from renderer.pipeline import Gpu, Layout, RenderPass, Resources, Slot


class IndirectPass(RenderPass):
    name = "indirect"
    inputs = ("gbuffer.position", "gbuffer.normal", "vpl.lights", "ism.filled")
    outputs = (
        Slot("indirect.interleaved", "rgba32f", "screen", "irradiance from the pixel's VPL group, W/m^2"),
    )

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.visibility = layout.visibility == "ism"
        self.program = gpu.shaders.program("fullscreen.vert", "indirect.frag", {"VISIBILITY": self.visibility})
        self.vao = fullscreen_vao(gpu.ctx, self.program)
        self.framebuffer = output_framebuffer(gpu.ctx, resources, self.outputs)
        self.layout = layout

    def execute(self, frame: Frame, resources: Resources) -> None:
        self.framebuffer.use()
        self.ctx.disable(moderngl.DEPTH_TEST)
        textures = {
            "gbufferPosition": resources.texture("gbuffer.position"),
            "gbufferNormal": resources.texture("gbuffer.normal"),
        }
        if self.visibility:
            textures["ismFilled"] = resources.texture("ism.filled")
        bind_textures(self.program, textures)
        resources.buffer("vpl.lights").bind_to_storage_buffer(0)
        layout = self.layout
        set_uniforms(
            self.program, uVplCount=layout.vpl_count, uInterleave=frame.interleave, uRMin2=frame.r_min**2,
            uTileSize=layout.ism_size, uTilesPerRow=layout.tiles_per_row, uDepthScale=frame.depth_scale,
            uDepthBias=frame.ism_bias * frame.depth_scale, uJitter=frame.request.visibility_jitter,
        )
        draw_fullscreen(self.vao)

    def release(self) -> None:
        self.framebuffer.release()
        self.vao.release()
