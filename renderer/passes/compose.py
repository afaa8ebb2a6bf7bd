"""Composition (method step "composition"): L = L0 + L1, L1 = rho / pi * E1, all linear.

Reads ``direct.radiance``, ``indirect.irradiance`` (upsampled with joint bilateral weights when it
was gathered at a lower resolution), ``gbuffer.albedo`` and ``gbuffer.normal``; writes
``final.radiance`` and ``indirect.radiance`` (W / (sr m^2)).
"""

from __future__ import annotations

import moderngl

from renderer.frame import Frame, bind_textures, set_uniforms
from renderer.passes._fullscreen import draw_fullscreen, fullscreen_vao, output_framebuffer
from renderer.pipeline import Gpu, Layout, RenderPass, Resources, Slot


class ComposePass(RenderPass):
    name = "compose"
    inputs = ("direct.radiance", "indirect.irradiance", "gbuffer.albedo", "gbuffer.normal")
    outputs = (
        Slot("final.radiance", "rgba32f", "screen", "direct + one-bounce radiance"),
        Slot("indirect.radiance", "rgba32f", "screen", "one-bounce radiance L1"),
    )

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        # A define, not a uniform branch: llvmpipe ran the full-resolution case 2.5x slower with the branch.
        upsample = layout.indirect_scale > 1
        self.program = gpu.shaders.program("fullscreen.vert", "compose.frag", {"UPSAMPLE": upsample})
        self.vao = fullscreen_vao(gpu.ctx, self.program)
        self.framebuffer = output_framebuffer(gpu.ctx, resources, self.outputs)
        self.scale = layout.indirect_scale

    def execute(self, frame: Frame, resources: Resources) -> None:
        self.framebuffer.use()
        self.ctx.disable(moderngl.DEPTH_TEST)
        bind_textures(self.program, {
            "directRadiance": resources.texture("direct.radiance"),
            "indirectIrradiance": resources.texture("indirect.irradiance"),
            "gbufferAlbedo": resources.texture("gbuffer.albedo"),
            "gbufferNormal": resources.texture("gbuffer.normal"),
        })
        set_uniforms(self.program, uScale=self.scale)
        draw_fullscreen(self.vao)

    def release(self) -> None:
        self.framebuffer.release()
        self.vao.release()
