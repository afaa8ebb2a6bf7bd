"""VPL sampling (method step "virtual point lights"): one VPL per stratum of the RSM.

The RSM's texels in Morton order are cut into ``vpl_count`` equal runs; each VPL takes its stratum's
total flux (so VPL flux sums to RSM flux exactly) and sits on one texel chosen by a fixed per-VPL
random number: uniformly (``stratified``) or in proportion to flux (``importance``). Writes
``vpl.lights``: an SSBO of ``vpl_count`` records {position, normal, flux} (48 bytes each).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from renderer.gl import bind_textures, set_uniforms
from renderer.pipeline import Gpu, Layout, RenderPass, Resources, Slot
from renderer.sampling import vpl_rotation

if TYPE_CHECKING:
    from renderer.frame import Frame


def threads_per_vpl(texels_per_stratum: int) -> int:
    """Work-group size: about 32 texels a thread, 4 to 64 threads (measured best on llvmpipe)."""
    wanted = -(-texels_per_stratum // 32)
    return min(64, max(4, 1 << (wanted - 1).bit_length()))


class VplPass(RenderPass):
    name = "vpl"
    depends = ("seed",)
    inputs = ("rsm.position", "rsm.normal", "rsm.flux")
    outputs = (Slot("vpl.lights", "ssbo", "vpl", "VPL records: position, normal, flux (W)"),)

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        threads = threads_per_vpl(layout.rsm_size**2 // layout.vpl_count)
        self.shader = gpu.shaders.compute(
            "vpl_sample.comp", {"VPL_IMPORTANCE": layout.vpl_sampling == "importance", "THREADS": threads}
        )
        self.layout = layout

    def execute(self, frame: Frame, resources: Resources) -> None:
        bind_textures(self.shader, {
            "rsmPosition": resources.texture("rsm.position"),
            "rsmNormal": resources.texture("rsm.normal"),
            "rsmFlux": resources.texture("rsm.flux"),
        })
        resources.buffer("vpl.lights").bind_to_storage_buffer(0)
        set_uniforms(
            self.shader, uVplCount=self.layout.vpl_count, uRsmSize=self.layout.rsm_size,
            uSeed=frame.seed, uRotation=vpl_rotation(frame.sample),
        )
        self.shader.run(self.layout.vpl_count)  # one work group per VPL
        self.ctx.memory_barrier()
