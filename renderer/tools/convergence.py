"""The convergence benchmark (``python -m renderer.tools.bench --convergence``): error against wall time.

For one scene and size it renders ``ism`` (samples 1, 2, 4, ... at each VPL count), ``ir`` and Mitsuba 3
(spp 4 ... 1024, the ``final`` image: direct + one bounce) and measures each image's relative RMSE
(full resolution and after a 4x box filter), HDR-FLIP and mean ratio against a high-spp Mitsuba
reference. The time-to-equal-error ratio says how much longer Mitsuba takes than ISM to reach an error,
for each of the three metrics: at ISM's own 1-sample error, and (RMSE after the box) at 0.08 and 0.05
(log-log interpolation along each curve; None where a curve does not reach that error). The box
filter forgives a path tracer's noise, so the full-resolution RMSE and FLIP are the stricter
comparisons. Writes JSON rows, a markdown table and a log-log PNG plot.

With a Dask client (``bench --convergence --workers N`` or ``--scheduler ADDR``) the high-spp reference
is split into ``--reference-chunks`` spp chunks with distinct seeds on the cluster's workers and averaged
(renderer/reference.py: equal in expectation to one run). The timed rows stay on this process's
renderer and Mitsuba: their wall times are the measurement, and rows run side by side on shared cores
would slow each other down.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from renderer.metrics import compare
from renderer.reference import cached_split, choose_variant, render_final
from renderer.request import parse_request

ISM_SAMPLES = (1, 2, 4, 8, 16, 32, 64)
IR_SAMPLES = (1, 2, 4, 8, 16)
MITSUBA_SPP = (4, 16, 64, 256, 1024)
ERROR_LEVELS = (0.08, 0.05)
METRICS = {"rel_rmse4": "rel RMSE 4x box", "rel_rmse": "rel RMSE", "flip": "HDR-FLIP"}


def _row(method: str, width: int, height: int, elapsed_ms: float, image: np.ndarray, reference: np.ndarray,
         **extra: Any) -> dict[str, Any]:
    metrics = compare(image, reference, with_flip=True)
    return {"method": method, "width": width, "height": height, "elapsed_ms": round(elapsed_ms, 1),
            **extra, **{k: round(v, 5) for k, v in metrics.items()}}


def measure_rasterised(renderer: Any, base: dict[str, Any], method: str, vpl_count: int, samples: tuple[int, ...],
                       reference: np.ndarray) -> list[dict[str, Any]]:
    rows = []
    request = parse_request({**base, "method": method, "vpl_count": vpl_count})
    renderer.render(request)  # warm: shaders, scene, point cloud, pipeline
    for count in samples:
        renderer.invalidate()  # every row from scratch, as a user's first frame of a view
        start = time.perf_counter()
        image = renderer.render(request.with_overrides(samples=count)).linear
        elapsed = (time.perf_counter() - start) * 1e3
        rows.append(_row(method, request.width, request.height, elapsed, image, reference, samples=count,
                         vpl_count=vpl_count))
        print(f"{method:<4} {vpl_count:>5} VPLs {count:>4} samples: {elapsed:9.1f} ms  rel RMSE4 "
              f"{rows[-1]['rel_rmse4']:.4f}", flush=True)
    return rows


def measure_mitsuba(base: dict[str, Any], spps: tuple[int, ...], reference: np.ndarray) -> list[dict[str, Any]]:
    render_final(parse_request({**base, "reference_spp": 1}))  # warm: the import, the variant, the scene load
    rows = []
    for spp in spps:
        request = parse_request({**base, "reference_spp": spp, "seed": 12345})  # not the reference's seed
        start = time.perf_counter()
        image = render_final(request)  # the scene's load and conversion included, as a user would wait
        elapsed = (time.perf_counter() - start) * 1e3
        rows.append(_row("mitsuba", request.width, request.height, elapsed, image, reference, spp=spp))
        print(f"mitsuba {spp:>5} spp: {elapsed:9.1f} ms  rel RMSE4 {rows[-1]['rel_rmse4']:.4f}", flush=True)
    return rows


def time_to_error(rows: list[dict[str, Any]], error: float, key: str = "rel_rmse4") -> float | None:
    """Milliseconds at which a curve reaches `error`, interpolated log-log; None if it never does."""
    points = sorted((r["elapsed_ms"], r[key]) for r in rows)
    if points and points[0][1] <= error:
        return points[0][0]
    for (t0, e0), (t1, e1) in zip(points, points[1:], strict=False):
        if e1 <= error < e0:
            f = (math.log(error) - math.log(e0)) / (math.log(e1) - math.log(e0))
            return math.exp(math.log(t0) + f * (math.log(t1) - math.log(t0)))
    return None


def ratios(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Mitsuba's time over ISM's to equal errors, per ISM curve (VPL count)."""
    mitsuba = [r for r in rows if r["method"] == "mitsuba"]
    out = []
    for vpl_count in sorted({r["vpl_count"] for r in rows if r["method"] == "ism"}):
        ism = [r for r in rows if r["method"] == "ism" and r["vpl_count"] == vpl_count]
        for key in METRICS:
            if not all(key in r for r in ism + mitsuba):
                continue  # rows of an earlier run without that metric
            one_sample = next(r[key] for r in ism if r["samples"] == 1)
            levels = [("ism 1-sample error", one_sample)]
            levels += [(f"{e:g}", e) for e in ERROR_LEVELS] if key == "rel_rmse4" else []
            for label, error in levels:
                t_ism, t_mitsuba = time_to_error(ism, error, key), time_to_error(mitsuba, error, key)
                out.append({"vpl_count": vpl_count, "metric": key, "error_level": label, "error": round(error, 4),
                            "ism_ms": round(t_ism, 1) if t_ism else None,
                            "mitsuba_ms": round(t_mitsuba, 1) if t_mitsuba else None,
                            "mitsuba_over_ism": round(t_mitsuba / t_ism, 2) if t_ism and t_mitsuba else None})
    return out


