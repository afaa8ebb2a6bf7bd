"""Debug view of the VPLs: dots over the dimmed albedo, coloured by normalised flux.

Reads ``gbuffer.albedo`` and ``vpl.lights``; writes ``vpl.positions``. The pipeline runs it only
when that view is shown (nothing else reads its slot).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import moderngl

from renderer.core.gl import set_uniforms
from renderer.core.pipeline import Gpu, Layout, Resources, Slot
from renderer.passes.base import FullscreenPass

if TYPE_CHECKING:
    from renderer.core.frame import Frame


class VplOverlayPass(FullscreenPass):
    name = "vpl_overlay"
    depends = ("camera",)
    fragment = "vpl_backdrop.frag"
    inputs = ("gbuffer.albedo", "vpl.lights")
    outputs = (Slot("vpl.positions", "rgba32f", "screen", "VPL positions over the dimmed albedo", "albedo"),)

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        super().setup(gpu, layout, resources)
        self.dots = gpu.shaders.program("vpl_overlay.vert", "vpl_overlay.frag")
        self.dots_vao = gpu.ctx.vertex_array(self.dots, [])

    def draw(self, frame: Frame, resources: Resources) -> None:
        super().draw(frame, resources)  # the backdrop
        self.ctx.enable(moderngl.PROGRAM_POINT_SIZE)
        resources.buffer("vpl.lights").bind_to_storage_buffer(0)
        set_uniforms(self.dots, uViewProjection=frame.view_projection, uFluxScale=1.0)
        self.dots_vao.render(moderngl.POINTS, vertices=self.layout.total_vpls)
        self.ctx.disable(moderngl.PROGRAM_POINT_SIZE)

    def release(self) -> None:
        super().release()
        self.dots_vao.release()
