"""The scene's point cloud for the ISMs: points sampled on triangles in proportion to their area.

Step "point cloud" of the method: a cumulative area table and a binary search choose the triangle,
``s = sqrt(r1)`` gives uniform barycentrics ``(1 - s, s (1 - r2), s r2)``. Each point keeps its
triangle id and barycentrics, so points can follow moving geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from renderer.scenes import Scene


@dataclass(frozen=True)
class PointCloud:
    """``positions`` (M, 3) float32 metres, ``triangle_ids`` (M,) int32, ``barycentrics`` (M, 3) float32,
    ``area_per_point`` the scene area each point stands for (m^2)."""

    positions: np.ndarray
    triangle_ids: np.ndarray
    barycentrics: np.ndarray
    area_per_point: float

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
    return PointCloud(
        positions=positions.astype(np.float32),
        triangle_ids=triangle_ids,
        barycentrics=barycentrics.astype(np.float32),
        area_per_point=total / count,
    )
