"""Geometry-aware blur (method step "interleaved sampling"): a separable box of k + 1 centred taps
(the two ends, one VPL group, at half weight), horizontal then vertical, that holds every VPL group
once, over neighbours of similar depth and normal; from the fourth accumulated sample on, centred at
creases (symmetric_window). The VPLs' near parts are not blurred: they are
drawn at full resolution (``indirect.near``, renderer/passes/near_field.py) and composed after the
upsampling, or at k > 4 at the gathered pixels, and then the vertical pass adds them.

Reads ``indirect.interleaved``, ``indirect.near`` and ``gbuffer.normal``; writes
``indirect.irradiance`` (W/m^2, the VPLs' far parts) at the indirect resolution (screen /
indirect_scale). With k = 1 it passes the gathered irradiance through.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import moderngl

from renderer.core.gl import bind_textures, set_uniforms
from renderer.core.pipeline import Gpu, Layout, RenderPass, Resources, Slot
from renderer.passes.indirect import sub_image_size
from renderer.passes.near_field import near_full_resolution

if TYPE_CHECKING:
    from renderer.core.frame import Frame

DEPTH_TOLERANCE = 0.05  # relative depth difference of neighbours that are averaged
NORMAL_TOLERANCE = 0.9  # minimum cosine between their normals
SYMMETRIC_FROM = 4  # the first accumulated sample whose window stays centred at creases (symmetric_window)


def symmetric_window(sample: int) -> bool:
    """Whether accumulated sample `sample` leaves out the neighbours whose mirror twin is across a crease.

    Beside a crease (the depth goes on, the normal turns by over 60 degrees: CREASE_COSINE in blur.frag) a
    pixel's same-surface neighbours lie on one side, so the window's centroid moves off the pixel along
    the gradient, which is steepest there: after 16 samples the Cornell box's ceiling came out up to
    19% bright in the rows before the back wall, 66% of the image's squared error in 1% of its pixels.
    Leaving out the twins of what the crease cuts off keeps the centroid on the pixel, but leaves VPL
    groups out, which is noise: with twins for every left-out neighbour (silhouettes and curved
    surfaces too) one sample at 512x512 went from 0.052 to 0.093 relative RMSE against the full gather,
    means of 2 and 4 samples (from sample 1 on) from 0.040 to 0.048, and Sibenik's 16 samples (from
    sample 4 on) from 0.153 to 0.176. So only creases (Sibenik 0.157), and only from sample
    SYMMETRIC_FROM on, when the samples' rotating groups give every pixel every group: a frame on its
    own and a mean of up to four samples are as before; 16 samples in the box 0.032 -> 0.021. As with
    sample_r_min (renderer/core/frame.py): what a lone frame needs against what a mean converges to.
    """
    return sample >= SYMMETRIC_FROM


class BlurPass(RenderPass):
    name = "blur"
    depends = ("gather", "seed")  # seed: the accumulated sample moves the gathered pixel (gather_offset)
    inputs = ("indirect.interleaved", "indirect.near", "gbuffer.normal")
    outputs = (Slot("indirect.irradiance", "rgba32f", "indirect",
                    "one-bounce irradiance E1 of the VPLs' far parts, W/m^2"),)

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.programs = [gpu.shaders.program("fullscreen.vert", "blur.frag", {"BLUR_VERTICAL": v}) for v in (0, 1)]
        self.vaos = [gpu.ctx.vertex_array(program, []) for program in self.programs]
        self.horizontal = gpu.ctx.texture(layout.size_of("indirect"), 4, dtype="f4")  # between the two passes
        self.framebuffers = [gpu.ctx.framebuffer([self.horizontal]),
                             gpu.ctx.framebuffer([resources.texture("indirect.irradiance")])]
        self.layout = layout

    def execute(self, frame: Frame, resources: Resources) -> None:
        self.ctx.disable(moderngl.DEPTH_TEST)
        k = frame.interleave
        sources = [resources.texture("indirect.interleaved"), self.horizontal]
        for program, vao, framebuffer, source in zip(self.programs, self.vaos, self.framebuffers, sources,
                                                     strict=True):
            framebuffer.use()
            bind_textures(program, {"blurSource": source, "gbufferNormal": resources.texture("gbuffer.normal"),
                                    "indirectNear": resources.texture("indirect.near")})
            set_uniforms(
                program, uInterleave=k, uInterleaveShift=k.bit_length() - 1,
                uSubSize=sub_image_size(self.layout, k), uScale=self.layout.indirect_scale,
                uGatherOffset=frame.gather_offset,
                uSize=self.layout.size_of("indirect"), uDepthTolerance=DEPTH_TOLERANCE,
                uNormalTolerance=NORMAL_TOLERANCE, uNearFull=int(near_full_resolution(frame)),
                uSymmetric=int(symmetric_window(frame.sample)),
            )
            vao.render(moderngl.TRIANGLES, vertices=3)

    def release(self) -> None:
        for framebuffer, vao in zip(self.framebuffers, self.vaos, strict=True):
            framebuffer.release()
            vao.release()
        self.horizontal.release()
