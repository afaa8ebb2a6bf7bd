"""Benchmark: the thesis' tables at 800x800, ms per frame against VPL count and against point count.

    python -m renderer.tools.bench                      # both sweeps, Cornell box and Sibenik (when present)
    python -m renderer.tools.bench --scene cornell_box --vpls 1024 --points 100000   # one row
    python -m renderer.tools.bench --json rows.json --out bench-out

Every row renders `--warmup` frames, then `--frames` timed frames; `frame_ms` is the median wall time
of a render call (all passes and the readback of the display image), `passes` the median per-pass
times (glFinish around each pass on llvmpipe, timer queries on a GPU; 0 for a pass that was skipped
because its inputs did not change).
``--motion`` says what changes from frame to frame: ``light`` (the light moves: every pass reruns, the
default), ``camera`` (an orbiting camera: the light passes are reused) or ``none`` (a still frame).
Writes a markdown table and a PNG plot beside the thesis' numbers.

    python -m renderer.tools.bench --convergence --size 256   # error against time: ism, ir, Mitsuba 3
    python -m renderer.tools.bench --convergence --workers 4  # its reference split over a local Dask cluster
    python -m renderer.tools.bench --passes --scene cornell_box --vpls 1024   # per-pass throughput vs ceilings
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from renderer.layout import indirect_scale_of, points_per_ism_of
from renderer.request import RequestError, parse_request
from renderer.scenes import SCENES_DIR

VPL_SWEEP = (16, 32, 64, 128, 256, 512, 1024, 2048, 4096)
POINT_SWEEP = (1_000, 10_000, 50_000, 100_000, 200_000)
SWEEP_POINT_VPLS = 128
DEFAULT_POINTS = 100_000

# Thesis, GeForce 9800 GT, 800x800, ISM 256^2, 100k points (ms per frame).
THESIS_VPLS = {
    "cornell_box": {16: 34.68, 32: 51.99, 64: 103.45, 128: 137.61},
    "sibenik": {16: 42.31, 32: 92.56, 64: 106.38, 128: 149.25},
}
THESIS_POINTS = {
    "cornell_box": {1_000: 96.15, 10_000: 116.28, 50_000: 128.21, 100_000: 134.53, 200_000: 198.68},
    "sibenik": {1_000: 121.95, 10_000: 128.76, 50_000: 104.53, 100_000: 113.21, 200_000: 136.99},
}
SCENE_FILES = {"sibenik": "sibenik/sibenik.obj", "sponza": "sponza/sponza.glb"}


@dataclass(frozen=True)
class Row:
    sweep: str
    scene: str
    vpl_count: int
    point_count: int


def bench_scene(name: str) -> str:
    """``--scene``: a bench name, or the renderer's name of its file (``sibenik/sibenik.obj``)."""
    return next((short for short, file in SCENE_FILES.items() if name == file), name)


def scene_argument(name: str) -> str | None:
    """A bench scene name as a request's scene (None when its file is absent)."""
    if name not in SCENE_FILES:
        return name
    path = SCENES_DIR / SCENE_FILES[name]
    return str(path) if path.is_file() else None


def plan_rows(args: argparse.Namespace) -> list[Row]:
    scenes = args.scene or ["cornell_box", "sibenik"]
    if args.vpls or args.points:
        vpls = args.vpls or [SWEEP_POINT_VPLS]
        points = args.points or [DEFAULT_POINTS]
        return [Row("single", s, v, p) for s in scenes for v in vpls for p in points]
    rows = [Row("vpls", s, v, DEFAULT_POINTS) for s in scenes for v in VPL_SWEEP]
    rows += [Row("points", s, SWEEP_POINT_VPLS, p) for s in scenes for p in POINT_SWEEP]
    return rows


def measure(renderer: Any, row: Row, args: argparse.Namespace) -> dict[str, Any] | None:
    scene = scene_argument(row.scene)
    if scene is None:
        print(f"skipping {row.scene}: {SCENE_FILES[row.scene]} not found under {SCENES_DIR}", file=sys.stderr)
        return None
    fields: dict[str, Any] = {"scene": scene, "width": args.width, "height": args.height,
                              "vpl_count": row.vpl_count, "point_count": row.point_count,
                              "ism_size": args.ism_size, "interleave": args.interleave,
                              "indirect_scale": args.indirect_scale}
    if args.points_per_ism is not None:
        fields["points_per_ism"] = min(args.points_per_ism, row.point_count)
    request = parse_request(fields)
    defaults = renderer.scene_defaults(request.scene)
    history = f"bench-{id(row)}" if args.motion == "light-coherent" else None
    for i in range(args.warmup):
        renderer.render(moved(request, defaults, args.motion, i), read_linear=False, history=history)
    walls, per_pass, ran = [], [], set()
    for i in range(args.frames):
        result = renderer.render(moved(request, defaults, args.motion, args.warmup + i), read_linear=False,
                                 history=history)
        walls.append(result.frame_ms)
        per_pass.append(result.timings.passes)
        ran.update(result.ran)
    names = [p.name for p in renderer.pipeline.passes if p.name in ran] + ["readback"]
    passes = {name: round(statistics.median(f.get(name, 0.0) for f in per_pass), 3) for name in names}
    return {
        "sweep": row.sweep, "scene": row.scene, "motion": args.motion, "width": request.width,
        "height": request.height,
        "vpl_count": row.vpl_count, "point_count": row.point_count,
        "points_per_ism": points_per_ism_of(request), "ism_size": request.ism_size,
        "interleave": renderer.last_frame.interleave, "indirect_scale": indirect_scale_of(request),
        "frame_ms": round(statistics.median(walls), 3),
        "passes": passes,
    }


