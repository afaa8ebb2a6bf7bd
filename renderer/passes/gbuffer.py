"""Camera G-buffer (method step "deferred shading"): rasterise the scene once from the camera.

Reads the scene's vertices and materials; writes world position, camera-facing normal, linear albedo
and distance to the eye per pixel. Every later screen-space pass shades from these slots.
"""

from __future__ import annotations

import moderngl

from renderer.frame import Frame, set_uniforms
from renderer.passes._fullscreen import output_framebuffer
from renderer.pipeline import Gpu, Layout, RenderPass, Resources, Slot


class GBufferPass(RenderPass):
    name = "gbuffer"
    inputs = ("scene.vertices",)
    outputs = (
        Slot("gbuffer.position", "rgba32f", "screen", "world position (m), w = 1 where geometry is"),
        Slot("gbuffer.normal", "rgba32f", "screen", "unit normal toward the camera, w distance from the eye (m)"),
        Slot("gbuffer.albedo", "rgba32f", "screen", "linear Lambertian albedo"),
        Slot("gbuffer.depth", "r32f", "screen", "distance from the eye (m)"),
    )

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.program = gpu.shaders.program("scene.vert", "gbuffer.frag")
        self.depth = gpu.ctx.depth_renderbuffer(layout.size_of("screen"))
        self.framebuffer = output_framebuffer(gpu.ctx, resources, self.outputs, self.depth)

    def execute(self, frame: Frame, resources: Resources) -> None:
        self.framebuffer.use()
        self.framebuffer.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        set_uniforms(self.program, uViewProjection=frame.view_projection, uEyePosition=tuple(frame.eye))
        frame.scene_gpu.draw(self.program)

    def release(self) -> None:
        self.framebuffer.release()
        self.depth.release()
