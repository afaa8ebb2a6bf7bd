"""Camera G-buffer (method step "deferred shading"): rasterise the scene once from the camera.

Reads the scene's vertices and materials; writes world position, camera-facing normal (its w the
distance to the eye) and linear albedo per pixel. Every later screen-space pass shades from these
slots. The distance view (``gbuffer.depth``) is the normal's w copied by its own pass, which runs only
when that view is shown: as a fourth target of every G-buffer it cost Sibenik's 512x512 G-buffer
2-3 ms of 26-30 (benches alternated), written for no other pass.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from renderer.core.pipeline import Slot
from renderer.passes.base import FullscreenPass, SceneRasterPass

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
    )

    def uniforms(self, frame: Frame) -> dict[str, Any]:
        return {"uViewProjection": frame.view_projection, "uEyePosition": tuple(frame.eye)}

    def view(self, frame: Frame) -> np.ndarray:
        return frame.view_projection


class DistancePass(FullscreenPass):
    """The distance view: gbuffer.normal's w (the G-buffer's own distance, bit for bit) as one channel.
    Nothing reads its slot but the present pass, so the pipeline runs it only for that view."""

    name = "gbuffer_distance"
    depends = ()
    fragment = "gbuffer_distance.frag"
    inputs = ("gbuffer.normal",)
    outputs = (Slot("gbuffer.depth", "r32f", "screen", "distance from the eye (m)", "distance"),)
