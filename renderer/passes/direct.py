"""Direct light (method step "spot light"), summed over the lights: E0 = I f(theta) V max(0, n.w) / r^2
for spot and point lights, E V max(0, n.w) for directional ones; L0 = rho / pi E0 (shaders/direct.glsl).

Reads the G-buffer and ``shadow.depth`` (each light's tiles); writes ``direct.radiance``
(W / (sr m^2), linear RGB) for the direct view. The composition (compose.py) shades direct light
itself, so the final and indirect views do not run this pass: with a one-view light's uniform view
index (direct.glsl), direct light and presentation went from 22.6-23.0 to 18.2-19.1 ms per camera-only
frame at 512x512 on llvmpipe.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import moderngl

from renderer.core.pipeline import Layout, Resources, Slot
from renderer.passes.base import FullscreenPass

if TYPE_CHECKING:
    from renderer.core.frame import Frame


class DirectPass(FullscreenPass):
    name = "direct"
    depends = ("lights",)
    fragment = "direct.frag"
    inputs = ("gbuffer.position", "gbuffer.normal", "gbuffer.albedo", "shadow.depth")
    outputs = (Slot("direct.radiance", "rgba32f", "screen", "outgoing radiance of direct light, L0", "radiance"),)

    def defines(self, layout: Layout) -> dict[str, object]:
        return direct_defines(layout)

    def textures(self, frame: Frame, resources: Resources) -> dict[str, moderngl.Texture]:
        compare_shadow_depth(resources)
        return super().textures(frame, resources)

    def uniforms(self, frame: Frame) -> dict[str, Any]:
        return direct_uniforms(frame, self.layout)


def compare_shadow_depth(resources: Resources) -> None:
    """``shadow.depth`` as direct.glsl samples it: hardware comparisons, bilinear (2x2 PCF)."""
    shadow = resources.texture("shadow.depth")
    shadow.compare_func = "<="  # the present pass turns comparison off to show the depths
    shadow.filter = (moderngl.LINEAR, moderngl.LINEAR)


def direct_defines(layout: Layout) -> dict[str, object]:
    """The defines of direct.glsl: whether a light's view depends on the point (a point light's cube),
    and else how many lights there are (one view each), so its loop over them unrolls: at 512x512 on
    llvmpipe the present pass took 20.3-22.0 against 21.7-22.6 ms (the box, Sponza; the two programs
    alternated in one process), the same values bit for bit."""
    return {"MULTI_VIEW_LIGHTS": layout.multi_view_lights,
            "LIGHT_COUNT": 0 if layout.multi_view_lights else layout.light_views}


def direct_uniforms(frame: Frame, layout: Layout) -> dict[str, Any]:
    """The uniforms of direct.glsl: the lights and their shadow-map views."""
    return {**frame.light_uniforms(), **frame.light_view_uniforms(layout.shadow_map_size)}
