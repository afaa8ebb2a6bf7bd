"""What a request costs, estimated before it is rendered, and the server's bounds on it.

The gather dominates a frame: every pixel of the indirect resolution evaluates vpl_count / k^2 VPLs
(interleaved sampling in k x k groups), once per accumulated sample. The splat is vpl_count x
points_per_ism invocations per sample. Memory is
the sum of the method's slots at the request's layout (renderer.core.pipeline.slot_bytes) plus the point
cloud. A request over a bound is refused with 422 naming the field that weighs most in it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from renderer.errors import RequestError
from renderer.layout import Cost, estimate, layout_of
from renderer.methods import method
from renderer.request import RenderRequest

if TYPE_CHECKING:
    from server.settings import Settings

def check_reference_cost(request: RenderRequest, settings: Settings) -> None:
    """The path-traced reference of the request within ISM_MAX_REFERENCE_PATHS (the reference method's
    image, and the reference every compare and measurement path-traces), else an error naming the field."""
    pixels = request.width * request.height
    paths = pixels * request.reference_spp
    if paths > settings.max_reference_paths:
        fits = int(settings.max_reference_paths // pixels)
        remedy = f"at most {fits} spp at {request.width}x{request.height}, or" if fits >= 1 else "use"
        raise RequestError("reference_spp", f"width x height x reference_spp = {paths:,} paths, over "
                                            f"this server's {int(settings.max_reference_paths):,} "
                                            f"(ISM_MAX_REFERENCE_PATHS): {remedy} a smaller image")


def check_cost(request: RenderRequest, settings: Settings) -> Cost:
    """Raise :class:`RequestError` naming the field when the request is over one of the bounds."""
    path_traced = method(request.method).path_traced
    if path_traced:
        check_reference_cost(request, settings)
    sample_pixels = request.width * request.height * request.samples
    if not path_traced and sample_pixels > settings.max_sample_pixels:
        raise RequestError("samples", f"width x height x samples = {sample_pixels:.3g}, over this server's "
                                      f"{settings.max_sample_pixels:.3g} (ISM_MAX_SAMPLE_PIXELS)")
    cost = estimate(request)
    if cost.gather > settings.max_gather:
        _samples_over(request, cost.gather, settings.max_gather, "the gather", "pixel-VPL evaluations",
                      "ISM_MAX_GATHER")
        raise RequestError("vpl_count", f"the gather would be {cost.gather:.3g} pixel-VPL evaluations "
                                        f"(pixels x vpl_count / interleave^2 x samples), over this server's "
                                        f"{settings.max_gather:.3g} (ISM_MAX_GATHER): use fewer VPLs or "
                                        "pixels, or a larger interleave")
    if cost.splats > settings.max_splats:
        _samples_over(request, cost.splats, settings.max_splats, "the ISM splat", "points", "ISM_MAX_SPLATS")
        raise RequestError("points_per_ism", f"the ISM splat would be {cost.splats:.3g} points "
                                             f"(vpl_count x points_per_ism x samples), over this server's "
                                             f"{settings.max_splats:.3g} (ISM_MAX_SPLATS)")
    if cost.memory_bytes > settings.max_gpu_bytes:
        heaviest = max(cost.memory_by_field, key=lambda name: cost.memory_by_field[name])
        raise RequestError(heaviest, f"the frame would take {cost.memory_bytes / 2**20:.0f} MiB of GPU memory "
                                     f"({cost.memory_by_field[heaviest] / 2**20:.0f} MiB for "
                                     f"{memory_of(heaviest, request)}), over this server's "
                                     f"{settings.max_gpu_bytes / 2**20:.0f} MiB (ISM_MAX_GPU_BYTES)")
    return cost


def memory_of(field: str, request: RenderRequest) -> str:
    """What a field's memory is, where another field scales it too: a refusal after a VPL slider's move
    named only ism_size, which the user had not touched."""
    if field != "ism_size":
        return field
    maps = method(request.method).map_name or "ISM"
    return (f"ism_size: the {maps} atlas, vpl_count x bounces x ism_size^2 depths; fewer VPLs or a smaller "
            "ism_size")


def check_exact_cost(request: RenderRequest, defaults: dict[str, Any], settings: Settings) -> None:
    """A method that rasterises the whole scene into every VPL's map (ir) within ISM_MAX_EXACT_TRIANGLES:
    the scene's triangles (its defaults' ``exact_triangles``: renderer/scenes/gpu.py, a long one counted
    as PATCH_COST) x VPLs of every generation x samples, else an error naming the field. (Sibenik's
    66,322 short and 7,231 long triangles x 256 VPLs take 15 s a sample on llvmpipe.)"""
    if not method(request.method).draws_scene_per_vpl:
        return
    total = float(defaults.get("exact_triangles", 0)) * layout_of(request).total_vpls * request.samples
    if total <= settings.max_exact_triangles:
        return
    _samples_over(request, total, settings.max_exact_triangles, "the exact shadow maps", "triangles",
                  "ISM_MAX_EXACT_TRIANGLES")
    raise RequestError("vpl_count", f"the exact shadow maps would rasterise {total:.3g} triangles (the scene's "
                                    f"{defaults['exact_triangles']:,} x VPLs x samples), over this "
                                    f"server's {settings.max_exact_triangles:.3g} (ISM_MAX_EXACT_TRIANGLES): use "
                                    "fewer VPLs, or method ism")


def _samples_over(request: RenderRequest, total: float, bound: float, what: str, unit: str, variable: str) -> None:
    """Raise naming `samples` when one sample of the request is within `bound` and only the samples
    asked for in one request are over it (the page's error view asks for a still view's 256)."""
    per_sample = total / request.samples
    if request.samples > 1 and per_sample <= bound:
        raise RequestError("samples", f"{request.samples} samples of {what} would be {total:.3g} {unit}, over "
                                      f"this server's {bound:.3g} ({variable}): at most {int(bound // per_sample)} "
                                      "samples in one request (a stream's still view accumulates more, a step "
                                      "at a time)")
