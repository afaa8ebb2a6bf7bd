"""Reflective shadow map (method step "RSM"): position, normal and reflected flux per light texel.

Phi_p = rho_p I f(theta_p) dOmega_p with dOmega_p = a cos^3(alpha), so that the flux of all texels
sums to the light's flux into its cone times the albedo. Writes ``rsm.position``, ``rsm.normal``,
``rsm.flux`` (W); the VPL pass samples them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from renderer.passes.base import SceneRasterPass
from renderer.pipeline import Slot

if TYPE_CHECKING:
    from renderer.frame import Frame


class RsmPass(SceneRasterPass):
    name = "rsm"
    depends = ("lights",)
    fragment = "rsm.frag"
    size_class = "rsm"
    outputs = (
        Slot("rsm.position", "rgba32f", "rsm", "world position (m), w = 1 where geometry is", "position"),
        Slot("rsm.normal", "rgba32f", "rsm", "unit normal turned toward the light", "normal"),
        Slot("rsm.flux", "rgba32f", "rsm", "reflected flux Phi_p (W, RGB)", "flux"),
    )

    def uniforms(self, frame: Frame) -> dict[str, Any]:
        view = frame.light_view
        return {**view.uniforms, "uViewProjection": view.view_projection, "uTanHalfFov": view.tan_half_fov,
                "uRsmSize": float(self.layout.rsm_size)}
