"""Parameter sweeps: every combination of a grid of request fields, rendered in this process or on Dask.

    python -m renderer sweep SWEEP.json -o DIR [--workers [N|auto]] [--scheduler tcp://HOST:8786]
        [--npy] [--reference-spp N] [--reference-chunks K] [--reference-cache DIR|none]

SWEEP.json is ``{"base": {request fields}, "grid": {field: [values], ...}, "reference": {...}}``. A grid
key is a request field (``vpl_count``), or a dotted field of ``camera``, ``light`` or an object
(``light.intensity``, ``objects.tall_box.translate``). Every case is parsed by the request parser of the
CLI and the API before anything renders; the first bad one is refused naming its grid key and value.
``reference`` (optional: ``spp``, ``chunks``, ``seed``) asks for the metrics against Mitsuba 3: one
split reference (renderer/reference.py) per distinct scene, size, camera, lights, objects and bounces,
shared by the cases that need it. DIR receives one PNG (and with ``--npy`` one linear .npy) per case,
named after its index and grid values, ``results.csv`` and ``results.json`` (one row per case, in
case order whatever the schedule), ``rows.jsonl`` and ``references/`` (the run: renderer/tools/sweep_run.py).
See docs/sweep.md.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import re
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from renderer.errors import RequestError, quote
from renderer.fields import Spec, check_value
from renderer.request import RenderRequest, parse_request

MAX_CASES = 10_000
SWEEP_KEYS = ("base", "grid", "reference")
NESTED = ("camera", "light")  # request fields that are objects of fields
DEFAULT_CHUNKS = 4  # fixed, not the worker count: a serial and a cluster run then get the same reference
REFERENCE_FIELDS = {
    "spp": Spec("int", 256, "samples per pixel of the reference", 1, 65536),
    "chunks": Spec("int", DEFAULT_CHUNKS, "spp chunks with distinct seeds, averaged (renderer/reference.py)", 1,
                   1024),
    "seed": Spec("int", 0, "seed of the reference (every case's reference uses it, whatever the case's seed)", 0,
                 2**31 - 1),
}
TIMING_COLUMNS = ("frame_ms", "total_ms")


@dataclass(frozen=True)
class Case:
    index: int
    name: str
    values: tuple[tuple[str, Any], ...]  # the grid's (key, value) of this case, in grid order
    request: RenderRequest


@dataclass(frozen=True)
class Reference:
    spp: int
    chunks: int
    seed: int


@dataclass(frozen=True)
class Sweep:
    cases: tuple[Case, ...]
    grid_keys: tuple[str, ...]
    reference: Reference | None
    source: dict[str, Any]  # the sweep file's data, for the results


# -- the file -----------------------------------------------------------------------------------------
def _set_field(data: dict[str, Any], key: str, value: Any) -> None:
    """Put a grid value into request data: ``vpl_count``, or a dotted field merged into its object."""
    parts = key.split(".")
    if len(parts) == 1:
        data[key] = value
        return
    if parts[0] == "objects" and len(parts) >= 3:  # object names may hold dots
        parts = ["objects", ".".join(parts[1:-1]), parts[-1]]
    if parts[0] not in (*NESTED, "objects") or len(parts) != (3 if parts[0] == "objects" else 2):
        raise RequestError(f"grid.{key}", "a dotted key is camera.FIELD, light.FIELD or objects.NAME.FIELD")
    node = data
    for part in parts[:-1]:
        child = node.get(part)
        if child is None:
            child = {}
        elif not isinstance(child, Mapping):
            raise RequestError(f"grid.{key}", f"{part} is not an object in base")
        node[part] = child = dict(child)
        node = child
    node[parts[-1]] = value


def _grid(data: Any) -> dict[str, list[Any]]:
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise RequestError("grid", "must be an object: {field: [values], ...}")
    grid: dict[str, list[Any]] = {}
    for key, values in data.items():
        if not isinstance(values, list) or not values:
            raise RequestError(f"grid.{key}", "must be a non-empty list of values")
        grid[key] = values
    for key in grid:
        for other in grid:
            if other != key and other.startswith(key + "."):
                raise RequestError(f"grid.{other}", f"overlaps grid.{key}: give one of the two")
    count = math.prod(len(v) for v in grid.values())
    if count > MAX_CASES:
        raise RequestError("grid", f"{count} combinations, over the {MAX_CASES} cases a sweep may have")
    return grid


def _reference(data: Any, override: Mapping[str, Any]) -> Reference | None:
    if data is None and not override.get("spp"):
        return None
    if data is not None and not isinstance(data, Mapping):
        raise RequestError("reference", "must be an object: {spp, chunks, seed}")
    merged = {**(data or {}), **{k: v for k, v in override.items() if v is not None}}
    for key in merged:
        if key not in REFERENCE_FIELDS:
            raise RequestError(f"reference.{key}", f"unknown field (known: {', '.join(REFERENCE_FIELDS)})")
    values = {key: check_value(f"reference.{key}", merged.get(key, spec.default), spec)
              for key, spec in REFERENCE_FIELDS.items()}
    return Reference(**values)


def _slug(value: Any) -> str:
    if isinstance(value, str) and "." in value:
        value = Path(value).stem  # a scene file: its stem
    text = "_".join(str(v) for v in value) if isinstance(value, list) else (
        json.dumps(value, sort_keys=True) if isinstance(value, dict) else str(value))
    return re.sub(r"[^A-Za-z0-9.+-]+", "_", text).strip("_")[:40] or "_"


def case_name(index: int, width: int, values: tuple[tuple[str, Any], ...]) -> str:
    """``0003-vpl_count=32-light.intensity=2_2_2``: the case's index, then its grid values (readable, stable)."""
    parts = [f"{index:0{width}d}"] + [f"{key.removeprefix('objects.')}={_slug(value)}" for key, value in values]
    return "-".join(parts)[:160]


