"""Composition (method step "composition"): L = L0 + L1, L1 = rho / pi * E1, all linear.

Shades L0 itself (shaders/direct.glsl, as the direct pass does for the direct view): one full-screen
pass and one float target fewer per frame.

Reads ``gbuffer.position`` and ``shadow.depth`` (for L0), ``indirect.irradiance`` (the VPLs' far
parts, upsampled with joint bilateral weights when they were gathered at a lower resolution),
``indirect.near`` (their near parts, at full resolution; at k > 4 the blur has added them),
``gbuffer.albedo`` and ``gbuffer.normal``; writes ``final.radiance`` and ``indirect.radiance``
(W / (sr m^2)).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import moderngl

from renderer.core.pipeline import Layout, Resources, Slot
from renderer.passes.base import FullscreenPass
from renderer.passes.direct import compare_shadow_depth, direct_defines, direct_uniforms
from renderer.passes.near_field import near_full_resolution

if TYPE_CHECKING:
    from renderer.core.frame import Frame


class ComposePass(FullscreenPass):
    name = "compose"
    # lights: L0; k: where the near parts are added; the sample: the gathered pixel (gather_offset)
    depends = ("lights", "gather", "seed")
    fragment = "compose.frag"
    inputs = ("gbuffer.position", "gbuffer.normal", "gbuffer.albedo", "shadow.depth", "indirect.irradiance",
              "indirect.near")
    outputs = (
        Slot("final.radiance", "rgba32f", "screen", "direct + one-bounce radiance", "radiance"),
        Slot("indirect.radiance", "rgba32f", "screen", "one-bounce radiance L1", "radiance"),
    )

    def defines(self, layout: Layout) -> dict[str, object]:
        # A define, not a uniform branch: llvmpipe ran the full-resolution case 2.5x slower with the branch.
        return {"UPSAMPLE": layout.indirect_scale > 1, **direct_defines(layout)}

    def textures(self, frame: Frame, resources: Resources) -> dict[str, moderngl.Texture]:
        compare_shadow_depth(resources)
        return super().textures(frame, resources)

    def uniforms(self, frame: Frame) -> dict[str, Any]:
        return {**direct_uniforms(frame, self.layout), "uIndirectScale": self.layout.indirect_scale,
                "uGatherOffset": frame.gather_offset, "uNearFull": int(near_full_resolution(frame))}
