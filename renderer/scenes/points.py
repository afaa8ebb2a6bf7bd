"""The scene's point cloud for the ISMs: points sampled on triangles in proportion to their area.

Step "point cloud" of the method: a cumulative area table and a binary search choose the triangle,
``s = sqrt(r1)`` gives uniform barycentrics ``(1 - s, s (1 - r2), s r2)``. Each point keeps its
triangle id and barycentrics, so points can follow moving geometry.

The cloud stays in random order (a contiguous run of it is a random subset: the ISMs' far points,
the bounce VPLs). Beside it, its Morton order: the points' indices sorted by the 3D Morton code of
their position, so the points near any place are runs of it (the ISMs' near points; see
shaders/ism_splat.comp). The order is of the points at rest: a moved object's points keep their
places in it, which only makes its runs less compact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from renderer.core.records import MORTON_CELLS
from renderer.scenes import Scene


@dataclass(frozen=True)
class PointCloud:
    """``positions`` (M, 3) float32 metres, ``triangle_ids`` (M,) int32, ``barycentrics`` (M, 3) float32,
    ``area_per_point`` the scene area each point stands for (m^2)."""

    positions: np.ndarray
    triangle_ids: np.ndarray
    barycentrics: np.ndarray
    area_per_point: float
    morton: np.ndarray  # (M, 2) uint32: (Morton code, point index), sorted by code
    morton_low: tuple[float, float, float]  # the corner of the Morton grid (the cloud's box)
    morton_scale: float  # Morton cells per metre (MORTON_CELLS along the box's longest side)

    @property
    def count(self) -> int:
        return int(self.positions.shape[0])


def sample_point_cloud(scene: Scene, count: int, seed: int) -> PointCloud:
    """Sample `count` points uniformly by area over the scene's triangles (seeded, reproducible)."""
    rng = np.random.default_rng(seed)
    areas = scene.triangle_areas
    cumulative = np.cumsum(areas)
    total = float(cumulative[-1])
    # searchsorted over the cumulative table is the binary search of the method.
    triangle_ids = np.searchsorted(cumulative, rng.random(count) * total, side="right")
    triangle_ids = np.minimum(triangle_ids, len(areas) - 1).astype(np.int32)
    r1, r2 = rng.random(count), rng.random(count)
    s = np.sqrt(r1)
    barycentrics = np.stack([1.0 - s, s * (1.0 - r2), s * r2], axis=1)
    corners = scene.positions[triangle_ids].astype(np.float64)
    positions = np.einsum("mk,mkc->mc", barycentrics, corners)
    low = positions.min(axis=0)
    scale = MORTON_CELLS / max(float((positions.max(axis=0) - low).max()), 1e-9)
    codes = morton_codes(positions, low, scale)
    order = np.argsort(codes, kind="stable")  # ties by index: the same cloud gives the same order
    return PointCloud(
        positions=positions.astype(np.float32),
        triangle_ids=triangle_ids,
        barycentrics=barycentrics.astype(np.float32),
        area_per_point=total / count,
        morton=np.stack([codes[order], order.astype(np.uint32)], axis=1).astype(np.uint32),
        morton_low=tuple(float(x) for x in low),
        morton_scale=scale,
    )


def _spread(v: np.ndarray) -> np.ndarray:
    """The 10 low bits of v moved to every third bit (bit i to bit 3i), as ism_splat.comp's spreadBits."""
    v = v.astype(np.uint32) & np.uint32(MORTON_CELLS)
    for shift, mask in ((16, 0x030000FF), (8, 0x0300F00F), (4, 0x030C30C3), (2, 0x09249249)):
        v = (v | (v << np.uint32(shift))) & np.uint32(mask)
    return v


def morton_codes(positions: np.ndarray, low: np.ndarray, scale: float) -> np.ndarray:
    """(M,) uint32 Morton codes of (M, 3) positions on the grid of corner `low`, `scale` cells per metre."""
    cells = np.clip((np.asarray(positions, np.float64) - low) * scale, 0, MORTON_CELLS).astype(np.uint32)
    return _spread(cells[:, 0]) | (_spread(cells[:, 1]) << np.uint32(1)) | (_spread(cells[:, 2]) << np.uint32(2))
