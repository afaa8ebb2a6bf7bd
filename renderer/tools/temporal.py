"""The image in motion: a light slides along a path in small steps, one sample per frame, and the indirect
light's flicker is measured against the direct light's (``python -m renderer.tools.bench --temporal``).

Every frame is averaged over 8x8-pixel blocks. For a smooth motion each block changes almost linearly,
so the second difference in time, x[t+1] - 2 x[t] + x[t-1], is noise: its RMS over the image mean is
the flicker. Also reported: the mean frame-to-frame change (RMS of x[t+1] - x[t] over the mean), the
largest jump of the image mean, the same second difference of the mean over the mean (the light's
own smooth change of brightness is no jump: the direct light's mean changes by ~1% a frame on the
box's path, its largest jump is 0.04%, as in issue 18's table), the frame times with the per-pass
breakdown, how many VPLs each frame re-splatted, and the k-d tree's queries per lit RSM texel (for
their nearest VPLs; a texel whose last answer still holds asks none, and an update with replacements
asks twice: up to 2). ``fresh`` draws a new VPL set every frame (a
request without history); ``coherent`` keeps a stream's persisting set (renderer/core/coherence.py).

A coherent row also gives the largest jump of its VPLs' total flux, which is the RSM's reflected flux
(conserved every frame): that much of the image mean's jump is the RSM's own sampling of the scene
(its texels see thin geometry or miss it as the light slides), whichever VPLs carry the flux. In
Sibenik a 256² RSM's total kinks by up to 0.5% a frame, a 1024² RSM's by 0.1%. The direct light's
own mean kinks there by 0.7-0.8% with a shadow map of 512², 1024² or 4096² alike (measured along the
same path), so that kink is the image's, not the shadow map's sampling.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from renderer.metrics import box_filter
from renderer.request import parse_request

BLOCK = 8
STEP_FRACTION = 0.007  # the light moves 0.7% of the scene box's largest side per frame (4 mm in the box)


@dataclass(frozen=True)
class MotionFigures:
    flicker: float
    change: float  # mean frame-to-frame change
    largest_mean_jump: float  # max |m[t+1] - 2 m[t] + m[t-1]| / mean: a kink in the mean, not its slope

    def as_dict(self) -> dict[str, float]:
        return {"flicker": round(self.flicker, 5), "change": round(self.change, 5),
                "largest_mean_jump": round(self.largest_mean_jump, 5)}


def motion_figures(frames: list[np.ndarray]) -> MotionFigures:
    """Flicker, mean change and largest mean jump of a sequence of (H, W, 3) images (>= 3 frames)."""
    blocks = np.stack([box_filter(f, BLOCK).mean(axis=2) for f in frames])  # the channels averaged too
    mean = float(blocks.mean())
    if mean <= 0:
        return MotionFigures(0.0, 0.0, 0.0)
    second = blocks[2:] - 2 * blocks[1:-1] + blocks[:-2]
    first = blocks[1:] - blocks[:-1]
    means = blocks.mean(axis=(1, 2))
    return MotionFigures(float(np.sqrt(np.mean(second**2)) / mean),
                         float(np.mean(np.sqrt(np.mean(first**2, axis=(1, 2)))) / mean), largest_jump(means))


def largest_jump(series: Any) -> float:
    """max |s[t+1] - 2 s[t] + s[t-1]| over the series' mean (0 for fewer than 3 values or a mean <= 0)."""
    values = np.asarray(series, dtype=np.float64)
    mean = float(values.mean()) if len(values) else 0.0
    if len(values) < 3 or mean <= 0:
        return 0.0
    return float(np.max(np.abs(values[2:] - 2 * values[1:-1] + values[:-2])) / mean)


def light_path(renderer: Any, base: dict[str, Any], frames: int) -> list[dict[str, Any]]:
    """The scene's light slid along x by STEP_FRACTION of the scene box per frame (its aim point too)."""
    scene = renderer.scene_gpu(parse_request(base)).scene
    light = scene.default_light
    step = STEP_FRACTION * float(np.max(scene.bounds[1] - scene.bounds[0]))
    return [{"position": [light.position[0] + step * t, *light.position[1:]],
             "target": [light.target[0] + step * t, *light.target[1:]]} for t in range(frames)]


def reference_frames(frames: int) -> list[int]:
    """The frames of a path measured against the path tracer: every other one from the second."""
    return list(range(1, frames, 2)) or [0]


