"""Debug view of the VPLs: dots over the dimmed albedo, coloured by normalised flux.

Reads ``gbuffer.albedo`` and ``vpl.lights``; writes ``vpl.positions``. Runs only when that view is shown.
"""

from __future__ import annotations

import moderngl

from renderer.frame import Frame, bind_textures, set_uniforms
from renderer.passes._fullscreen import draw_fullscreen, fullscreen_vao, output_framebuffer
from renderer.pipeline import Gpu, Layout, RenderPass, Resources, Slot


class VplOverlayPass(RenderPass):
    name = "vpl_overlay"
    inputs = ("gbuffer.albedo", "vpl.lights")
    outputs = (Slot("vpl.positions", "rgba32f", "screen", "VPL positions over the dimmed albedo"),)

    def wanted(self, frame: Frame) -> bool:
        return frame.request.view == "vpl.positions"

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.backdrop = gpu.shaders.program("fullscreen.vert", "vpl_backdrop.frag")
        self.backdrop_vao = fullscreen_vao(gpu.ctx, self.backdrop)
        self.dots = gpu.shaders.program("vpl_overlay.vert", "vpl_overlay.frag")
        self.dots_vao = gpu.ctx.vertex_array(self.dots, [])
        self.framebuffer = output_framebuffer(gpu.ctx, resources, self.outputs)
        self.vpl_count = layout.vpl_count

    def execute(self, frame: Frame, resources: Resources) -> None:
        self.framebuffer.use()
        self.ctx.disable(moderngl.DEPTH_TEST)
        bind_textures(self.backdrop, {"gbufferAlbedo": resources.texture("gbuffer.albedo")})
        draw_fullscreen(self.backdrop_vao)
        self.ctx.enable(moderngl.PROGRAM_POINT_SIZE)
        resources.buffer("vpl.lights").bind_to_storage_buffer(0)
        set_uniforms(self.dots, uViewProjection=frame.view_projection, uFluxScale=1.0)
        self.dots_vao.render(moderngl.POINTS, vertices=self.vpl_count)
        self.ctx.disable(moderngl.PROGRAM_POINT_SIZE)

    def release(self) -> None:
        self.framebuffer.release()
        self.backdrop_vao.release()
        self.dots_vao.release()