def moved(request: Any, defaults: dict[str, Any], motion: str, frame: int) -> Any:
    """The request of frame `frame` under `motion`: the light or the camera nudged back and forth by
    a millimetre-scale step (enough to change every pass that depends on it, not the image's look)."""
    if motion == "none":
        return request
    step = 1e-3 * (1 if frame % 2 else -1)
    key = "light" if motion.startswith("light") else "camera"
    position = list(defaults[key]["position"])
    position[0] += step
    return parse_request({**request.to_dict(), key: {**dict(getattr(request, key)), "position": position}},
                         base_dir=request.base_dir)


def markdown_table(rows: list[dict[str, Any]], device: str) -> str:
    pass_names = list(dict.fromkeys(name for r in rows for name in r["passes"]))
    lines = [f"Device: {device}; host: {platform.machine()}, {platform.system()}", ""]
    # The thesis measured 800x800 on a GeForce 9800 GT; the passes' columns are ms too.
    head = ["scene", "motion", "VPLs", "points", "per ISM", "ISM", "k", "s", "frame ms", "thesis ms (800x800)",
            *(f"{name} ms" for name in pass_names)]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        thesis_table = THESIS_VPLS if r["sweep"] == "vpls" else THESIS_POINTS
        key = r["vpl_count"] if r["sweep"] == "vpls" else r["point_count"]
        thesis = thesis_table.get(r["scene"], {}).get(key) if r["sweep"] != "single" else None
        cells = [r["scene"], r.get("motion", "light"), r["vpl_count"], r["point_count"], r["points_per_ism"],
                 r["ism_size"], r["interleave"],
                 r["indirect_scale"], f"{r['frame_ms']:.1f}", f"{thesis:.1f}" if thesis else "",
                 *(f"{r['passes'].get(p, 0.0):.1f}" for p in pass_names)]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines)


