"""Composition (method step "composition"): L = L0 + L1, L1 = rho / pi * E1, all linear.

Reads ``direct.radiance``, ``indirect.irradiance`` (the VPLs' far parts, upsampled with joint
bilateral weights when they were gathered at a lower resolution), ``indirect.near`` (their near parts,
at full resolution; at k > 4 the blur has added them), ``gbuffer.albedo`` and ``gbuffer.normal``; writes
``final.radiance`` and ``indirect.radiance`` (W / (sr m^2)).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from renderer.core.pipeline import Layout, Slot
from renderer.passes.base import FullscreenPass
from renderer.passes.near_field import near_full_resolution

if TYPE_CHECKING:
    from renderer.core.frame import Frame


class ComposePass(FullscreenPass):
    name = "compose"
    depends = ("gather", "seed")  # k: where the near parts are added; the sample: the gathered pixel (gather_offset)
    fragment = "compose.frag"
    inputs = ("direct.radiance", "indirect.irradiance", "indirect.near", "gbuffer.albedo", "gbuffer.normal")
    outputs = (
        Slot("final.radiance", "rgba32f", "screen", "direct + one-bounce radiance", "radiance"),
        Slot("indirect.radiance", "rgba32f", "screen", "one-bounce radiance L1", "radiance"),
    )

    def defines(self, layout: Layout) -> dict[str, object]:
        # A define, not a uniform branch: llvmpipe ran the full-resolution case 2.5x slower with the branch.
        return {"UPSAMPLE": layout.indirect_scale > 1}

    def uniforms(self, frame: Frame) -> dict[str, Any]:
        return {"uIndirectScale": self.layout.indirect_scale, "uGatherOffset": frame.gather_offset,
                "uNearFull": int(near_full_resolution(frame))}
