"""ISM splatting (method step "imperfect shadow maps"): the point cloud into every VPL's paraboloid
depth map, all VPLs in one compute dispatch.

Reads ``points.position``, ``points.normal`` (each point is splatted as a disk facing its normal), the
cloud's Morton order (each VPL's near points; a first dispatch finds each VPL's place in it) and
``vpl.lights``; writes ``ism.words``, the atlas as 32-bit words (float bits of depth / scene
diagonal, ISM_EMPTY_WORD = none) filled with atomicMin. Tile i of the atlas, at
(i mod tiles_per_row, i div tiles_per_row) * ism_size, is VPL i's ISM. With a stream's persisting VPL
set whose tiles the atlas holds, only the tiles of the VPLs that changed are splatted (and, after
this pass, pulled and pushed): the set's ``splatted`` says which (None: all).

Then the scene's largest triangles (the request's ``ism_triangles``, from ``scene.vertices``) go into
the same tiles exactly, a ray-triangle test per texel (shaders/ism_triangles.comp): a wall that only
a few of an ISM's points stand for leaks light through the gaps the pull-push fills from behind it.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import TYPE_CHECKING

import moderngl
import numpy as np

from renderer.core.gl import set_uniforms
from renderer.core.gl_calls import fill_buffer
from renderer.core.pipeline import Gpu, Layout, RenderPass, Resources, Slot
from renderer.core.records import ISM_EMPTY_WORD, ISM_SPLAT_LOCAL_SIZE, VPL_TEXELS
from renderer.core.sampling import splat_seed

if TYPE_CHECKING:
    from renderer.core.frame import Frame

MAX_GROUPS_X = 65535
# Texel radii a splat may reach (each disk covers at most (2h + 1)^2 texels; pull-push fills what is
# left). Far points, which stand for large areas, stay small; near points, a few, may cover more:
# a VPL a metre from a wall needs the wall closed over most of its hemisphere. Measured on the sunlit
# Sibenik (the leak through its shell, against Mitsuba): near radius 4 left +16%, 8 +10%, 12 +5% but
# Sponza's sun then came out 10% dark.
FAR_SPLAT_RADIUS = 2
NEAR_SPLAT_RADIUS = 8
NEAR_LEVELS = 4  # Morton runs of 4^l stride around each VPL (shaders/ism_splat.comp)
# The largest triangles drawn exactly into every ISM (shaders/ism_triangles.comp): the request's
# ism_triangles at most, each of at least this share of the area an ISM point stands for (smaller
# ones are covered by their points as well as the method covers anything).
LARGE_TRIANGLE_SHARE = 1 / 16
VPL_TEXELS_UNIT, TRIANGLES_UNIT = 0, 1  # the splat's texture units (its shaders sample nothing else)
PLANE_EPSILON = 1e-4  # of the scene diagonal: a VPL this close to a triangle's plane is not occluded by it
# Fewer large triangles than this: the triangle splat's invocations lie VPL by VPL along x (see
# splat_triangles); a work group's worth, so a group never holds fewer triangles than lanes.
VPLS_ALONG_X_BELOW = ISM_SPLAT_LOCAL_SIZE
# Invocations per dispatch at most (points, or large triangles, times VPLs): between the dispatches of a
# larger splat a stop request is honoured. The bounds allow 2e8 point splats, about 25 s on llvmpipe in
# one dispatch; 1e7 is about a second of it (Sibenik's 512x512 frame splats 5e5).
SPLAT_BATCH = 10_000_000


def large_triangle_limits(frame: Frame, layout: Layout) -> tuple[int, float]:
    """(most, min_area) of the large triangles drawn exactly: the request's ism_triangles at most, each
    of at least LARGE_TRIANGLE_SHARE of the area an ISM point stands for."""
    points = frame.scene_gpu.points
    assert points is not None
    return layout.ism_triangles, LARGE_TRIANGLE_SHARE * points.area_per_point * points.count / layout.points_per_ism


def ism_has_points(frame: Frame, layout: Layout) -> bool:
    """Whether the ISMs get any points: not when every point lies on a large triangle (the Cornell box),
    whose ISMs are then exact, with holes only where nothing is."""
    return frame.scene_gpu.ism_points(*large_triangle_limits(frame, layout))[0] is not None


def dispatch_grid(invocations: int, local_size: int) -> tuple[int, int]:
    """Work groups as (x, y) so that x stays under the GL minimum maximum of 65535."""
    groups = -(-invocations // local_size)
    groups_x = min(groups, MAX_GROUPS_X)
    return groups_x, -(-groups // groups_x)


class IsmSplatPass(RenderPass):
    name = "ism_splat"
    depends = ("seed",)
    kept = True
    inputs = ("points.position", "points.normal", "vpl.lights", "scene.vertices")
    # The words are emptied here before each splat (fill_buffer: on the device, under a millisecond for
    # 16 MB on llvmpipe, where the pull-push resetting each word it read cost it about 12%).
    outputs = (Slot("ism.words", "ssbo", "atlas_words", "ISM atlas depth bits, atomicMin target"),)

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        # TILE_LIST given either way: an undefined name in #if is an error in GLSL (NVIDIA's compiler says so).
        self.shader, self.list_shader = (gpu.shaders.compute("ism_splat.comp", {
            "FAR_SPLAT_RADIUS": FAR_SPLAT_RADIUS, "NEAR_SPLAT_RADIUS": NEAR_SPLAT_RADIUS,
            "NEAR_LEVELS": NEAR_LEVELS, "TILE_LIST": listed, "STAGE_RANK": 0}) for listed in (0, 1))
        self.rank_shader = gpu.shaders.compute("ism_splat.comp", {"TILE_LIST": 0, "STAGE_RANK": 1})
        # (listed, VPLs along x) -> the program; see splat_triangles.
        self.triangle_shaders = {(listed, along_x): gpu.shaders.compute(
            "ism_triangles.comp", {"TILE_LIST": int(listed), "VPLS_ALONG_X": int(along_x)})
            for listed in (False, True) for along_x in (False, True)}
        self.ranks = gpu.ctx.buffer(reserve=4 * layout.total_vpls)
        self.tile_list = gpu.ctx.buffer(reserve=4 * layout.total_vpls)
        # vpl.lights as texels (records.py): llvmpipe loads a storage buffer lane by lane.
        self.vpl_texels = gpu.ctx.texture((VPL_TEXELS, layout.total_vpls), 4, dtype="f4")
        self.vpl_texels.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.layout = layout
        self.atlas_owner: tuple[int, object] | None = None  # whose VPLs' tiles the atlas holds

    def tiles_to_splat(self, frame: Frame) -> list[int] | None:
        """The tiles this frame must splat: None for all, or a persisting set's changed VPLs when the
        atlas already holds that set's tiles of the same point cloud."""
        history = frame.vpl_history
        owner = None if history is None else (id(history), frame.scene_input_versions()["scene.points"])
        held, self.atlas_owner = self.atlas_owner, owner
        if history is None:
            return None
        pending = history.take_pending()
        return pending if held == owner else None

    def restored(self) -> None:
        self.atlas_owner = None  # a first sample's tiles: a fresh set's, not a persisting one's

    def execute(self, frame: Frame, resources: Resources) -> None:
        layout = self.layout
        tiles = self.tiles_to_splat(frame)
        if frame.vpl_history is not None:
            frame.vpl_history.splatted = tiles  # what the pull-push redoes
        if tiles == []:
            return
        self.vpl_texels.write(resources.buffer("vpl.lights"))
        self.vpl_texels.use(VPL_TEXELS_UNIT)
        words = resources.buffer("ism.words")
        fill_buffer(words, ISM_EMPTY_WORD)  # all of it: the pull-push reads only the tiles splatted now
        words.bind_to_storage_buffer(2)
        if tiles is not None:
            self.tile_list.write(np.array(tiles, dtype=np.uint32).tobytes())
            self.tile_list.bind_to_storage_buffer(3)
        vpls = layout.total_vpls if tiles is None else len(tiles)
        large = large_triangle_limits(frame, layout)
        self.splat_points(frame, resources, large, vpls, listed=tiles is not None)
        self.splat_triangles(frame, large, vpls, listed=tiles is not None)

    def splat_points(self, frame: Frame, resources: Resources, large: tuple[int, float], vpls: int,
                     listed: bool) -> None:
        """The cloud's points that are not on a large triangle (shaders/ism_splat.comp): those triangles
        go in exactly, so every ISM point goes to the rest of the scene."""
        layout, points = self.layout, frame.scene_gpu.points
        assert points is not None
        index, morton, count = frame.scene_gpu.ism_points(*large)
        if index is None or morton is None:
            return  # every point is on a large triangle (the Cornell box)
        resources.buffer("points.position").bind_to_storage_buffer(0)
        resources.buffer("points.normal").bind_to_storage_buffer(4)
        morton.bind_to_storage_buffer(5)
        index.bind_to_storage_buffer(7)
        # The request's share of the points are near ones, NEAR_LEVELS runs of `near` each; each far
        # point stands for the area of the points it is picked among over the far count, a near one for
        # its stride's points.
        per_ism = min(layout.points_per_ism, count)
        near = int(per_ism * layout.ism_near) // NEAR_LEVELS
        far_area = points.area_per_point * count / (per_ism - near * NEAR_LEVELS)
        shader = self.list_shader if listed else self.shader
        set_uniforms(
            shader, **frame.ism_uniforms(), uTotalVpls=layout.total_vpls, uPointCount=count,
            uPointsPerIsm=per_ism, uNearPoints=near,
            uFarRadius=math.sqrt(far_area / math.pi), uNearRadius=math.sqrt(points.area_per_point / math.pi),
            uMortonLow=points.morton_low, uMortonScale=points.morton_scale,
            uSeed=splat_seed(frame.seed, frame.sample), vplTexels=VPL_TEXELS_UNIT,
        )
        self.ranks.bind_to_storage_buffer(6)
        set_uniforms(self.rank_shader, uTotalVpls=layout.total_vpls, uPointCount=count, vplTexels=VPL_TEXELS_UNIT,
                     uMortonLow=points.morton_low, uMortonScale=points.morton_scale)
        self.rank_shader.run(-(-layout.total_vpls // ISM_SPLAT_LOCAL_SIZE))
        self.ctx.memory_barrier()
        # x: the VPL's points, y: the VPL (total_vpls <= 12288, under the 65535 groups GL guarantees).
        for first, rows in self.batches(vpls, per_ism):
            set_uniforms(shader, uFirstRow=first)
            shader.run(-(-per_ism // ISM_SPLAT_LOCAL_SIZE), rows)
        self.ctx.memory_barrier()

    def batches(self, vpls: int, per_vpl: int) -> Iterator[tuple[int, int]]:
        """(first row, rows) of the dispatches that splat `vpls` rows of `per_vpl` invocations, at most
        SPLAT_BATCH a dispatch; between them the stop request is asked (RenderPass.check_stop)."""
        rows = max(1, SPLAT_BATCH // max(per_vpl, 1))
        for first in range(0, vpls, rows):
            if first:
                self.check_stop(self.ctx, f"after {first} of {vpls} VPLs")
            yield first, min(rows, vpls - first)

    def splat_triangles(self, frame: Frame, large: tuple[int, float], vpls: int, listed: bool) -> None:
        """The scene's largest triangles into the same tiles, exactly (shaders/ism_triangles.comp)."""
        scene_gpu = frame.scene_gpu
        triangles, count = scene_gpu.large_triangles(*large)
        if triangles is None:
            return
        # Few triangles: the VPLs along x, so a SIMD row's lanes share a triangle (the box's 30 at
        # 800x800 with 1024 VPLs: this pass 69.5 -> 59.0 ms on llvmpipe, alternated; with Sibenik's
        # 2048 triangles that way round it went 563 -> 682 ms). The words are the same either way.
        vpls_along_x = count < VPLS_ALONG_X_BELOW
        shader = self.triangle_shaders[(listed, vpls_along_x)]
        triangles.use(TRIANGLES_UNIT)
        set_uniforms(shader, **frame.ism_uniforms(), uTotalVpls=self.layout.total_vpls, uTriangleCount=count,
                     uVplRows=vpls, vplTexels=VPL_TEXELS_UNIT, largeTriangles=TRIANGLES_UNIT,
                     uPlaneEpsilon=PLANE_EPSILON * scene_gpu.scene.diagonal)
        for first, rows in self.batches(vpls, count):
            set_uniforms(shader, uFirstRow=first)
            if vpls_along_x:
                shader.run(-(-rows // ISM_SPLAT_LOCAL_SIZE), count)
            else:
                shader.run(-(-count // ISM_SPLAT_LOCAL_SIZE), rows)
        self.ctx.memory_barrier()

    def release(self) -> None:
        self.tile_list.release()
        self.ranks.release()
        self.vpl_texels.release()