def plot(rows: list[dict[str, Any]], path: Path, device: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for axis, sweep, key, thesis, label in (
        (axes[0], "vpls", "vpl_count", THESIS_VPLS, "VPLs"),
        (axes[1], "points", "point_count", THESIS_POINTS, "points (128 VPLs)"),
    ):
        for scene, marker in (("cornell_box", "o"), ("sibenik", "s")):
            mine = [r for r in rows if r["sweep"] == sweep and r["scene"] == scene]
            if mine:
                axis.scatter([r[key] for r in mine], [r["frame_ms"] for r in mine], marker=marker,
                             label=f"{scene}, this renderer")
            axis.scatter(list(thesis[scene]), list(thesis[scene].values()), marker=marker, facecolors="none",
                         edgecolors="grey", label=f"{scene}, thesis (9800 GT)")
        axis.set_xscale("log", base=2 if sweep == "vpls" else 10)
        axis.set_xlabel(label)
        axis.set_ylabel("ms per frame (800x800)")
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=8)
    figure.suptitle(f"ISM global illumination, {device}", fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m renderer.tools.bench", description=__doc__.split("\n")[0])
    parser.add_argument("--scene", action="append", choices=["cornell_box", "sibenik", "sponza"], type=bench_scene,
                        help="scene(s) to run (default: cornell_box and sibenik); the renderer's file names "
                             "(sibenik/sibenik.obj) name them too")
    parser.add_argument("--vpls", type=int, action="append", help="VPL count(s) for single rows")
    parser.add_argument("--points", type=int, action="append", help="point count(s) for single rows")
    parser.add_argument("--width", type=int, default=800)
    parser.add_argument("--height", type=int, default=800)
    parser.add_argument("--ism-size", type=int, default=64)
    parser.add_argument("--points-per-ism", type=int, help="default: the renderer's (min(points, 2048))")
    parser.add_argument("--interleave", type=int, default=None,
                        help="k (default: the renderer's, 8 from 1024 VPLs at 800x800 up)")
    parser.add_argument("--indirect-scale", type=int, default=None, choices=(1, 2),
                        help="gather indirect light at 1/s resolution (default: the renderer's, 2 from 512x512 up)")
    parser.add_argument("--motion", choices=("light", "light-coherent", "camera", "none"), default="light",
                        help="what changes every frame: light (all passes rerun, fresh VPLs: a request without "
                             "history), light-coherent (a stream's persisting VPLs), camera, none")
    parser.add_argument("--frames", type=int, default=5, help="timed frames per row (median)")
    parser.add_argument("--warmup", type=int, default=2, help="untimed frames per row")
    parser.add_argument("--convergence", action="store_true",
                        help="error against wall time for ism, ir and Mitsuba 3 (see renderer/tools/convergence.py)")
    parser.add_argument("--size", type=int, action="append", help="--convergence image size(s) (default 256)")
    parser.add_argument("--reference-spp", type=int, default=4096, help="--convergence reference spp")
    parser.add_argument("--no-ir", action="store_true", help="--convergence without the ir method")
    cluster = parser.add_mutually_exclusive_group()
    cluster.add_argument("--workers", type=int, default=0,
                         help="--convergence: split its reference over a local Dask cluster of N workers")
    cluster.add_argument("--scheduler", help="--convergence: split its reference over an existing Dask scheduler")
    parser.add_argument("--reference-chunks", type=int, default=None,
                        help="--convergence: the reference's spp chunks (default: 8 on a cluster, else 1: one run)")
    parser.add_argument("--temporal", action="store_true",
                        help="a light sliding along a path: flicker, frame-to-frame change, mean jumps and frame "
                             "times with fresh and with persisting VPLs (see renderer/tools/temporal.py)")
    parser.add_argument("--path-frames", type=int, default=10, help="--temporal frames along the path")
    parser.add_argument("--rsm-size", type=int, default=None,
                        help="--temporal: the RSM's size (default: the renderer's, 256); a larger RSM samples the "
                             "light's reflected flux finer and jumps less, for more CPU in the persisting set's update")
    parser.add_argument("--path-reference-spp", type=int, default=0,
                        help="--temporal: the error against Mitsuba 3 at this spp at frames 1, 3, 5, ... of the path "
                             "(their mean and range; 0: none)")
    parser.add_argument("--reconstruction", action="store_true",
                        help="the defaults' indirect view against the full gather after 1 and 16 samples "
                             "(see renderer/tools/reconstruction.py); --size sets the size(s), default 512 and 800")
    parser.add_argument("--reconstruction-samples", type=int, action="append", metavar="N",
                        help="--reconstruction sample count(s) instead of 1 and 16; two above 1 add the bias floor")
    parser.add_argument("--passes", action="store_true",
                        help="per-pass throughput in its own unit beside a measured ceiling "
                             "(renderer/tools/throughput.py)")
    parser.add_argument("--baseline", metavar="REV",
                        help="also measure every row on git commit REV (a temporary worktree), row by row in this "
                             "run, and print each ratio (renderer/tools/baseline.py)")
    parser.add_argument("--json", type=Path, help="write the rows as JSON here")
    parser.add_argument("--out", type=Path, default=Path("bench-out"), help="folder for the table and plot")
    return parser


def convergence(renderer: Any, args: argparse.Namespace) -> int:
    from renderer.tools.cluster import open_client
    from renderer.tools.convergence import run

    on_cluster = args.workers > 0 or args.scheduler is not None
    chunks = args.reference_chunks or (8 if on_cluster else 1)
    if args.workers < 0 or not 1 <= chunks <= 1024:
        print("error: --workers must be >= 0 and --reference-chunks 1 to 1024", file=sys.stderr)
        return 2
    with open_client(args.workers, args.scheduler) as client:
        for scene_name in args.scene or ["cornell_box"]:
            scene = scene_argument(scene_name)
            if scene is None:
                print(f"skipping {scene_name}: not found under {SCENES_DIR}", file=sys.stderr)
                continue
            for size in args.size or [256]:
                run(renderer, scene, size, tuple(args.vpls or (256, 1024)), args.reference_spp, args.out,
                    with_ir=not args.no_ir, client=client, reference_chunks=chunks)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.frames < 1 or args.warmup < 0:
        print("error: --frames must be >= 1 and --warmup >= 0", file=sys.stderr)
        return 2
    for count in args.reconstruction_samples or ():
        try:
            parse_request({"samples": count})
        except RequestError as exc:
            print(f"error: --reconstruction-samples: {exc}", file=sys.stderr)
            return 2
    if args.rsm_size is not None:  # checked before the GL context is made
        try:
            parse_request({"rsm_size": args.rsm_size})
        except RequestError as exc:
            print(f"error: --rsm-size: {exc}", file=sys.stderr)
            return 2
    from renderer.renderer import Renderer

    renderer = Renderer(timing="auto")
    if args.convergence:
        return convergence(renderer, args)
    device = renderer.device["renderer"]
    if args.temporal:
        from renderer.tools.temporal import temporal_rows, temporal_table

        names = args.scene or ["cornell_box", "sibenik"]
        scenes = [(name, scene) for name in names if (scene := scene_argument(name)) is not None]
        size = (args.size or [256])[0]
        fields = {"rsm_size": args.rsm_size} if args.rsm_size else {}
        temporal = temporal_rows(renderer, scenes, list(args.vpls or (256, 1024)), size, max(3, args.path_frames),
                                 reference_spp=args.path_reference_spp, fields=fields)
        print(temporal_table(temporal, device, fields))
        if args.json:
            args.json.write_text(json.dumps({"device": device, "temporal": temporal}, indent=1))
        return 0
    if args.reconstruction:
        from renderer.tools.reconstruction import bias_floors, bias_table, reconstruction_rows, reconstruction_table

        names = args.scene or ["cornell_box", "sibenik"]
        scenes = [(name, scene) for name in names if (scene := scene_argument(name)) is not None]
        found = reconstruction_rows(renderer, scenes, args.size or [512, 800], list(args.vpls or (256, 1024)),
                                    tuple(sorted(set(args.reconstruction_samples or (1, 16)))))
        floors = bias_floors(found)
        print(reconstruction_table(found, device) + bias_table(floors))
        if args.json:
            args.json.write_text(json.dumps({"device": device, "reconstruction": found, "bias": floors}, indent=1))
        return 0
    if args.baseline:
        from renderer.tools.baseline import worktree

        try:
            with worktree(args.baseline) as tree:
                return sweep(renderer, args, device, tree)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    return sweep(renderer, args, device)


def sweep(renderer: Any, args: argparse.Namespace, device: str, baseline_tree: Path | None = None) -> int:
    """The rows (each also on the --baseline tree first, when there is one), their table and plot."""
    from tqdm import tqdm

    baseline = None
    if baseline_tree is not None:
        from renderer.tools.baseline import BaselineBench

        baseline = BaselineBench(baseline_tree, args.baseline)
    rows: list[dict[str, Any]] = []
    pairs: list[tuple[dict[str, Any], dict[str, Any] | None]] = []
    progress = tqdm(plan_rows(args), unit="row", file=sys.stderr)
    for row in progress:
        progress.set_description(f"{row.scene} {row.vpl_count} VPLs {row.point_count} pts")
        theirs = baseline.measure(row, args) if baseline is not None else None
        try:
            measured = measure(renderer, row, args)
        except RequestError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        if measured is not None:
            rows.append(measured)
            pairs.append((measured, theirs))
            if args.passes:
                from renderer.tools.throughput import throughput_rows, throughput_table

                measured["throughput"] = throughput_rows(renderer, measured["passes"])
                progress.write(throughput_table(measured["throughput"], device, (
                    f"{row.scene} {args.width}x{args.height}, {row.vpl_count} VPLs, {row.point_count} points, "
                    f"motion {args.motion}")))
            progress.write(f"{row.scene:<12} {args.motion:<6} {row.vpl_count:>5} VPLs {row.point_count:>7} points: "
                           f"{measured['frame_ms']:8.1f} ms  " +
                           " ".join(f"{k} {v:.1f}" for k, v in measured["passes"].items()))
    if not rows:
        print("no rows measured", file=sys.stderr)
        return 1
    args.out.mkdir(parents=True, exist_ok=True)
    table = markdown_table(rows, device)
    (args.out / "bench.md").write_text(table + "\n")
    print(table)
    if any(r["sweep"] != "single" for r in rows):
        try:
            plot(rows, args.out / "bench.png", device)
            print(f"\nplot: {args.out / 'bench.png'}", file=sys.stderr)
        except ImportError:  # the offline GPU check carries no matplotlib (scripts/gpu_check_requirements.txt)
            print("\nno plot: matplotlib is not installed", file=sys.stderr)
    result: dict[str, Any] = {"device": device, "rows": rows}
    if baseline is not None:
        from renderer.tools.baseline import ratio_table

        ran = next((list(theirs["passes"]) for _, theirs in pairs if theirs is not None), [])
        note = "" if baseline.has_motion else (f"{args.baseline}'s bench has no --motion; its frames ran "
                                               f"{', '.join(name for name in ran if name != 'readback')}.")
        print("\n" + ratio_table(pairs, args.baseline, note, device))
        result["baseline"] = {"rev": args.baseline, "rows": [theirs for _, theirs in pairs]}
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