def run_path(renderer: Any, base: dict[str, Any], frames: int, coherent: bool,
             key: str = "temporal", reference_spp: int = 0) -> dict[str, Any]:
    """Render the path's indirect and direct views; the figures, frame times and pass breakdowns; with
    `reference_spp`, the indirect light's error against Mitsuba 3 at every other frame (1, 3, 5, ...):
    one frame's error moves by about 0.01 with its VPL set's luck, more than a persisting set's drift
    (Sibenik, 1024 VPLs: 0.599 against 0.579 at the middle frame, 0.6125 against 0.615 over five)."""
    indirect, direct, frame_ms, passes, resplatted, flux, asked = [], [], [], [], [], [], []
    history = f"{key}-{id(base)}" if coherent else None
    path = light_path(renderer, base, frames)
    for light in path:
        request = parse_request({**base, "light": light, "view": "indirect"})
        result = renderer.render(request, history=history)
        indirect.append(result.linear)
        frame_ms.append(result.timings.total_ms)
        passes.append(result.timings.passes)
        if coherent:
            vpls = renderer.coherent_vpls(history, request)
            resplatted.append(vpls.last.get("changed", 0))
            if vpls.last.get("texels"):  # an update (an adopting frame asks the tree for every texel)
                asked.append(vpls.last["asked"] / vpls.last["texels"])
            flux.append(float(vpls.records[:, 8:11].sum()) if vpls.records is not None else 0.0)
        direct.append(renderer.render(parse_request({**base, "light": light, "view": "direct"})).linear)
    steady = passes[2:] or passes  # the first frames compile shaders and fill the set
    breakdown = {name: round(float(np.median([p.get(name, 0.0) for p in steady])), 2) for name in steady[0]}
    errors = []
    if reference_spp:
        from renderer.metrics import relative_rmse
        from renderer.reference import cached_components

        for t in reference_frames(frames):
            request = parse_request({**base, "light": path[t], "reference_spp": reference_spp})
            errors.append(round(relative_rmse(indirect[t], cached_components(request)["indirect"], box=4), 4))
    return {
        "indirect": motion_figures(indirect).as_dict(), "direct": motion_figures(direct).as_dict(),
        "reference_error": errors, "reference_frames": reference_frames(frames) if reference_spp else [],
        "frame_ms": round(float(np.median(frame_ms[2:] or frame_ms)), 1), "passes": breakdown,
        "resplatted": resplatted, "images": indirect,
        "asked": round(float(np.median(asked[2:] or asked)), 4) if coherent and asked else None,
        "flux_jump": round(largest_jump(flux), 5) if coherent else None,
    }


def temporal_rows(renderer: Any, scenes: list[tuple[str, str]], vpl_counts: list[int], size: int,
                  frames: int, reference_spp: int = 0, fields: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """Both VPL sets along the path for each (name, request scene) and VPL count; `fields`: more
    request fields for every frame (e.g. rsm_size)."""
    rows = []
    for name, scene in scenes:
        for vpl_count in vpl_counts:
            base = {"scene": scene, "width": size, "height": size, "vpl_count": vpl_count, **(fields or {})}
            for coherent in (False, True):
                row = run_path(renderer, base, frames, coherent, reference_spp=reference_spp)
                row.pop("images")
                rows.append({"scene": name, "vpl_count": vpl_count, "size": size,
                             "vpls": "coherent" if coherent else "fresh", **row})
    return rows


def error_cell(errors: list[float]) -> str:
    if not errors:
        return "-"
    return f"{np.mean(errors):.3f} ({min(errors):.3f}-{max(errors):.3f})" if len(errors) > 1 else f"{errors[0]:.3f}"


def temporal_table(rows: list[dict[str, Any]], device: str, fields: dict[str, Any] | None = None) -> str:
    given = "".join(f", {name} {value}" for name, value in (fields or {}).items())
    lines = [f"Light sliding {STEP_FRACTION:.1%} of the scene box per frame, one sample per frame{given}, {device}",
             "", "| scene | VPLs | VPL set | indirect flicker | change | largest mean jump | RSM flux's jump "
             "| direct flicker | direct's largest mean jump | frame ms | re-splatted per frame "
             "| tree queries per lit texel | indirect error vs Mitsuba: mean (range) of frames 1, 3, 5, ... |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        splats = "all" if r["vpls"] == "fresh" else f"{np.median(r['resplatted'][2:] or r['resplatted']):.0f}"
        lines.append(f"| {r['scene']} | {r['vpl_count']} | {r['vpls']} | {r['indirect']['flicker']:.3f} | "
                     f"{r['indirect']['change']:.1%} | {r['indirect']['largest_mean_jump']:.2%} | "
                     f"{'-' if r.get('flux_jump') is None else format(r['flux_jump'], '.2%')} | "
                     f"{r['direct']['flicker']:.3f} | {r['direct']['largest_mean_jump']:.2%} | "
                     f"{r['frame_ms']:.0f} | {splats} | "
                     f"{'-' if r.get('asked') is None else format(r['asked'], '.2f')} | "
                     f"{error_cell(r['reference_error'])} |")
    return "\n".join(lines)
