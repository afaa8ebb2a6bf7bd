"""The ``reference`` method: the same request path-traced by Mitsuba 3, the field's reference renderer.

The conversion keeps the project's conventions (ism-method.md): the scene's triangles per material
(Lambertian ``diffuse`` with the albedo, times the sRGB texture baked in, alpha cut-outs as ``mask``),
the same perspective camera with a box pixel filter, and the spot light as Mitsuba's ``spot`` (radiant
intensity in W/sr, linear falloff in the angle between ``beam_width`` and ``cutoff_angle``: the
method's own). The ``path`` integrator with ``max_depth`` 2 gives the direct light and 3 direct plus
one bounce; ``indirect`` is their difference. Emitters are hidden (a spot is a delta light anyway).

It never runs on a GL thread: the server path traces in a reference process of its own (server/
render_child.py, behind the worker's queue and deadline), and results are cached on disk keyed by
the request. The variant is the first of ``cuda_ad_rgb`` (a GPU), ``llvm_ad_rgb``
and ``scalar_rgb`` that renders a test scene in a child process: on these machines ``llvm_ad_rgb``
once aborted the whole process with "LLVM ERROR: Cannot select fminimum", so it is probed apart.

The split reference (:func:`split_components`, through the disk cache :func:`cached_split`) renders
``reference_spp`` as chunks of fewer samples with distinct, deterministic seeds (chunk i: ``seed +
SEED_STRIDE * i``) and averages them weighted by their spp: each chunk is an unbiased estimate, so the
mean is equal in expectation to one run of all the samples (not bit-equal: other random numbers). The
chunks run on a Dask client's workers when one is given (renderer/tools/cluster.py), else one after the
other here; one chunk is exactly :func:`render_components` (or :func:`render_final`).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import subprocess
import sys
from collections.abc import Sequence
from functools import cache, lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from renderer.methods.catalog import PATH_TRACER_FIELDS, PATH_TRACER_OBJECTS
from renderer.reference_scene import integrator, loaded_scene
from renderer.request import RenderRequest, parse_request
from renderer.scenes import BUILTIN_SCENES, Scene, load_scene, resolve_scene_path

log = logging.getLogger(__name__)

VARIANTS = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")
CACHE_DIR = Path(os.environ.get("ISM_REFERENCE_CACHE", Path.home() / ".cache" / "ism-gi" / "reference"))
CACHE_VERSION = 2  # bump when the conversion changes what a cached image means (2: twosided)
DEPTH_DIRECT = 2  # max_depth of the direct light; each bounce adds one
_PROBE = (
    "import mitsuba as mi; mi.set_variant({variant!r}); "
    "s = mi.load_dict(mi.cornell_box()); mi.render(s, spp=1)"
)


class ReferenceUnavailable(RuntimeError):
    """Mitsuba 3 is not installed (the optional extra ``reference``) or no variant works here."""


def mitsuba_installed() -> bool:
    """Mitsuba 3 imports here. A broken install (drjit's extension missing a system library, e.g.
    libatomic.so.1) fails with other errors than ImportError, and is as good as none: said once in the
    log, and the reference is unavailable rather than a 500."""
    try:
        import mitsuba  # noqa: F401
    except ImportError:
        return False
    except Exception as exc:  # noqa: BLE001 - whatever its import raises, the reference is not there
        if not getattr(mitsuba_installed, "warned", False):
            mitsuba_installed.warned = True  # type: ignore[attr-defined]
            log.warning("Mitsuba 3 is installed but does not import: %s: %s", type(exc).__name__, exc)
        return False
    return True


@cache
def choose_variant() -> str:
    """The first variant of VARIANTS that is compiled in and renders in a child process."""
    if not mitsuba_installed():
        raise ReferenceUnavailable("Mitsuba 3 is not installed: pip install 'ism-gi[reference]'")
    import mitsuba as mi

    available = set(mi.variants())
    for variant in VARIANTS:
        if variant not in available:
            continue
        probe = subprocess.run([sys.executable, "-c", _PROBE.format(variant=variant)], capture_output=True,
                               timeout=300)
        if probe.returncode == 0:
            return variant
        log.info("Mitsuba variant %s does not run here: %s", variant, probe.stderr[-300:].decode(errors="replace"))
    raise ReferenceUnavailable(f"no Mitsuba variant of {VARIANTS} runs on this machine")


def _render_depth(scene: Scene, request: RenderRequest, spp: int, max_depth: int, variant: str) -> np.ndarray:
    import mitsuba as mi

    loaded = loaded_scene(scene, request, variant)
    image = mi.render(loaded, integrator=integrator(max_depth), spp=spp, seed=request.seed + 7919 * max_depth)
    return np.array(image, dtype=np.float32)[..., :3]


def render_final(request: RenderRequest, scene: Scene | None = None) -> np.ndarray:
    """Only the direct + one-bounce image (max_depth 3), for timing against the rasteriser."""
    scene = scene if scene is not None else _scene_of(request)
    return _render_depth(scene, request, request.reference_spp, DEPTH_DIRECT + request.bounces, choose_variant())


def render_components(request: RenderRequest, scene: Scene | None = None) -> dict[str, np.ndarray]:
    """``direct``, ``final`` (direct + one bounce) and ``indirect`` radiance, (H, W, 3) float32, row 0
    at the top, at ``request.reference_spp`` samples per pixel. Blocking: run it in a worker process."""
    scene = scene if scene is not None else _scene_of(request)
    variant = choose_variant()
    spp = request.reference_spp
    direct = _render_depth(scene, request, spp, DEPTH_DIRECT, variant)
    final = _render_depth(scene, request, spp, DEPTH_DIRECT + request.bounces, variant)
    return {"direct": direct, "final": final, "indirect": final - direct}


# -- cache and pool -----------------------------------------------------------------------------------
def cache_key(request: RenderRequest, scene: Scene | None = None) -> str:
    """A hash of everything the reference image depends on (not the rasteriser's own settings)."""
    fields = {k: v for k, v in request.to_dict().items() if k in (*PATH_TRACER_FIELDS, *PATH_TRACER_OBJECTS)
              and k != "bounces" and not (k == "objects" and not v)}  # keys without moved objects stay as they were
    if request.bounces > 1:  # likewise for one bounce
        fields["bounces"] = request.bounces
    source = scene.key if scene is not None else request.scene
    if scene is None and Path(request.scene).is_file():
        stat = Path(request.scene).stat()
        source = f"{Path(request.scene).resolve()}:{stat.st_size}:{stat.st_mtime_ns}"
    if scene is not None:  # an in-memory scene: its geometry and materials themselves
        digest = hashlib.sha256(scene.positions.tobytes())
        digest.update(json.dumps([(m.name, m.albedo, m.double_sided) for m in scene.materials]).encode())
        source += digest.hexdigest()
    text = json.dumps({"v": CACHE_VERSION, "source": source, **fields}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def cached_components(request: RenderRequest, scene: Scene | None = None,
                      cache_dir: Path | None = CACHE_DIR) -> dict[str, np.ndarray]:
    """:func:`render_components` through the disk cache (``cache_dir`` None: no cache)."""
    path = cache_dir / f"{cache_key(request, scene)}.npz" if cache_dir is not None else None
    if path is not None and path.is_file():
        with np.load(path) as data:
            return {name: data[name] for name in data.files}
    components = render_components(request, scene)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_suffix(".tmp.npz")
        np.savez_compressed(temporary, **components)
        temporary.replace(path)
    return components


def cached_final(request: RenderRequest, cache_dir: Path | None = CACHE_DIR) -> np.ndarray:
    """:func:`render_final` through the disk cache: half the time of both components, for benchmarks
    whose reference is only the final image (the 800x800 convergence rows)."""
    components = find_cached(request, cache_dir)
    if components is not None:
        return components["final"]
    path = cache_dir / f"{cache_key(request)}-final.npy" if cache_dir is not None else None
    if path is not None and path.is_file():
        return np.load(path)
    final = render_final(request)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_suffix(".tmp.npy")
        np.save(temporary, final)
        temporary.replace(path)
    return final


def find_cached(request: RenderRequest, cache_dir: Path | None = CACHE_DIR) -> dict[str, np.ndarray] | None:
    """The cached reference of a request (a file scene or a built-in one), or None if not rendered yet."""
    if cache_dir is None:
        return None
    path = cache_dir / f"{cache_key(request)}.npz"
    if not path.is_file():
        return None
    with np.load(path) as data:
        return {name: data[name] for name in data.files}


# -- the split reference: spp chunks with distinct seeds, averaged -----------------------------------
MAX_CHUNKS = 1024
# Chunk i renders with seed + SEED_STRIDE * i. In the scalar variants Mitsuba seeds pixel p of block b
# with seed * P + b * B + p (P the film's pixels, B a block's): fewer than 4P numbers per seed, so seeds
# 4 apart never share a pixel's random sequence; the JIT variants hash the seed with the sample index.
# Chunk 0 keeps the request's seed: one chunk is the one run, bit for bit.
SEED_STRIDE = 4


def split_plan(spp: int, seed: int, chunks: int) -> list[tuple[int, int]]:
    """(spp, seed) of each chunk: `spp` split as evenly as it goes into min(chunks, spp) chunks."""
    if not 1 <= chunks <= MAX_CHUNKS:
        raise ValueError(f"chunks must be 1 to {MAX_CHUNKS}, not {chunks}")
    count = min(chunks, spp)
    share, extra = divmod(spp, count)
    return [(share + (i < extra), seed + SEED_STRIDE * i) for i in range(count)]


@lru_cache(maxsize=2)
def _parsed_scene(name: str, base_dir: str | None, stamp: str) -> Scene:
    """A process's parsed scene, kept for its next references and chunks (`stamp`: the file's size and
    time, so an edited file is loaded again): parsing Sibenik's OBJ takes about a second."""
    return load_scene(name, base_dir)


def _scene_stamp(name: str, base_dir: str | None) -> str:
    if name in BUILTIN_SCENES:
        return "builtin"
    stat = resolve_scene_path(name, base_dir).stat()
    return f"{stat.st_size}:{stat.st_mtime_ns}"


def _scene_of(request: RenderRequest) -> Scene:
    return _parsed_scene(request.scene, request.base_dir, _scene_stamp(request.scene, request.base_dir))


def render_chunk(data: dict[str, Any], base_dir: str | None, spp: int, seed: int, final_only: bool = False,
                 scene: Scene | None = None) -> dict[str, np.ndarray]:
    """One chunk of a split reference: the request (as plain JSON data, parsed here) at `spp` samples and
    `seed`. Runs wherever it is sent (a Dask worker, or this process); its arguments and result are
    plain data. ``final`` only, or ``direct``, ``final`` and ``indirect``, (H, W, 3) float32."""
    request = parse_request({**data, "reference_spp": spp, "seed": seed}, base_dir=base_dir)
    if scene is None:
        scene = _scene_of(request)
    if final_only:
        return {"final": render_final(request, scene)}
    return render_components(request, scene)


def average_chunks(parts: Sequence[dict[str, np.ndarray]], spps: Sequence[int]) -> dict[str, np.ndarray]:
    """The spp-weighted mean of the chunks' images (float64 sums in chunk order, float32 out)."""
    if len(parts) == 1:
        return dict(parts[0])
    means = {}
    for name in parts[0]:
        total = np.zeros(parts[0][name].shape, dtype=np.float64)
        for part, spp in zip(parts, spps, strict=True):
            total += spp * part[name].astype(np.float64)
        means[name] = (total / float(sum(spps))).astype(np.float32)
    return means


def split_components(request: RenderRequest, chunks: int, client: Any = None, scene: Scene | None = None,
                     final_only: bool = False) -> dict[str, np.ndarray]:
    """:func:`render_components` (or with `final_only`, :func:`render_final`) as `chunks` chunks of
    ``reference_spp`` with distinct seeds (:func:`split_plan`), averaged: equal in expectation to one run.

    With a Dask `client` the chunks are submitted to its workers (each renders with its own Mitsuba),
    else rendered here one after the other. The mean is made here in chunk order, so it is the same
    image however the chunks were scheduled."""
    plan = split_plan(request.reference_spp, request.seed, chunks)
    data = request.to_dict()
    if client is None:
        parts = [render_chunk(data, request.base_dir, spp, seed, final_only, scene) for spp, seed in plan]
    else:
        futures = [client.submit(render_chunk, data, request.base_dir, spp, seed, final_only, scene)
                   for spp, seed in plan]
        parts = client.gather(futures)
    return average_chunks(parts, [spp for spp, _ in plan])


def cached_split(request: RenderRequest, chunks: int, client: Any = None, cache_dir: Path | None = CACHE_DIR,
                 final_only: bool = False) -> dict[str, np.ndarray]:
    """:func:`split_components` through the disk cache. One chunk is the one run, so it shares
    :func:`cached_components`' (and :func:`cached_final`'s) files; more chunks have files of their own."""
    count = len(split_plan(request.reference_spp, request.seed, chunks))
    if count == 1:
        return {"final": cached_final(request, cache_dir)} if final_only else cached_components(request, None,
                                                                                                cache_dir)
    key = f"{cache_key(request)}-split{count}"
    paths = [cache_dir / f"{key}.npz"] if cache_dir is not None else []
    if final_only and cache_dir is not None:
        paths.insert(0, cache_dir / f"{key}-final.npz")
    for path in paths:
        if path.is_file():
            with np.load(path) as data:
                return {name: data[name] for name in (("final",) if final_only else data.files)}
    images = split_components(request, chunks, client, final_only=final_only)
    if paths:
        paths[0].parent.mkdir(parents=True, exist_ok=True)
        temporary = paths[0].with_suffix(".tmp.npz")
        np.savez_compressed(temporary, **images)
        temporary.replace(paths[0])
    return images
