"""Reflective shadow maps (method step "RSM"): position, normal and reflected flux per light texel.

One tile of ``rsm_size`` texels per light view. Phi_p = rho_p I f(theta_p) dOmega_p with
dOmega_p = a cos^3(alpha) for a perspective view (spot; point-light cube faces, f = 1), and
Phi_p = rho_p E A_p for the orthographic view of a directional light, so that the flux of all texels
sums to the flux each light sends into the scene times the albedo. Writes ``rsm.position``,
``rsm.normal``, ``rsm.flux`` (W); the VPL pass samples all tiles as one set of strata, so the VPL
budget is shared among the lights in proportion to their reflected flux.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from renderer.core.pipeline import Slot
from renderer.passes.base import LightAtlasPass

if TYPE_CHECKING:
    from renderer.core.frame import Frame


class RsmPass(LightAtlasPass):
    name = "rsm"
    depends = ("lights",)
    fragment = "rsm.frag"
    size_class = "rsm"
    outputs = (
        Slot("rsm.position", "rgba32f", "rsm", "world position (m), w = 1 where geometry is", "position"),
        Slot("rsm.normal", "rgba32f", "rsm", "unit normal turned toward the light", "normal"),
        Slot("rsm.flux", "rgba32f", "rsm", "reflected flux Phi_p (W, RGB)", "flux"),
    )

    def tile(self) -> int:
        return self.layout.rsm_size

    def view_uniforms(self, frame: Frame, index: int, origin: tuple[int, int]) -> dict[str, Any]:
        view = frame.light_views[index]
        return {"uViewProjection": view.view_projection, "uLight": view.light, "uTileOrigin": origin,
                "uTileSize": float(self.layout.rsm_size), "uOrthographic": int(view.orthographic),
                "uTanHalfFov": view.tan_half_fov, "uExtent": view.extent}
