"""The near field of every VPL (method step "deferred indirect shading", shaders/gather.glsl).

Close to a VPL its light changes faster than the blur's window is wide (the bright spots along a
crease or at the foot of a block); an interleaved gather puts such a VPL into one pixel of each
window and the blur spreads it into a block. So the part of each VPL's light within R_i of it,
nearWeight(r) E_i (1 within R_i / 2, falling smoothly to 0 at R_i), is gathered at every pixel, and
only the rest, (1 - nearWeight) E_i, interleaved. R_i is the request's ``near_field`` in blur windows
(k x indirect_scale full-resolution pixels) at the VPL's distance from the eye. Default 3: the built-in
box at 256x256, k = 4, 16 samples, is 0.066 relative RMSE from the full gather with 0, 0.029 with 2,
0.024 with 3; at 512x512 with 256 VPLs 0.038 with 2 and 0.032 with 3 (one sample: p99.9 block 0.59 and
0.36), Sibenik 0.186 and 0.153, for 1-3 ms more at 512x512 and 3-13 ms more at 800x800 with 1024 VPLs
(of 160-280 ms) on llvmpipe. Without interleaving (k = 1) there is no near field. Stream previews (a
drag's frames) take none: it cost 2-4 ms of a 40-90 ms preview.

The bins pass lists the VPLs by screen tile (``near.bins``: each tile's VPLs whose sphere can meet the
tile's full-resolution pixels, in VPL order, so the sums below come out the same in every run); the
near-field pass draws a square over each tile that lists any (most list none) and walks the tile's list
at every full-resolution pixel into ``indirect.near``, which the composition adds after the far parts'
upsampling. So the near parts, the light that changes fastest, are neither interleaved, blurred nor
upsampled. Drawn at the gathered pixels and upsampled with the far parts, as they were, they left the
spots along a crease in 2 x 2 blocks: the built-in box at 512x512, 256 VPLs, 16 samples, was 0.046
relative RMSE from the full gather, now 0.038 (Sibenik 0.207, now 0.186), for 3-5 ms more at 512x512 on
llvmpipe. At k > 4 (FULL_RESOLUTION_MAX_INTERLEAVE) they are still drawn at the gathered pixels, and the
blur adds them: there R_i is 32 pixels wide at near_field 2 (48 at 3) and every pixel cost twice the
time for little gain. (Drawing a square per VPL instead cost more on llvmpipe, its rasteriser's cost per
fragment, and walking the lists inside the deinterleaved gather more still: there a shader's lanes lie k
pixels apart, in different tiles.)
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import moderngl

from renderer.core.gl import set_uniforms
from renderer.core.pipeline import Gpu, Layout, RenderPass, Resources, Slot
from renderer.layout import NEAR_TILE, NEAR_TILE_CAPACITY
from renderer.methods import method
from renderer.passes.base import FullscreenPass

if TYPE_CHECKING:
    from renderer.core.frame import Frame

GROUP = 64  # local size of near_bins.comp and near_bounds.comp
# Up to this k the near field is drawn at every full-resolution pixel; beyond it, at the gathered pixels
# (added by the blur and upsampled with the far parts). At k = 8 (from 800x800 and 1024 VPLs up) and
# near_field 2, R_i is 32 pixels: drawn at every pixel the near field took 40 ms of Sibenik's 800x800
# frame and 20 ms of the box's, at the gathered pixels 12-19 and 8-12 ms, for errors against the full
# gather of 0.195 and 0.048 instead of 0.201 and 0.050 (16 samples).
FULL_RESOLUTION_MAX_INTERLEAVE = 4


def near_full_resolution(frame: Frame) -> bool:
    """Whether the near field is drawn at every full-resolution pixel (else at the gathered ones)."""
    return frame.interleave <= FULL_RESOLUTION_MAX_INTERLEAVE or frame.layout.indirect_scale == 1


def near_defines() -> dict[str, object]:
    assert NEAR_TILE & (NEAR_TILE - 1) == 0, "a power of two: the gather finds its tile by a shift"
    return {"NEAR_TILE": NEAR_TILE, "NEAR_TILE_SHIFT": NEAR_TILE.bit_length() - 1,
            "NEAR_TILE_CAPACITY": NEAR_TILE_CAPACITY}


def near_pixels(frame: Frame) -> float:
    """R_i in full-resolution pixels (0: the frame has no near field)."""
    return frame.near_field * frame.interleave * frame.layout.indirect_scale if frame.interleave > 1 else 0.0


def near_uniforms(frame: Frame) -> dict[str, Any]:
    """The uniforms of near.glsl, stated once for the bins, the gather and the near field."""
    layout = frame.layout
    return {"uEye": tuple(float(v) for v in frame.eye), "uNearPixels": near_pixels(frame),
            "uPixelAngle": 2.0 * math.tan(math.radians(frame.camera.fov_y) / 2.0) / layout.height,
            "uTiles": layout.near_tiles}


class NearBinsPass(RenderPass):
    name = "near_bins"
    depends = ("gather",)  # the interleave factor
    inputs = ("vpl.all", "gbuffer.position")
    outputs = (Slot("near.bins", "ssbo", "near_bins",
                    "each screen tile's count of VPLs whose near field can reach it, then their indices"),)

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.layout = layout
        self.shader = gpu.shaders.compute("near_bins.comp", near_defines())
        self.bounds_shader = gpu.shaders.compute("near_bounds.comp", near_defines())
        self.sort_shader = gpu.shaders.compute("near_sort.comp", near_defines())
        columns, rows = layout.near_tiles
        self.bounds = gpu.ctx.buffer(reserve=columns * rows * 32)  # per tile: min, max (vec4 each)

    def execute(self, frame: Frame, resources: Resources) -> None:
        columns, rows = self.layout.near_tiles
        bins = resources.buffer("near.bins")
        bins.clear(size=columns * rows * 4)  # the counts
        if near_pixels(frame) <= 0.0:
            return
        self.bounds.bind_to_storage_buffer(2)
        resources.texture("gbuffer.position").use(0)
        set_uniforms(self.bounds_shader, gbufferPosition=0, uScale=self.layout.indirect_scale, uTiles=(columns, rows))
        self.bounds_shader.run(-(-columns * rows // GROUP))
        self.ctx.memory_barrier()
        resources.buffer("vpl.all").bind_to_storage_buffer(0)
        bins.bind_to_storage_buffer(1)
        set_uniforms(self.shader, **near_uniforms(frame), uTotalVpls=self.layout.total_vpls,
                     uViewProjection=frame.view_projection,
                     uScreenSize=(float(self.layout.width), float(self.layout.height)),
                     uScale=self.layout.indirect_scale)
        self.shader.run(-(-self.layout.total_vpls // GROUP))
        self.ctx.memory_barrier()
        set_uniforms(self.sort_shader, uTiles=(columns, rows))  # the lists in VPL order: the same bits every run
        self.sort_shader.run(-(-columns * rows // GROUP))
        self.ctx.memory_barrier()

    def release(self) -> None:
        self.bounds.release()


class GatherPass(FullscreenPass):
    """A full-screen pass that evaluates VPLs at the G-buffer's pixels through gather.glsl (the
    interleaved gather and the near field): its inputs, defines and samplers, stated once."""

    def __init__(self, visibility: str | None) -> None:
        """`visibility`: the slot of the per-VPL paraboloid depth maps (``ism.filled``, ``ir.depth``), or
        None for no indirect visibility."""
        self.visibility = visibility
        self.inputs = ("gbuffer.position", "gbuffer.normal", "vpl.texels", "near.bins") + (
            (visibility,) if visibility else ())

    def defines(self, layout: Layout) -> dict[str, object]:
        if self.visibility is None:
            return {"VISIBILITY": False, **near_defines()}
        return {"VISIBILITY": True, **method(layout.method).depth_test_defines(), **near_defines()}

    def textures(self, frame: Frame, resources: Resources) -> dict[str, moderngl.Texture]:
        textures = {"gbufferPosition": resources.texture("gbuffer.position"),
                    "gbufferNormal": resources.texture("gbuffer.normal"),
                    "vplTexels": resources.texture("vpl.texels")}
        if self.visibility is not None:
            textures["ismFilled"] = resources.texture(self.visibility)  # one lookup for ISMs and exact maps
        return textures


class NearFieldPass(GatherPass):
    name = "near_field"
    depends = ("gather", "seed")
    vertex = "near_tiles.vert"  # a square per bin that lists VPLs, not the whole screen
    fragment = "near_field.frag"
    outputs = (Slot("indirect.near", "rgba32f", "screen",
                    "the VPLs' near parts at every pixel (W/m^2), added after the upsampling; at k > 4 at "
                    "the gathered pixels (the lower left of the texture), added by the blur"),)

    def target(self, frame: Frame) -> tuple[int, int]:
        """The pixels the near field is drawn at: the screen's, or the gathered ones."""
        return (self.layout.width, self.layout.height) if near_full_resolution(frame) else self.layout.indirect_size

    def uniforms(self, frame: Frame) -> dict[str, Any]:
        full = near_full_resolution(frame)
        scale = self.layout.indirect_scale
        return {**frame.ism_uniforms(), **near_uniforms(frame), "uRMin2": frame.r_min**2,
                "uJitter": frame.visibility_jitter, "uNearFull": int(full), "uScale": scale,
                "uGatherOffset": frame.gather_offset, "uTilePixels": NEAR_TILE * (scale if full else 1),
                "uTargetSize": tuple(float(v) for v in self.target(frame))}

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        if gpu.ctx.info["GL_MAX_VERTEX_SHADER_STORAGE_BLOCKS"] < 1:
            raise RuntimeError("the near field reads its bins in a vertex shader: this GL has no vertex "
                               "shader storage blocks")
        super().setup(gpu, layout, resources)

    def execute(self, frame: Frame, resources: Resources) -> None:
        self.framebuffer.clear(0.0, 0.0, 0.0, 0.0)  # the bins that list no VPL are not drawn
        if near_pixels(frame) > 0.0:
            super().execute(frame, resources)

    def draw(self, frame: Frame, resources: Resources) -> None:
        resources.buffer("near.bins").bind_to_storage_buffer(1)
        columns, rows = self.layout.near_tiles
        self.framebuffer.viewport = (0, 0, *self.target(frame))
        self.vao.render(moderngl.TRIANGLES, vertices=6 * columns * rows)
        self.framebuffer.viewport = (0, 0, *self.framebuffer.size)
