"""Indirect light (method step "deferred indirect shading"): every pixel gathers its VPL group, with
ISM visibility (method ``ism``), exact shadow-map visibility (``ir``) or none (``rsm``).

Reads the G-buffer, ``vpl.texels`` (every VPL generation) and, with visibility, ``ism.filled`` or ``ir.depth``; writes
``indirect.interleaved``: one-bounce irradiance E1 (W/m^2) estimated from the pixel's interleaved
group, scaled to all VPLs, of the VPLs' far parts (the near parts are renderer/passes/near_field.py's).
The blur pass turns it into a full estimate.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from renderer.core.gl import set_uniforms
from renderer.core.pipeline import Layout, Resources, Slot
from renderer.passes.near_field import GatherPass, near_uniforms

if TYPE_CHECKING:
    from renderer.core.frame import Frame


# VPL evaluations per draw at most: a larger group's sub-image is drawn in bands of rows, between which a
# stop request is honoured (a 1024x1024 full gather of 1024 VPLs is one 15 s draw on llvmpipe otherwise,
# and its client's leaving could only kill the render process). About half a second here. The stop is
# asked (after waiting for the draws) once that many are queued: a frame of the usual sizes never waits.
BAND_EVALUATIONS = 30_000_000


def sub_image_size(layout: Layout, interleave: int) -> tuple[int, int]:
    """Size of one VPL group's deinterleaved sub-image: the indirect resolution over k, rounded up."""
    width, height = layout.indirect_size
    return -(-width // interleave), -(-height // interleave)


class IndirectPass(GatherPass):
    name = "indirect"
    depends = ("gather", "seed")  # seed: the accumulated sample rotates the VPL subsets
    fragment = "indirect.frag"
    outputs = (
        Slot("indirect.interleaved", "rgba32f", "indirect_interleaved",
             "irradiance from each pixel's VPL group (W/m^2), deinterleaved into k x k sub-images"),
    )

    def uniforms(self, frame: Frame) -> dict[str, Any]:
        layout = self.layout
        return {
            **frame.ism_uniforms(), **near_uniforms(frame), "uTotalVpls": layout.total_vpls,
            "uInterleave": frame.interleave,
            "uRMin2": frame.r_min**2, "uJitter": frame.visibility_jitter,
            "uGroupRotation": frame.sample % (frame.interleave * frame.interleave),
            "uSubSize": sub_image_size(layout, frame.interleave), "uScale": layout.indirect_scale,
            "uSize": layout.indirect_size, "uGatherOffset": frame.gather_offset,
        }

    def draw(self, frame: Frame, resources: Resources) -> None:
        resources.buffer("near.bins").bind_to_storage_buffer(1)
        k = frame.interleave
        sub_size = sub_image_size(self.layout, k)
        # One draw per VPL group, each into its own sub-image (in bands of rows where it is large:
        # gl_FragCoord is the window's, so a band's viewport changes no pixel's value).
        per_row = sub_size[0] * -(-self.layout.total_vpls // (k * k))
        band = max(1, min(sub_size[1], BAND_EVALUATIONS // max(per_row, 1)))
        queued = 0  # evaluations drawn since the last stop check
        for gy in range(k):
            for gx in range(k):
                set_uniforms(self.program, uGroup=(gx, gy))
                for row in range(0, sub_size[1], band):
                    rows = min(band, sub_size[1] - row)
                    if queued and queued + rows * per_row > BAND_EVALUATIONS:
                        self.check_stop(self.framebuffer.ctx, f"at VPL group {gx + k * gy}, row {row}")
                        queued = 0
                    self.framebuffer.viewport = (gx * sub_size[0], gy * sub_size[1] + row, sub_size[0], rows)
                    super().draw(frame, resources)
                    queued += rows * per_row
        self.framebuffer.viewport = (0, 0, *self.framebuffer.size)
