"""How far the interleaved, reduced-resolution gather is from gathering every VPL at every pixel
(``python -m renderer.tools.bench --reconstruction``): issue 19's measure of the reconstruction.

For each scene, size and VPL count, the indirect view at the defaults (interleaved groups, the
gather at 1 / indirect_scale, the blur and the upsampling) against the same request with
``interleave: 1, indirect_scale: 1`` (the same VPLs at every pixel), after 1 and 16 samples: the
relative RMSE between the two, and over 4 x 4 blocks |default - full| / mean, the 99.9th percentile
and the worst block. No reference is needed: both use the same VPLs, so their difference is the
reconstruction's alone.

That difference is a bias (the smoothing of the upsampling and the blur, which accumulation keeps)
plus noise (both images' sampling, which it averages away). With two sample counts n1 < n2 (e.g.
``--reconstruction-samples 16 --reconstruction-samples 64``) the table also gives the bias floor:
if the squared difference is b^2 + v / n, b^2 = (n2 d2^2 - n1 d1^2) / (n2 - n1). Stratified samples
converge faster than 1/n, which makes this an underestimate, and the difference at n2 an overestimate:
the bias lies between the two.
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


def bias_floors(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per scene, size and VPL count with two sample counts above 1: the bias floor between the two
    largest, from their relative RMSEs (see the module docstring)."""
    groups: dict[tuple[str, int, int], dict[int, float]] = {}
    for r in rows:
        groups.setdefault((r["scene"], r["size"], r["vpl_count"]), {})[r["samples"]] = r["rmse"]
    floors = []
    for (scene, size, vpl_count), by_count in groups.items():
        counts = sorted(n for n in by_count if n > 1)
        if len(counts) < 2:
            continue
        n1, n2 = counts[-2], counts[-1]
        squared = (n2 * by_count[n2] ** 2 - n1 * by_count[n1] ** 2) / (n2 - n1)
        floors.append({"scene": scene, "size": size, "vpl_count": vpl_count, "samples": (n1, n2),
                       "bias_floor": float(np.sqrt(max(squared, 0.0))), "at_most": by_count[n2]})
    return floors


def bias_table(floors: list[dict[str, Any]]) -> str:
    if not floors:
        return ""
    lines = ["", "The reconstruction's bias (what accumulation keeps), between the two largest sample counts:", "",
             "| scene | size | VPLs | samples | bias floor, at least (1/n noise) | at most (RMSE at the larger) |",
             "|---|---|---|---|---|---|"]
    for f in floors:
        n1, n2 = f["samples"]
        lines.append(f"| {f['scene']} | {f['size']} | {f['vpl_count']} | {n1}, {n2} | {f['bias_floor']:.3f} | "
                     f"{f['at_most']:.3f} |")
    return "\n".join(lines)
