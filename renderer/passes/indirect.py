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


def sub_image_size(layout: Layout, interleave: int) -> tuple[int, int]:
    """Size of one VPL group's deinterleaved sub-image: the indirect resolution over k, rounded up."""
    width, height = layout.indirect_size
    return -(-width // interleave), -(-height // interleave)


class IndirectPass(RenderPass):
    name = "indirect"
    inputs = ("gbuffer.position", "gbuffer.normal", "vpl.lights", "ism.filled")
    outputs = (
        Slot("indirect.interleaved", "rgba32f", "indirect_interleaved",
             "irradiance from each pixel's VPL group (W/m^2), deinterleaved into k x k sub-images"),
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
        k = frame.interleave
        sub_size = sub_image_size(layout, k)
        set_uniforms(
            self.program, uVplCount=layout.vpl_count, uInterleave=k, uRMin2=frame.r_min**2,
            uTileSize=layout.ism_size, uTilesPerRow=layout.tiles_per_row, uDepthScale=frame.depth_scale,
            uDepthBias=frame.ism_bias * frame.depth_scale, uJitter=frame.request.visibility_jitter,
            uSubSize=sub_size, uScale=layout.indirect_scale, uSize=layout.indirect_size,
        )
        # One draw per VPL group, each into its own sub-image.
        for gy in range(k):
            for gx in range(k):
                self.framebuffer.viewport = (gx * sub_size[0], gy * sub_size[1], *sub_size)
                set_uniforms(self.program, uGroup=(gx, gy))
                draw_fullscreen(self.vao)
        self.framebuffer.viewport = (0, 0, *self.framebuffer.size)

    def release(self) -> None:
        self.framebuffer.release()
        self.vao.release()
