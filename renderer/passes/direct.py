"""Direct light (method step "spot light"): E0 = I f(theta) V max(0, n.w) / r^2, L0 = rho / pi E0.

Reads the G-buffer and ``shadow.depth``; writes ``direct.radiance`` (W / (sr m^2), linear RGB).
"""

from __future__ import annotations

import math

import moderngl

from renderer.frame import Frame, bind_textures, set_uniforms
from renderer.passes._fullscreen import draw_fullscreen, fullscreen_vao, output_framebuffer
from renderer.pipeline import Gpu, Layout, RenderPass, Resources, Slot


class DirectPass(RenderPass):
    name = "direct"
    inputs = ("gbuffer.position", "gbuffer.normal", "gbuffer.albedo", "shadow.depth")
    outputs = (Slot("direct.radiance", "rgba32f", "screen", "outgoing radiance of direct light, L0"),)

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.program = gpu.shaders.program("fullscreen.vert", "direct.frag")
        self.vao = fullscreen_vao(gpu.ctx, self.program)
        self.framebuffer = output_framebuffer(gpu.ctx, resources, self.outputs)
        self.shadow_size = layout.shadow_map_size

    def execute(self, frame: Frame, resources: Resources) -> None:
        shadow = resources.texture("shadow.depth")
        shadow.compare_func = "<="
        shadow.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.framebuffer.use()
        self.ctx.disable(moderngl.DEPTH_TEST)
        bind_textures(self.program, {
            "gbufferPosition": resources.texture("gbuffer.position"),
            "gbufferNormal": resources.texture("gbuffer.normal"),
            "gbufferAlbedo": resources.texture("gbuffer.albedo"),
            "shadowDepth": shadow,
        })
        set_uniforms(
            self.program, **frame.light_uniforms(),
            uLightViewProjection=frame.light_view_projection,
            uShadowTexelAngle=2.0 * math.tan(math.radians(frame.light.cutoff_deg)) / self.shadow_size,
        )
        draw_fullscreen(self.vao)

    def release(self) -> None:
        self.framebuffer.release()
        self.vao.release()
