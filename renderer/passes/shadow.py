"""Spot-light shadow map (method step "direct light"): depth of the scene seen from the light.

Same projection as the RSM (FOV = 2 cutoff). Writes ``shadow.depth``, which the direct pass reads
with hardware depth comparison and 3x3 PCF.
"""

from __future__ import annotations

import moderngl

from renderer.frame import Frame, set_uniforms
from renderer.pipeline import Gpu, Layout, RenderPass, Resources, Slot


class ShadowPass(RenderPass):
    name = "shadow"
    inputs = ("scene.vertices",)
    outputs = (Slot("shadow.depth", "depth", "shadow", "depth from the spot light (NDC depth in [0, 1])"),)

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.program = gpu.shaders.program("scene.vert", "shadow.frag")
        self.depth = resources.texture("shadow.depth")
        self.framebuffer = gpu.ctx.framebuffer(depth_attachment=self.depth)

    def execute(self, frame: Frame, resources: Resources) -> None:
        self.framebuffer.use()
        self.framebuffer.clear(depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        # Slope-scaled offset keeps lit surfaces from shadowing themselves at grazing angles.
        self.ctx.polygon_offset = (1.5, 2.0)
        set_uniforms(self.program, uViewProjection=frame.light_view_projection)
        frame.scene_gpu.draw(self.program)
        self.ctx.polygon_offset = (0.0, 0.0)

    def release(self) -> None:
        self.framebuffer.release()
