"""Shadow maps (method step "direct light"): depth of the scene seen from each light view.

One tile of ``shadow_map_size`` texels per light view (a spot or directional light one, a point light
six cube faces), the same projections as the RSM tiles (:class:`~renderer.lights.LightView`). Writes
``shadow.depth``, which the direct pass reads with hardware depth comparison and PCF.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from renderer.core.pipeline import Slot
from renderer.passes.base import LightAtlasPass

if TYPE_CHECKING:
    from renderer.core.frame import Frame


class ShadowPass(LightAtlasPass):
    name = "shadow"
    depends = ("lights",)
    fragment = "shadow.frag"
    size_class = "shadow"
    # Slope-scaled offset keeps lit surfaces from shadowing themselves at grazing angles.
    polygon_offset = (1.5, 2.0)
    outputs = (Slot("shadow.depth", "depth", "shadow", "depth from each light view, one tile per view (NDC "
                    "depth in [0, 1])", "shadow_depth"),)

    def tile(self) -> int:
        return self.layout.shadow_map_size

    def view_uniforms(self, frame: Frame, index: int, origin: tuple[int, int]) -> dict[str, Any]:
        return {"uViewProjection": frame.light_views[index].view_projection}
