"""Exact per-VPL visibility (method ``ir``, classic instant radiosity; Keller 1997): every VPL's
paraboloid shadow map rasterised from the scene's triangles, not points, the VPLs as instances of a
few draws (BATCH_TRIANGLES each) into one atlas, the ISMs' layout and depth unit.

Reads the tessellated scene and ``vpl.lights``; writes ``ir.depth`` (distance / scene diagonal,
-1 where nothing is seen). The paraboloid maps straight edges to curves, so the scene is drawn
tessellated to edges under a fraction of its diagonal (SceneGpu.tessellated): between vertices the
rasteriser interpolates linearly, and the fragment computes its exact distance.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import moderngl

from renderer.core.gl import set_uniforms
from renderer.core.pipeline import Gpu, Layout, RenderPass, Resources, Slot

if TYPE_CHECKING:
    from renderer.core.frame import Frame

CLIP_PLANES = 5  # the VPL's tangent plane and the four sides of its tile
# Triangles drawn per batch of VPLs (at least one VPL a batch): between batches a stop request is
# honoured, so a client that leaves stops the pass within about a second on llvmpipe (~0.5 us a
# triangle) instead of holding the render process for the whole pass (Sibenik, 256 VPLs: 9 s).
BATCH_TRIANGLES = 2_000_000


class IrShadowPass(RenderPass):
    name = "ir_shadow"
    depends = ()
    kept = True
    inputs = ("scene.vertices", "vpl.lights")
    outputs = (Slot("ir.depth", "r32f", "atlas", "exact paraboloid depth per VPL (depth / scene diagonal, "
                                                 "-1 empty)", "ism_depth"),)

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.layout = layout
        self.program = gpu.shaders.program("ir_shadow.vert", "ir_shadow.frag")
        self.depth = gpu.ctx.depth_renderbuffer(layout.atlas_size)
        self.framebuffer = gpu.ctx.framebuffer([resources.texture("ir.depth")], self.depth)

    def execute(self, frame: Frame, resources: Resources) -> None:
        self.framebuffer.use()
        self.framebuffer.clear(-1.0, -1.0, -1.0, -1.0, depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        for plane in range(CLIP_PLANES):
            self.ctx.enable_direct(0x3000 + plane)  # GL_CLIP_DISTANCE0 + i
        resources.buffer("vpl.lights").bind_to_storage_buffer(0)
        layout = self.layout
        uniforms = frame.ism_uniforms()
        set_uniforms(self.program, uTileSize=uniforms["uTileSize"], uTilesPerRow=uniforms["uTilesPerRow"],
                     uDepthScale=uniforms["uDepthScale"], uAtlasSize=tuple(float(s) for s in layout.atlas_size))
        vao, vertices = frame.scene_gpu.tessellated(self.program)
        batch = max(1, BATCH_TRIANGLES // max(vertices // 3, 1))
        try:
            for first in range(0, layout.total_vpls, batch):
                if first:
                    self.check_stop(self.ctx, f"after {first} VPLs")
                set_uniforms(self.program, uFirstVpl=first)
                vao.render(moderngl.TRIANGLES, vertices=vertices, instances=min(batch, layout.total_vpls - first))
        finally:
            for plane in range(CLIP_PLANES):
                self.ctx.disable_direct(0x3000 + plane)

    def release(self) -> None:
        self.framebuffer.release()
        self.depth.release()
