"""Pull-push hole filling (method step "pull-push") inside each ISM tile.

Reads ``ism.words``; writes ``ism.raw`` (level-0 depths, holes = -1: the atlas before filling) and
``ism.filled`` (after pull-push). 2 log2(ism_size) dispatches, each invocation a 2x2 block. (One work
group per tile with the pyramid in shared memory was tried: 2.5x slower on llvmpipe, whose barriers
switch coroutines.) The pyramid has log2(ism_size) coarser levels; every level keeps the
tile grid, so no depth crosses from one VPL's ISM into another's.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import moderngl

from renderer.core.gl import set_uniforms
from renderer.core.pipeline import Gpu, Layout, RenderPass, Resources, Slot
from renderer.core.records import PULLPUSH_LOCAL_SIZE

if TYPE_CHECKING:
    from renderer.core.frame import Frame


def _groups(size: tuple[int, int]) -> tuple[int, int]:
    return -(-size[0] // PULLPUSH_LOCAL_SIZE), -(-size[1] // PULLPUSH_LOCAL_SIZE)


class PullPushPass(RenderPass):
    name = "pullpush"
    inputs = ("ism.words",)
    outputs = (
        Slot("ism.raw", "r32f", "atlas", "ISM depths as splatted (depth / scene diagonal, holes -1)", "ism_depth"),
        Slot("ism.filled", "r32f", "atlas", "ISM depths after pull-push", "ism_depth"),
    )

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.first_pull = gpu.shaders.compute("pullpush.comp", {"STAGE_PULL": 1, "FROM_WORDS": 1})
        self.pull = gpu.shaders.compute("pullpush.comp", {"STAGE_PULL": 1, "FROM_WORDS": 0})
        self.push = gpu.shaders.compute("pullpush.comp", {"STAGE_PULL": 0, "FROM_WORDS": 0})
        self.layout = layout
        width, height = layout.atlas_size
        self.levels: list[moderngl.Texture] = []  # pyramid levels 1 .. log2(ism_size)
        tile = layout.ism_size // 2
        while tile >= 1:
            width, height = width // 2, height // 2
            self.levels.append(gpu.ctx.texture((width, height), 1, dtype="f4"))
            tile //= 2

    def execute(self, frame: Frame, resources: Resources) -> None:
        raw, filled = resources.texture("ism.raw"), resources.texture("ism.filled")
        # Pull, first level: resolve the splat words into ism.raw (resetting them) and average 2x2.
        resources.buffer("ism.words").bind_to_storage_buffer(0)
        raw.bind_to_image(0, read=False, write=True)
        self.levels[0].bind_to_image(1, read=False, write=True)
        set_uniforms(self.first_pull, uAtlasWidth=self.layout.atlas_size[0])
        self.first_pull.run(*_groups(self.levels[0].size))
        self.ctx.memory_barrier()
        # Pull: each coarser level averages the valid texels of its 2x2 blocks.
        for finer, coarse in zip(self.levels, self.levels[1:], strict=False):
            finer.bind_to_image(0, read=True, write=False)
            coarse.bind_to_image(1, read=False, write=True)
            self.pull.run(*_groups(coarse.size))
            self.ctx.memory_barrier()
        # Push: from the coarsest level down, holes take the filled coarser level's bilinear value.
        chain = [raw, *self.levels]
        for level in range(len(self.levels) - 1, -1, -1):
            fine, coarse = chain[level], chain[level + 1]
            target = filled if level == 0 else fine
            fine.bind_to_image(0, read=True, write=False)
            coarse.bind_to_image(1, read=True, write=False)
            target.bind_to_image(2, read=False, write=True)
            set_uniforms(self.push, uCoarseTile=self.layout.ism_size >> (level + 1))
            self.push.run(*_groups(coarse.size))
            self.ctx.memory_barrier()

    def release(self) -> None:
        for texture in self.levels:
            texture.release()
