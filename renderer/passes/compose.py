"""Composition (method step "composition"): L = L0 + L1, L1 = rho / pi * E1, all linear.

Reads ``direct.radiance``, ``indirect.irradiance`` and ``gbuffer.albedo``; writes ``final.radiance``
and ``indirect.radiance`` (W / (sr m^2)).
"""

from __future__ import annotations

import moderngl

from renderer.frame import Frame, bind_textures
from renderer.passes._fullscreen import draw_fullscreen, fullscreen_vao, output_framebuffer
from renderer.pipeline import Gpu, Layout, RenderPass, Resources, Slot


class ComposePass(RenderPass):
    name = "compose"
    inputs = ("direct.radiance", "indirect.irradiance", "gbuffer.albedo")
    outputs = (
        Slot("final.radiance", "rgba32f", "screen", "direct + one-bounce radiance"),
        Slot("indirect.radiance", "rgba32f", "screen", "one-bounce radiance L1"),
    )

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.program = gpu.shaders.program("fullscreen.vert", "compose.frag")
        self.vao = fullscreen_vao(gpu.ctx, self.program)
        self.framebuffer = output_framebuffer(gpu.ctx, resources, self.outputs)

    def execute(self, frame: Frame, resources: Resources) -> None:
        self.framebuffer.use()
        self.ctx.disable(moderngl.DEPTH_TEST)
        bind_textures(self.program, {
            "directRadiance": resources.texture("direct.radiance"),
            "indirectIrradiance": resources.texture("indirect.irradiance"),
            "gbufferAlbedo": resources.texture("gbuffer.albedo"),
        })
        draw_fullscreen(self.vao)

    def release(self) -> None:
        self.framebuffer.release()
        self.vao.release()
