"""Camera G-buffer (method step "deferred shading"): rasterise the scene once from the camera.

Reads the scene's vertices and materials; writes world position, camera-facing normal, linear albedo
and distance to the eye per pixel. Every later screen-space pass shades from these slots.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from renderer.core.pipeline import Slot
from renderer.passes.base import SceneRasterPass

if TYPE_CHECKING:
    from renderer.core.frame import Frame


class GBufferPass(SceneRasterPass):
    name = "gbuffer"
    depends = ("camera",)
    fragment = "gbuffer.frag"
    size_class = "screen"
    # The camera sees a one-sided surface from its front only; the lights' passes keep both sides, so
    # such a wall still occludes light from behind (no leak).
    cull_one_sided = True
    outputs = (
        Slot("gbuffer.position", "rgba32f", "screen", "world position (m), w = 1 where geometry is", "position"),
        Slot("gbuffer.normal", "rgba32f", "screen", "unit normal toward the camera, w distance from the eye (m)",
             "normal"),
        Slot("gbuffer.albedo", "rgba32f", "screen", "linear Lambertian albedo", "albedo"),
        Slot("gbuffer.depth", "r32f", "screen", "distance from the eye (m)", "distance"),
    )

    def uniforms(self, frame: Frame) -> dict[str, Any]:
        return {"uViewProjection": frame.view_projection, "uEyePosition": tuple(frame.eye)}

    def view(self, frame: Frame) -> np.ndarray:
        return frame.view_projection
