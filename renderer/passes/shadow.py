"""Spot-light shadow map (method step "direct light"): depth of the scene seen from the light.

Same projection as the RSM (the light's :class:`~renderer.lights.LightView`). Writes
``shadow.depth``, which the direct pass reads with hardware depth comparison and PCF.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from renderer.passes.base import SceneRasterPass
from renderer.pipeline import Slot

if TYPE_CHECKING:
    from renderer.frame import Frame


class ShadowPass(SceneRasterPass):
    name = "shadow"
    depends = ("lights",)
    fragment = "shadow.frag"
    size_class = "shadow"
    # Slope-scaled offset keeps lit surfaces from shadowing themselves at grazing angles.
    polygon_offset = (1.5, 2.0)
    outputs = (Slot("shadow.depth", "depth", "shadow", "depth from the spot light (NDC depth in [0, 1])",
                    "shadow_depth"),)

    def uniforms(self, frame: Frame) -> dict[str, Any]:
        return {"uViewProjection": frame.light_view.view_projection}