def _where(error: RequestError, values: tuple[tuple[str, Any], ...], positions: tuple[int, ...],
           base: Mapping[str, Any]) -> str:
    """The sweep-file place of a bad request field: its grid key and value index, or base's field."""
    for (key, _), position in zip(values, positions, strict=True):
        if error.field == key or error.field.startswith((key + ".", key + "[")) or key.startswith(error.field + "."):
            return f"grid.{key}[{position}]"
    top = re.split(r"[.\[]", error.field)[0]
    return f"base.{error.field}" if top in base else error.field


def parse_sweep(data: Any, base_dir: str | Path | None = None,
                reference: Mapping[str, Any] | None = None) -> Sweep:
    """Validate a sweep (its JSON data) into its cases; `reference` overrides the file's ``reference``.

    Raises
    ------
    RequestError
        Naming the sweep key (``grid.vpl_count[2]``, ``base.width``, ``reference.spp``) and the case.
    """
    if not isinstance(data, Mapping):
        raise RequestError("sweep", "must be a JSON object: {base, grid, reference}")
    for key in data:
        if key not in SWEEP_KEYS:
            raise RequestError(key, f"unknown sweep key (known: {', '.join(SWEEP_KEYS)})")
    base = data.get("base") or {}
    if not isinstance(base, Mapping):
        raise RequestError("base", "must be an object of request fields")
    grid = _grid(data.get("grid"))
    spec = _reference(data.get("reference"), reference or {})
    keys = tuple(grid)
    count = math.prod(len(v) for v in grid.values())
    width = max(4, len(str(count - 1)))
    cases, scenes = [], {}
    for index, positions in enumerate(itertools.product(*(range(len(v)) for v in grid.values()))):
        values = tuple((key, grid[key][p]) for key, p in zip(keys, positions, strict=True))
        fields: dict[str, Any] = json.loads(json.dumps(base))  # a deep copy of plain JSON data
        try:
            for key, value in values:
                _set_field(fields, key, value)
            request = parse_request(fields, base_dir=base_dir)
            if request.scene not in scenes:
                scenes[request.scene] = check_scene(request)
        except RequestError as exc:
            shown = ", ".join(f"{k}={quote(v, 30)}" for k, v in values)
            where = exc.field if exc.field.startswith("grid.") else _where(exc, values, positions, base)
            raise RequestError(where, f"{exc.reason} (case {index} of {count}" + (f": {shown})" if shown else ")")
                               ) from None
        cases.append(Case(index, case_name(index, width, values), values, request))
    return Sweep(tuple(cases), keys, spec, {"base": dict(base), "grid": grid,
                                            "reference": None if spec is None else vars(spec)})


def check_scene(request: RenderRequest) -> str:
    """The scene as workers are to find it: a built-in name, or the file's absolute path."""
    from renderer.scenes import BUILTIN_SCENES, resolve_scene_path

    if request.scene in BUILTIN_SCENES:
        return request.scene
    return str(resolve_scene_path(request.scene, request.base_dir).resolve())


