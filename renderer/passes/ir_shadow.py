"""Exact per-VPL visibility (method ``ir``, classic instant radiosity; Keller 1997): every VPL's
paraboloid shadow map rasterised from the scene's triangles, not points, the VPLs as instances of a
few draws (BATCH_TRIANGLES each) into one atlas, the ISMs' layout and depth unit.

Reads the scene's triangles and ``vpl.lights``; writes ``ir.depth`` (distance / scene diagonal,
-1 where nothing is seen). The paraboloid maps straight edges to arcs, and between vertices the
rasteriser interpolates linearly (the fragment computes its exact distance): the short triangles are
drawn as they are, the long ones as patches split per VPL, spaced by angle, until each piece spans a
few degrees of its hemisphere (SceneGpu.exact_geometry, shaders/ir_shadow.tesc). With the whole
scene split once to edges of a tenth of its diagonal instead, a wall centimetres from a VPL was drawn
as chords: a light inside the closed tall block lit the room with 5.7% of what it gives from the
room's centre (1.3% now, what the depth test's bias lets through at the block's foot, as with the
ISMs); against ray casts the sunlit Sibenik's falsely visible weight went 0.044 -> 0.026 and its
falsely occluded 0.078 -> 0.062, Sponza's 0.048 -> 0.042 (256 VPLs, seeds 0 and 1).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import moderngl

from renderer.core.gl import set_uniforms
from renderer.core.pipeline import Gpu, Layout, RenderPass, Resources, Slot
from renderer.scenes.gpu import PATCH_COST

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
        self.patch_program = gpu.shaders.program("ir_patch.vert", "ir_shadow.frag",
                                                 tessellation=("ir_shadow.tesc", "ir_shadow.tese"))
        self.depth = gpu.ctx.depth_renderbuffer(layout.atlas_size)
        self.framebuffer = gpu.ctx.framebuffer([resources.texture("ir.depth")], self.depth)

    def execute(self, frame: Frame, resources: Resources) -> None:
        self.framebuffer.use()
        self.framebuffer.clear(-1.0, -1.0, -1.0, -1.0, depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        self.ctx.patch_vertices = 3  # each long triangle a patch, split per VPL (ir_shadow.tesc)
        for plane in range(CLIP_PLANES):
            self.ctx.enable_direct(0x3000 + plane)  # GL_CLIP_DISTANCE0 + i
        resources.buffer("vpl.lights").bind_to_storage_buffer(0)
        layout = self.layout
        uniforms = frame.ism_uniforms()
        for program in (self.program, self.patch_program):
            set_uniforms(program, uTileSize=uniforms["uTileSize"], uTilesPerRow=uniforms["uTilesPerRow"],
                         uDepthScale=uniforms["uDepthScale"], uAtlasSize=tuple(float(s) for s in layout.atlas_size))
        (plain, plain_vertices), (patches, patch_vertices) = frame.scene_gpu.exact_geometry(
            self.program, self.patch_program)
        cost = (plain_vertices + PATCH_COST * patch_vertices) // 3  # in plain triangles
        batch = max(1, BATCH_TRIANGLES // max(cost, 1))
        try:
            for first in range(0, layout.total_vpls, batch):
                if first:
                    self.check_stop(self.ctx, f"after {first} VPLs")
                instances = min(batch, layout.total_vpls - first)
                if plain_vertices:
                    set_uniforms(self.program, uFirstVpl=first)
                    plain.render(moderngl.TRIANGLES, vertices=plain_vertices, instances=instances)
                if patch_vertices:
                    set_uniforms(self.patch_program, uFirstVpl=first)
                    patches.render(moderngl.PATCHES, vertices=patch_vertices, instances=instances)
        finally:
            for plane in range(CLIP_PLANES):
                self.ctx.disable_direct(0x3000 + plane)

    def release(self) -> None:
        self.framebuffer.release()
        self.depth.release()
