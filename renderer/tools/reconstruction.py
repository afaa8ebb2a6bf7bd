"""How far the interleaved, reduced-resolution gather is from gathering every VPL at every pixel
(``python -m renderer.tools.bench --reconstruction``): issue 19's measure of the reconstruction.

For each scene, size and VPL count, the indirect view at the defaults (interleaved groups, the
gather at 1 / indirect_scale, the blur and the upsampling) against the same request with
``interleave: 1, indirect_scale: 1`` (the same VPLs at every pixel), after 1 and 16 samples: the
relative RMSE between the two, and over 4 x 4 blocks |default - full| / mean, the 99.9th percentile
and the worst block. No reference is needed: both use the same VPLs, so their difference is the
reconstruction's alone.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from renderer.metrics import box_filter
from renderer.request import parse_request

BLOCK = 4


def compare(default: np.ndarray, full: np.ndarray) -> dict[str, float]:
    """The figures of `default` against `full` ((H, W, 3) linear radiance)."""
    a, b = default.astype(np.float64), full.astype(np.float64)
    mean = float(b.mean())
    blocks = np.abs(box_filter(a, BLOCK) - box_filter(b, BLOCK)).mean(axis=2) / mean
    return {"rmse": float(np.sqrt(np.mean((a - b) ** 2)) / mean),
            "p999_block": float(np.percentile(blocks, 99.9)), "worst_block": float(blocks.max())}


def reconstruction_rows(renderer: Any, scenes: list[tuple[str, str]], sizes: list[int], vpl_counts: list[int],
                        samples: tuple[int, ...] = (1, 16)) -> list[dict[str, Any]]:
    rows = []
    for name, scene in scenes:
        for size in sizes:
            for vpl_count in vpl_counts:
                for count in samples:
                    base = {"scene": scene, "width": size, "height": size, "vpl_count": vpl_count,
                            "samples": count, "view": "indirect"}
                    start = time.perf_counter()
                    default = renderer.render(parse_request(base)).linear
                    default_ms = (time.perf_counter() - start) * 1000 / count
                    start = time.perf_counter()
                    full = renderer.render(parse_request({**base, "interleave": 1, "indirect_scale": 1})).linear
                    full_ms = (time.perf_counter() - start) * 1000 / count
                    rows.append({"scene": name, "size": size, "vpl_count": vpl_count, "samples": count,
                                 **compare(default, full), "default_ms": default_ms, "full_ms": full_ms})
    return rows


def reconstruction_table(rows: list[dict[str, Any]], device: str) -> str:
    lines = [f"The defaults' indirect view against the full gather (interleave 1, indirect_scale 1), {device}", "",
             "| scene | size | VPLs | samples | relative RMSE | 99.9th pct 4x4 block | worst block "
             "| ms per sample (default, full) |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['size']} | {r['vpl_count']} | {r['samples']} | {r['rmse']:.3f} | "
                     f"{r['p999_block']:.2f} | {r['worst_block']:.2f} | {r['default_ms']:.0f}, {r['full_ms']:.0f} |")
    return "\n".join(lines)
