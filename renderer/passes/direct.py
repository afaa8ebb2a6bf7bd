"""Direct light (method step "spot light"), summed over the lights: E0 = I f(theta) V max(0, n.w) / r^2
for spot and point lights, E V max(0, n.w) for directional ones; L0 = rho / pi E0.

Reads the G-buffer and ``shadow.depth`` (each light's tiles); writes ``direct.radiance``
(W / (sr m^2), linear RGB).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import moderngl

from renderer.core.pipeline import Resources, Slot
from renderer.passes.base import FullscreenPass

if TYPE_CHECKING:
    from renderer.core.frame import Frame


class DirectPass(FullscreenPass):
    name = "direct"
    depends = ("lights",)
    fragment = "direct.frag"
    inputs = ("gbuffer.position", "gbuffer.normal", "gbuffer.albedo", "shadow.depth")
    outputs = (Slot("direct.radiance", "rgba32f", "screen", "outgoing radiance of direct light, L0", "radiance"),)

    def textures(self, frame: Frame, resources: Resources) -> dict[str, moderngl.Texture]:
        shadow = resources.texture("shadow.depth")
        shadow.compare_func = "<="  # the present pass turns comparison off to show the depths
        shadow.filter = (moderngl.LINEAR, moderngl.LINEAR)
        return super().textures(frame, resources)

    def uniforms(self, frame: Frame) -> dict[str, Any]:
        return {**frame.light_uniforms(), **frame.light_view_uniforms(self.layout.shadow_map_size)}
