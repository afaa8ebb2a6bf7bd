"""Reflective shadow map (method step "RSM"): position, normal and reflected flux per light texel.

Phi_p = rho_p I f(theta_p) dOmega_p with dOmega_p = a cos^3(alpha), so that the flux of all texels
sums to the light's flux into its cone times the albedo. Writes ``rsm.position``, ``rsm.normal``,
``rsm.flux`` (W); the VPL pass samples them.
"""

from __future__ import annotations

import moderngl

from renderer.frame import Frame, set_uniforms
from renderer.passes._fullscreen import output_framebuffer
from renderer.pipeline import Gpu, Layout, RenderPass, Resources, Slot


class RsmPass(RenderPass):
    name = "rsm"
    inputs = ("scene.vertices",)
    outputs = (
        Slot("rsm.position", "rgba32f", "rsm", "world position (m), w = 1 where geometry is"),
        Slot("rsm.normal", "rgba32f", "rsm", "unit normal turned toward the light"),
        Slot("rsm.flux", "rgba32f", "rsm", "reflected flux Phi_p (W, RGB)"),
    )

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.program = gpu.shaders.program("scene.vert", "rsm.frag")
        self.depth = gpu.ctx.depth_renderbuffer(layout.size_of("rsm"))
        self.framebuffer = output_framebuffer(gpu.ctx, resources, self.outputs, self.depth)
        self.size = layout.rsm_size

    def execute(self, frame: Frame, resources: Resources) -> None:
        self.framebuffer.use()
        self.framebuffer.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        set_uniforms(
            self.program, **frame.light_uniforms(), uViewProjection=frame.light_view_projection,
            uTanHalfFov=frame.light_tan_half_fov, uRsmSize=float(self.size),
        )
        frame.scene_gpu.draw(self.program)

    def release(self) -> None:
        self.framebuffer.release()
        self.depth.release()
