"""The scene's draws in chunks: each material range split into runs of at most CHUNK_TRIANGLES
consecutive triangles with their box, so a camera draw skips the chunks outside its frustum and draws
the others nearest first, ordered by how far each box reaches from the eye.

Why: in the big scenes the camera's G-buffer was most of a camera-only frame, and most of it shading
fragments that a nearer surface later covered (Sibenik's overdraw in material order) or geometry out
of sight. Drawn near to far, the depth test rejects the hidden fragments before they are shaded (early
depth test: the opaque variant never discards). Only the order of the draws changes, and the culled
triangles lie wholly outside the view: the image is the same up to ties of equal depth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Small boxes cull and order well; the draws stay few (Sibenik: 294 chunks, about 240 drawn). Measured at
# 512x512 on llvmpipe, the G-buffer of Sibenik / Sponza: 44 / 50 ms in material order, 36 / 42 ms with
# chunks of 2048 triangles, 30-31 / 33-35 ms with 256 or 512.
CHUNK_TRIANGLES = 256


@dataclass(frozen=True)
class Chunk:
    material: int
    first: int  # triangle index
    count: int


class DrawChunks:
    """The chunks of a scene's triangles (T, 3, 3) as drawn, with their boxes."""

    def __init__(self, positions: np.ndarray, ranges: list[tuple[int, int, int]], cutout: list[bool]) -> None:
        chunks = [Chunk(material, start, min(CHUNK_TRIANGLES, first + count - start))
                  for material, first, count in ranges for start in range(first, first + count, CHUNK_TRIANGLES)]
        self.chunks = chunks
        self.cutout = np.array([cutout[c.material] for c in chunks], dtype=bool)
        self.set_positions(positions)

    def set_positions(self, positions: np.ndarray) -> None:
        """The chunks' boxes from the triangles as drawn (objects moved)."""
        if not self.chunks:
            self.low = self.high = np.zeros((0, 3))
            return
        starts = np.array([c.first for c in self.chunks])
        low = positions.min(axis=1).astype(np.float64)
        high = positions.max(axis=1).astype(np.float64)
        self.low, self.high = np.minimum.reduceat(low, starts), np.maximum.reduceat(high, starts)

    def ordered(self, view_projection: np.ndarray, nearest_first: bool = True) -> list[Chunk]:
        """The chunks that can be in view of `view_projection` ((4, 4), row-major, clip = M @ [p, 1]):
        the opaque ones, then the cut-out ones, each nearest first (or in material order), with
        chunks that follow each other in the buffer merged into one draw (a draw call costs about 40 us
        on llvmpipe: hundreds per pass were a tenth of a light-drag preview).

        Nearest first means by the depth of the box's farthest corner along the view: a chunk that
        reaches far (a stretch of floor or wall from the eye into the distance) comes after the ones
        that end near, which hide most of it. Ordered by each box's nearest point, such a chunk came
        first and was shaded where nearer chunks drawn later covered it: fragments shaded per covered
        pixel after the early depth test, 512x512, three views each, Sibenik 1.49-1.75 -> 1.22-1.29,
        Sponza 2.19-2.64 -> 1.41-1.65; the G-buffer at 800x800, frames alternating in one process,
        Sibenik 55.1 -> 50.5 ms and Sponza 55.7 -> 53.3 ms (at 512x512 Sibenik 30.6 -> 26.1)."""
        if not self.chunks:
            return []
        corners = np.stack([np.where(np.array([(i >> axis) & 1 for axis in range(3)], dtype=bool),
                                     self.high, self.low) for i in range(8)], axis=1)  # (C, 8, 3)
        clip = np.concatenate([corners, np.ones((*corners.shape[:2], 1))], axis=2) @ view_projection.T
        x, y, z, w = np.moveaxis(clip, 2, 0)
        outside = ((x < -w).all(1) | (x > w).all(1) | (y < -w).all(1) | (y > w).all(1) | (z < -w).all(1)
                   | (z > w).all(1))
        if nearest_first:
            # The view's depth: w for a perspective view (the distance along its axis), z for an
            # orthographic one (w = 1 everywhere); either grows away from the eye.
            orthographic = not np.any(view_projection[3, :3])
            reach = (z if orthographic else w).max(axis=1)
            order = np.lexsort((reach, self.cutout))
        else:
            order = np.lexsort((np.arange(len(self.chunks)), self.cutout))
        runs: list[Chunk] = []
        for i in order:
            if outside[i]:
                continue
            chunk = self.chunks[i]
            last = runs[-1] if runs else None
            if last is not None and last.material == chunk.material and last.first + last.count == chunk.first:
                runs[-1] = Chunk(chunk.material, last.first, last.count + chunk.count)
            else:
                runs.append(chunk)
        return runs
