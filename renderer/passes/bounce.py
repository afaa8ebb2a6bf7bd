"""More bounces (Ritschel et al. 2008): the flux of every VPL generation after the first.

With ``bounces`` = B the VPL pass places B generations of ``vpl_count`` VPLs: the first from the RSM,
the later ones on area-uniform subsets of the point cloud, and the ISM splat makes every
generation's ISMs in its one dispatch. This pass then computes generation g's flux from generation
g - 1 through g - 1's ISMs (bounce_flux.comp), g = 1 .. B - 1 in order, into ``vpl.all``; the gather
sums over every generation, so the indirect view is the sum of all bounces. With B = 1 it copies.
It also writes the records into ``vpl.texels``, which the gather, the near field and the next
generation's loop read.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import moderngl

from renderer.core.gl import set_uniforms
from renderer.core.pipeline import Gpu, Layout, RenderPass, Resources, Slot
from renderer.methods import method

if TYPE_CHECKING:
    from renderer.core.frame import Frame

GROUP = 64  # local size of bounce_flux.comp


class BouncePass(RenderPass):
    name = "bounce"
    depends = ("gather",)  # r_min and the ISM bias
    kept = True

    outputs = (Slot("vpl.all", "ssbo", "vpl", "VPL records of every generation with their flux (W)"),
               Slot("vpl.texels", "rgba32f", "vpl_texels",
                    "the same records as texels, a row per VPL, for the fragment shaders' loops (records.py)"))

    def __init__(self, visibility: str | None) -> None:
        """`visibility`: the per-VPL paraboloid depth maps (``ism.filled``, ``ir.depth``), or None."""
        self.visibility = visibility
        self.inputs = ("vpl.lights", "points.albedo") + ((visibility,) if visibility else ())

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        if layout.total_vpls > gpu.ctx.info["GL_MAX_TEXTURE_SIZE"]:
            raise RuntimeError(f"{layout.total_vpls} VPLs are more rows than this GL's textures hold "
                               f"({gpu.ctx.info['GL_MAX_TEXTURE_SIZE']})")
        self.ctx = gpu.ctx
        self.layout = layout
        # The slope term stays the shader's default for every method (the exact texels' one is the method's).
        self.shader = gpu.shaders.compute("bounce_flux.comp", {"VISIBILITY": self.visibility is not None,
                                                               **method(layout.method).depth_test_defines(slope=False)})

    def execute(self, frame: Frame, resources: Resources) -> None:
        layout = self.layout
        self.ctx.copy_buffer(resources.buffer("vpl.all"), resources.buffer("vpl.lights"))
        if layout.bounces > 1:
            self._bounce(frame, resources)
        self._publish(resources)

    def _publish(self, resources: Resources) -> None:
        """``vpl.texels`` from ``vpl.all`` as it is now."""
        self.ctx.memory_barrier()  # the texture is read from the buffer (a pixel unpack) after the writes
        resources.texture("vpl.texels").write(resources.buffer("vpl.all"))

    def _bounce(self, frame: Frame, resources: Resources) -> None:
        layout = self.layout
        self.ctx.memory_barrier()
        resources.buffer("vpl.all").bind_to_storage_buffer(0)
        resources.buffer("points.albedo").bind_to_storage_buffer(4)
        resources.texture("vpl.texels").use(1)
        uniforms = {"uVplCount": layout.vpl_count, "uRMin2": frame.r_min**2, "vplTexels": 1,
                    "uAreaPerVpl": frame.scene_gpu.points.area_per_point * layout.point_count / layout.vpl_count}
        if self.visibility is not None:
            atlas = resources.texture(self.visibility)
            atlas.filter = (moderngl.NEAREST, moderngl.NEAREST)
            atlas.use(0)
            uniforms.update(frame.ism_uniforms(), visibilityAtlas=0)
        set_uniforms(self.shader, **uniforms)
        for generation in range(1, layout.bounces):  # each from the one before: in order
            self._publish(resources)  # the generation before, with its flux, for the loop's loads
            set_uniforms(self.shader, uFirst=generation * layout.vpl_count)
            self.shader.run(-(-layout.vpl_count // GROUP))
            self.ctx.memory_barrier()