def load_sweep(path: str | Path, reference: Mapping[str, Any] | None = None) -> Sweep:
    """Read and validate a sweep file; relative scene paths resolve from its folder."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise RequestError("sweep", f"{path.name} is not valid JSON: {exc}") from None
    return parse_sweep(data, base_dir=path.parent, reference=reference)


# -- running it ---------------------------------------------------------------------------------------
def payload_of(case: Case, warmup: int = 0, timing: str = "auto", cache_dir: Path | None = None) -> dict[str, Any]:
    """What a worker gets for a case: plain JSON data (the scene as an absolute path or a built-in name)."""
    request = {**case.request.to_dict(), "scene": check_scene(case.request)}
    return {"request": request, "base_dir": None, "warmup": warmup, "timing": timing,
            "cache_dir": str(cache_dir) if cache_dir is not None else None}


def reference_request(case: Case, spec: Reference) -> RenderRequest:
    """The path-traced reference a case is measured against: its scene, size, camera, lights, objects and
    bounces at the sweep's spp and seed (its key: renderer.reference.cache_key)."""
    return case.request.with_overrides(reference_spp=spec.spp, seed=spec.seed)


# -- the command --------------------------------------------------------------------------------------
def add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("sweep", help="sweep JSON file: {base, grid, reference} (docs/sweep.md)")
    parser.add_argument("-o", "--output", required=True, type=Path, help="folder for the images and results")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", nargs="?", const="auto", default="0",
                       help="start a local Dask cluster of N worker processes (no N or auto: one per EGL device; "
                            "0, the default: render in this process)")
    where.add_argument("--scheduler", help="use an existing Dask scheduler, e.g. tcp://HOST:8786")
    parser.add_argument("--npy", action="store_true", help="also write each case's linear float32 image (.npy)")
    parser.add_argument("--reference-spp", type=int, help="measure against a Mitsuba 3 reference at this spp")
    parser.add_argument("--reference-chunks", type=int, help=f"its spp chunks (default {DEFAULT_CHUNKS})")
    parser.add_argument("--reference-cache", default=None,
                        help="folder of the references' disk cache (default: ISM_REFERENCE_CACHE's); none: no cache")
    parser.add_argument("--warmup", type=int, default=0, help="untimed renders of each case first")
    parser.add_argument("--timing", choices=("auto", "query", "finish"), default="auto")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    parser.add_argument("--resume", action="store_true",
                        help="render only the cases a stopped run into the same folder did not finish (its rows.jsonl)")


def run_sweep_command(args: argparse.Namespace) -> int:
    from renderer.core.gl import GLContextError
    from renderer.reference import CACHE_DIR
    from renderer.tools.cluster import open_client, release_renderer, worker_count
    from renderer.tools.sweep_run import run_sweep

    try:
        workers = worker_count(args.workers)
        if workers < 0 or args.warmup < 0:
            raise RequestError("--workers", "must be a number >= 0 or auto, and --warmup >= 0")
        sweep = load_sweep(args.sweep, {"spp": args.reference_spp, "chunks": args.reference_chunks})
    except (RequestError, OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    cache_dir = {"none": None, None: CACHE_DIR}.get(args.reference_cache, Path(args.reference_cache or "."))
    start = time.perf_counter()
    try:
        with open_client(workers, args.scheduler) as client:
            started_s = time.perf_counter() - start
            summary = run_sweep(sweep, args.output, client, args.npy, cache_dir, args.warmup, args.timing,
                                not args.no_progress, args.resume)
    except GLContextError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 3
    finally:
        release_renderer()
    resumed = f", {summary['resumed']} kept from the last run" if summary["resumed"] else ""
    print(f"{summary['cases']} cases ({summary['failed']} failed{resumed}) on {summary['run_on']}: "
          f"{summary['wall_s']:.2f} s (references {summary['references_s']:.2f} s), cluster start {started_s:.2f} s; "
          f"results in {args.output / 'results.csv'}", file=sys.stderr)
    if summary["stopped"]:
        print(f"error: the sweep stopped: {summary['stopped']}. The results list every case, those not rendered "
              "say so; --resume renders only those", file=sys.stderr)
        return 130 if summary["stopped"] == "interrupted" else 1
    return 1 if summary["failed"] else 0
