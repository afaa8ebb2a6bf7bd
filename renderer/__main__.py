"""Command line: ``python -m renderer render REQUEST.json -o out.png`` (or ``-o out.npy``),
``python -m renderer compare IMAGE.npy REFERENCE.npy`` (the metrics of the API's compare) and
``python -m renderer sweep SWEEP.json -o DIR`` (renderer/tools/sweep.py).

``.png`` writes the display image (exposure, tone map, sRGB); ``.npy`` writes linear float32 (H, W, 3)
radiance with row 0 at the top, for comparison with a path tracer. A flag for every request field (made
from the field table) overrides it.
The per-pass time breakdown goes to stderr.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from renderer.layout import points_per_ism_of
from renderer.request import FIELDS, RequestError, describe_fields, load_request, parse_request
from renderer.tools.sweep import add_sweep_arguments, run_sweep_command

# Short spellings of the most used flags, besides each field's own (--vpl-count, --point-count).
SHORT_FLAGS = {"vpl_count": "--vpls", "point_count": "--points"}
KINDS = {"int": int, "float": float, "str": str}


def add_field_flags(render: argparse.ArgumentParser) -> None:
    """A flag for every request field, from its spec (type, choices, doc), so the CLI, the API and the
    README's table have one source (renderer/fields.py); --size sets width and height at once."""
    for name, spec in FIELDS.items():
        flags = [f"--{name.replace('_', '-')}", *([SHORT_FLAGS[name]] if name in SHORT_FLAGS else [])]
        unit = f", {spec.unit}" if spec.unit else ""
        text = spec.doc if spec.default is None else f"{spec.doc} (default: {spec.default}{unit})"  # None: doc says
        render.add_argument(*flags, dest=name, type=KINDS[spec.kind], choices=spec.choices,
                            metavar=None if spec.choices else name.upper(), help=text.replace("%", "%%"))
    render.add_argument("--size", type=int, help="width and height")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m renderer", description="ISM global illumination renderer")
    commands = parser.add_subparsers(dest="command", required=True)
    render = commands.add_parser("render", help="render one request to PNG or NPY")
    render.add_argument("request", nargs="?", help="request JSON file (default: all defaults, the Cornell box)")
    render.add_argument("-o", "--output", required=True,
                        help="output file: .png (display) or .npy (linear); its folder is made if missing")
    add_field_flags(render)
    render.add_argument("--timing", choices=("auto", "query", "finish"), default="auto",
                        help="per-pass times from GL timer queries or from glFinish around each pass (auto: "
                             "finish on llvmpipe, whose queries misattribute compute work)")
    commands.add_parser("fields", help="print the request fields, defaults and ranges (markdown)")
    compare = commands.add_parser("compare", help="the metrics of a linear .npy image against a reference .npy "
                                                  "(e.g. one rendered with --method reference): JSON on stdout")
    compare.add_argument("image", help="linear (H, W, 3) .npy, as render -o X.npy writes it")
    compare.add_argument("reference", help="linear (H, W, 3) .npy of the same size")
    compare.add_argument("--no-flip", action="store_true", help="leave out HDR-FLIP (about a second at 512x512)")
    add_sweep_arguments(commands.add_parser(
        "sweep", help="render every combination of a grid of request fields, here or on Dask (docs/sweep.md)"))
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "fields":
        print(describe_fields())
        return 0
    if args.command == "sweep":
        return run_sweep_command(args)
    if args.command == "compare":
        return compare_images(Path(args.image), Path(args.reference), not args.no_flip)
    output = Path(args.output)
    if output.suffix.lower() not in (".png", ".npy"):
        print(f"error: output must end in .png or .npy, not {output.name!r}", file=sys.stderr)
        return 2
    try:
        request = load_request(args.request) if args.request else parse_request({})
        overrides = {name: getattr(args, name) for name in FIELDS}
        if args.size is not None:
            overrides["width"] = overrides["height"] = args.size
        request = request.with_overrides(**overrides)
    except (RequestError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    problem = output_problem(output)  # before the render, not after it
    if problem:
        print(f"error: output {str(output)!r}: {problem}", file=sys.stderr)
        return 2

    if request.method == "reference":
        return render_reference(request, output)

    from renderer.core.gl import GLContextError
    from renderer.renderer import Renderer

    try:
        renderer = Renderer(timing=args.timing)
        result = renderer.render(request, read_linear=output.suffix.lower() == ".npy")
    except RequestError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except GLContextError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 3
    assert output.suffix.lower() != ".npy" or result.linear is not None
    if not write_image(output, result.linear if output.suffix.lower() == ".npy" else result.display):
        return 2
    print_timings(request, result, renderer.device)
    return 0


def output_problem(output: Path) -> str | None:
    """Why `output` cannot be written (its folder is made here, as the render would), or None."""
    if output.is_dir():
        return "is a folder"
    try:
        output.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"its folder cannot be made ({exc.strerror or exc})"
    if output.exists():
        return None if os.access(output, os.W_OK) else "is not writable"
    try:  # a file made and removed again: what a place that takes no files (/proc) refuses
        output.touch()
        output.unlink()
    except OSError as exc:
        return f"cannot be written ({exc.strerror or exc})"
    return None


def write_image(output: Path, image: np.ndarray) -> bool:
    """Write linear values (.npy) or display bytes (.png); False (said on stderr) if the write failed."""
    try:
        if output.suffix.lower() == ".npy":
            np.save(output, image.astype(np.float32))
        else:
            from PIL import Image

            Image.fromarray(image).save(output)
    except OSError as exc:
        print(f"error: output {str(output)!r}: {exc.strerror or exc}", file=sys.stderr)
        return False
    return True


def compare_images(image_path: Path, reference_path: Path, flip: bool) -> int:
    """``compare``: rel_rmse, rel_rmse4 (after the 4x box), mean_ratio and flip as JSON, as POST
    /api/compare gives them (null where a metric has no finite value: two black images are 0 / 0)."""
    import json

    from renderer.metrics import compare, finite_metrics

    images = []
    for path in (image_path, reference_path):
        try:
            array = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            print(f"error: {path}: not a readable .npy ({exc})", file=sys.stderr)
            return 2
        if array.ndim != 3 or array.shape[2] != 3 or not np.isfinite(array).all():
            print(f"error: {path}: must be a finite (H, W, 3) image, not {array.dtype} {array.shape}",
                  file=sys.stderr)
            return 2
        images.append(array.astype(np.float32))
    if images[0].shape != images[1].shape:
        print(f"error: the image is {images[0].shape[1]}x{images[0].shape[0]}, the reference "
              f"{images[1].shape[1]}x{images[1].shape[0]}: render both at one size", file=sys.stderr)
        return 2
    print(json.dumps(finite_metrics(compare(*images, with_flip=flip))))
    return 0


def render_reference(request, output: Path) -> int:  # type: ignore[no-untyped-def]
    """The reference method: Mitsuba 3 in this process (it holds no GL context), through the disk cache."""
    import time

    from renderer.display import radiance_display
    from renderer.reference import CACHE_DIR, ReferenceUnavailable, cached_components, find_cached

    start = time.perf_counter()
    try:
        found = find_cached(request)  # the cache's own lookup: its path, and the line below says which
        cached = found is not None
        image = (found or cached_components(request))[request.view]
    except (RequestError, ReferenceUnavailable) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    npy = output.suffix.lower() == ".npy"
    if not write_image(output, image if npy else radiance_display(image, request)):
        return 2
    print(f"{request.scene} {request.width}x{request.height}, reference ({request.reference_spp} spp), view "
          f"{request.view}: {time.perf_counter() - start:.1f} s "
          f"({'from the disk cache' if cached else f'path traced, now in the disk cache {CACHE_DIR}'})",
          file=sys.stderr)
    return 0


def print_timings(request, result, device: dict[str, str]) -> None:  # type: ignore[no-untyped-def]
    from renderer.methods import method

    ism = method(request.method).splats  # ism's ISMs of points; ir and rsm have none
    maps = (f", {request.point_count} points ({points_per_ism_of(request)} per ISM), ISM {request.ism_size}^2"
            if ism else "")
    print(f"{request.scene} {request.width}x{request.height}, method {request.method}, {request.vpl_count} VPLs"
          f"{maps}, view {request.view} on {device['renderer']}", file=sys.stderr)
    for name, ms in result.timings.passes.items():
        print(f"  {name:<12} {ms:8.2f} ms" if ms == ms else f"  {name:<12}      n/a", file=sys.stderr)
    print(f"  {'total':<12} {result.timings.total_ms:8.2f} ms (wall {result.frame_ms:.1f} ms, first frame "
          "includes shader compilation)", file=sys.stderr)


def run() -> int:
    """main(), with a reader that closed the pipe early (``python -m renderer fields | head``) ending
    the output quietly, as a Unix tool does, instead of with a traceback."""
    try:
        return main()
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit's flush
        return 0


if __name__ == "__main__":
    sys.exit(run())
