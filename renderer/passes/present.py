"""Presentation: the selected view as linear values (the .npy output) and as display sRGB (PNG).

Reads the slot the view names (the views are the slots of the method's passes that declare a view
mapping); writes ``present.linear`` (radiance views: unexposed radiance; buffer views: their fixed
[0, 1] mapping) and ``present.display`` (exposure, tone map and sRGB encoding for radiance views).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import moderngl

from renderer.passes.base import FullscreenPass
from renderer.pipeline import VIEW_MAPPINGS, RenderPass, Resources, Slot, view_slots

if TYPE_CHECKING:
    from renderer.frame import Frame

TONE_MAP_CODES = {"clamp": 0, "reinhard": 1, "aces": 2}
OUTPUT_SLOTS = ("present.linear", "present.display")


def brightest_texel_flux(frame: Frame, rsm_size: int) -> float:
    """The flux of the brightest RSM texel any light could give (on the axis, head-on, albedo 1): the
    RSM flux view shows rho f cos^3 (perspective) or rho cos (orthographic) in [0, 1] against it."""
    brightest = 1e-30
    for view in frame.light_views:
        light = frame.lights[view.light]
        rgb = light.irradiance if view.orthographic else light.intensity  # type: ignore[union-attr]
        area = (view.extent[0] * view.extent[1] if view.orthographic else (2.0 * view.tan_half_fov) ** 2)
        brightest = max(brightest, max(rgb) * area / rsm_size**2)
    return brightest


class PresentPass(FullscreenPass):
    name = "present"
    depends = ("view", "display", "camera", "lights")
    fragment = "present.frag"
    outputs = (
        Slot("present.linear", "rgba32f", "screen", "the view's linear values"),
        Slot("present.display", "rgba8", "screen", "the view for display, sRGB"),
    )

    def __init__(self, upstream: Sequence[RenderPass]) -> None:
        self.views = view_slots(upstream)
        self.inputs = tuple(slot.name for slot in self.views.values())

    def reads(self, view: str) -> tuple[str, ...]:
        return (self.views[view].name,)

    def textures(self, frame: Frame, resources: Resources) -> dict[str, moderngl.Texture]:
        source = resources.texture(self.views[frame.view].name)
        if source.depth:
            source.compare_func = ""  # read depth values, not comparisons
        return {"sourceSlot": source}

    def uniforms(self, frame: Frame) -> dict[str, Any]:
        mapping = self.views[frame.view].view
        assert mapping is not None
        scene = frame.scene
        axis_flux = brightest_texel_flux(frame, self.layout.rsm_size)
        eye_range = scene.diagonal + math.dist(frame.eye, scene.bounds.mean(0))
        return {
            "uMode": VIEW_MAPPINGS[mapping], "uExposure": 2.0**frame.exposure,
            "uToneMap": TONE_MAP_CODES[frame.tone_map], "uBoundsMin": scene.bounds[0],
            "uBoundsSize": scene.bounds[1] - scene.bounds[0],
            "uScale": 1.0 / axis_flux if mapping == "flux" else 1.0 / eye_range,
            "uShadowNearFar": (0.0, 0.0) if frame.light_views[0].orthographic else frame.light_views[0].depth_range,
        }
