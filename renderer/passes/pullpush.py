"""Pull-push hole filling (method step "pull-push") inside each ISM tile.

Reads ``ism.words``; writes ``ism.raw`` (level-0 depths, holes = -1: the atlas before filling) and
``ism.filled`` (after pull-push). 2 log2(ism_size) dispatches, each invocation a 2x2 block. (One work
group per tile with the pyramid in shared memory was tried: 2.5x slower on llvmpipe, whose barriers
switch coroutines.) The pyramid has log2(ism_size) coarser levels; every level keeps the
tile grid, so no depth crosses from one VPL's ISM into another's. When the splat made only some tiles
(a stream's persisting VPLs keep theirs), only those are pulled and pushed: one dispatch per level
over (tile texels, listed tiles), the same arithmetic per texel, so each tile comes out bit-identical.

ISMs without points (every point of the scene lies on a large triangle that ism_splat draws exactly:
the Cornell box) have holes only where nothing is, which the depth test takes as unoccluded, so the
pyramid is skipped: the words are copied into ``ism.filled`` as they are (their bits are the depths,
an empty word -1.0's) and ``ism.raw`` is a copy of that, both on the device; a persisting set's few
tiles are resolved by one dispatch instead. The box at 800x800 with 1024 VPLs: 43 ms of pull-push on
llvmpipe, then 26-47 ms for a resolve that stored both images and reset each word, now see
docs/bench-llvmpipe.md.

The words are only read here: the splat empties them before it splats, so this pass could rerun.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import moderngl
import numpy as np

from renderer.core.gl import set_uniforms
from renderer.core.gl_calls import copy_texture
from renderer.core.pipeline import Gpu, Layout, RenderPass, Resources, Slot
from renderer.core.records import PULLPUSH_LOCAL_SIZE
from renderer.passes.ism_splat import ism_has_points

if TYPE_CHECKING:
    from renderer.core.frame import Frame


STAGES = ((1, 1), (1, 0), (0, 0))  # (STAGE_PULL, FROM_WORDS): the first pull, the pulls, the pushes


def _groups(size: tuple[int, int]) -> tuple[int, int]:
    return -(-size[0] // PULLPUSH_LOCAL_SIZE), -(-size[1] // PULLPUSH_LOCAL_SIZE)


class PullPushPass(RenderPass):
    name = "pullpush"
    kept = True
    inputs = ("ism.words",)
    outputs = (
        Slot("ism.raw", "r32f", "atlas", "ISM depths as splatted (depth / scene diagonal, holes -1)", "ism_depth"),
        Slot("ism.filled", "r32f", "atlas", "ISM depths after pull-push", "ism_depth"),
    )

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.variants = {listed: tuple(gpu.shaders.compute("pullpush.comp", {
            "STAGE_PULL": pull, "FROM_WORDS": words, "RESOLVE_ONLY": 0, "TILE_LIST": int(listed)})
            for pull, words in STAGES) for listed in (False, True)}
        # The words resolved alone, for exact ISMs: only for listed tiles (with every tile splatted they
        # are copied).
        self.resolve = gpu.shaders.compute("pullpush.comp", {"STAGE_PULL": 1, "FROM_WORDS": 1, "RESOLVE_ONLY": 1,
                                                             "TILE_LIST": 1})
        self.tile_list = gpu.ctx.buffer(reserve=4 * layout.total_vpls)
        self.layout = layout
        width, height = layout.atlas_size
        self.levels: list[moderngl.Texture] = []  # pyramid levels 1 .. log2(ism_size)
        tile = layout.ism_size // 2
        while tile >= 1:
            width, height = width // 2, height // 2
            self.levels.append(gpu.ctx.texture((width, height), 1, dtype="f4"))
            tile //= 2

    def execute(self, frame: Frame, resources: Resources) -> None:
        tiles = frame.vpl_history.splatted if frame.vpl_history is not None else None
        if tiles == []:
            return
        first_pull, pull, push = self.variants[tiles is not None]
        if tiles is not None:
            self.tile_list.write(np.array(tiles, dtype=np.uint32).tobytes())
            self.tile_list.bind_to_storage_buffer(3)

        def run(shader: moderngl.ComputeShader, level_size: tuple[int, int], coarse_tile: int) -> None:
            if tiles is None:
                shader.run(*_groups(level_size))
            else:
                set_uniforms(shader, uTilesPerRow=self.layout.tiles_per_row, uListTile=coarse_tile)
                shader.run(*_groups((coarse_tile, coarse_tile)), len(tiles))
            self.ctx.memory_barrier()

        raw, filled = resources.texture("ism.raw"), resources.texture("ism.filled")
        resources.buffer("ism.words").bind_to_storage_buffer(0)
        if not ism_has_points(frame, self.layout):  # exact ISMs: nothing to fill (see the docstring)
            if tiles is None:
                # The words' bits are the atlas' floats (an empty word is -1.0's): a copy on the device.
                filled.write(resources.buffer("ism.words"), alignment=4)
            else:  # the other tiles' words are empty, their atlas tiles kept
                filled.bind_to_image(1, read=False, write=True)
                set_uniforms(self.resolve, uAtlasWidth=self.layout.atlas_size[0])
                run(self.resolve, self.levels[0].size, self.layout.ism_size // 2)
            copy_texture(filled, raw)  # the whole atlas: every tile's raw stays its filled one
            return
        # Pull, first level: resolve the splat words into ism.raw and average 2x2.
        raw.bind_to_image(0, read=False, write=True)
        self.levels[0].bind_to_image(1, read=False, write=True)
        set_uniforms(first_pull, uAtlasWidth=self.layout.atlas_size[0])
        run(first_pull, self.levels[0].size, self.layout.ism_size // 2)
        # Pull: each coarser level averages the valid texels of its 2x2 blocks.
        for level, (finer, coarse) in enumerate(zip(self.levels, self.levels[1:], strict=False)):
            finer.bind_to_image(0, read=True, write=False)
            coarse.bind_to_image(1, read=False, write=True)
            run(pull, coarse.size, self.layout.ism_size >> (level + 2))
        # Push: from the coarsest level down, holes take the filled coarser level's bilinear value.
        chain = [raw, *self.levels]
        for level in range(len(self.levels) - 1, -1, -1):
            fine, coarse = chain[level], chain[level + 1]
            target = filled if level == 0 else fine
            fine.bind_to_image(0, read=True, write=False)
            coarse.bind_to_image(1, read=True, write=False)
            target.bind_to_image(2, read=False, write=True)
            set_uniforms(push, uCoarseTile=self.layout.ism_size >> (level + 1))
            run(push, coarse.size, self.layout.ism_size >> (level + 1))

    def release(self) -> None:
        self.tile_list.release()
        for texture in self.levels:
            texture.release()