def markdown(rows: list[dict[str, Any]], speedups: list[dict[str, Any]], device: str, reference_spp: int) -> str:
    lines = [f"Device: {device}; Mitsuba variant {choose_variant()}; reference: Mitsuba {reference_spp} spp", "",
             "| method | VPLs | samples / spp | ms | rel RMSE | rel RMSE 4x box | HDR-FLIP | mean ratio |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        count = r.get("samples", r.get("spp"))
        flip = f"{r['flip']:.4f}" if "flip" in r else "-"
        lines.append(f"| {r['method']} | {r.get('vpl_count', '')} | {count} | {r['elapsed_ms']:.0f} | "
                     f"{r['rel_rmse']:.4f} | {r['rel_rmse4']:.4f} | {flip} | {r['mean_ratio']:.4f} |")
    lines += ["", "| ISM VPLs | metric | error level | error | ISM ms | Mitsuba ms | Mitsuba / ISM |",
              "|---|---|---|---|---|---|---|"]
    for s in speedups:
        lines.append(f"| {s['vpl_count']} | {METRICS[s['metric']]} | {s['error_level']} | {s['error']} | "
                     f"{s['ism_ms']} | {s['mitsuba_ms']} | {s['mitsuba_over_ism']} |")
    return "\n".join(lines)


def plot(rows: list[dict[str, Any]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(7, 5))
    curves: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        label = r["method"] + (f" {r['vpl_count']} VPLs" if "vpl_count" in r else "")
        curves.setdefault(label, []).append(r)
    for label, curve in curves.items():
        curve = sorted(curve, key=lambda r: r["elapsed_ms"])
        axis.plot([r["elapsed_ms"] for r in curve], [r["rel_rmse4"] for r in curve], marker="o", label=label)
    for level in ERROR_LEVELS:
        axis.axhline(level, color="grey", linewidth=0.6, linestyle=":")
    axis.set_xscale("log")
    axis.set_yscale("log")
    axis.set_xlabel("wall time, ms")
    axis.set_ylabel("relative RMSE after a 4x box filter")
    axis.grid(True, which="both", alpha=0.3)
    axis.legend(fontsize=8)
    axis.set_title(title, fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def run(renderer: Any, scene: str, size: int, vpl_counts: tuple[int, ...], reference_spp: int, out: Path,
        with_ir: bool = True, client: Any = None, reference_chunks: int = 1) -> dict[str, Any]:
    base = {"scene": scene, "width": size, "height": size, "point_count": 100_000}
    split = f", {reference_chunks} chunks" + (" on the cluster" if client is not None else "")
    print(f"reference: Mitsuba {reference_spp} spp at {size}x{size}{split if reference_chunks > 1 else ''} (cached on "
          "disk once rendered)", flush=True)
    start = time.perf_counter()
    # One chunk is cached_final's one run; more are averaged (on the client's workers when there is one).
    reference = cached_split(parse_request({**base, "reference_spp": reference_spp}), reference_chunks, client,
                             final_only=True)["final"]
    print(f"reference ready in {time.perf_counter() - start:.1f} s", flush=True)
    rows: list[dict[str, Any]] = []
    for vpl_count in vpl_counts:
        rows += measure_rasterised(renderer, base, "ism", vpl_count, ISM_SAMPLES, reference)
    if with_ir:
        rows += measure_rasterised(renderer, base, "ir", min(vpl_counts), IR_SAMPLES, reference)
    # A curve against its own reference's noise means little: Mitsuba's rows stop at a quarter of its spp.
    rows += measure_mitsuba(base, tuple(spp for spp in MITSUBA_SPP if 4 * spp <= reference_spp), reference)
    speedups = ratios(rows)
    device = renderer.device["renderer"]
    out.mkdir(parents=True, exist_ok=True)
    stem = f"convergence-{Path(scene).stem}-{size}"
    (out / f"{stem}.json").write_text(json.dumps({"device": device, "reference_spp": reference_spp, "rows": rows,
                                                  "ratios": speedups}, indent=1))
    table = markdown(rows, speedups, device, reference_spp)
    (out / f"{stem}.md").write_text(table + "\n")
    plot(rows, out / f"{stem}.png", f"{Path(scene).stem} {size}x{size}, {device}")
    print(table)
    return {"rows": rows, "ratios": speedups}
