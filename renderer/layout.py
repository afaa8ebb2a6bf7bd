"""What sizes a frame's resources, and what a request costs, computed once from the request.

:func:`layout_of` resolves a request into its :class:`Layout` (every size and shader shape; a change
means reallocation), with the rules for the defaults the request leaves open (the gather's resolution
and interleave, the points per ISM) stated here once. The frame (renderer/core/frame.py) and the
server's bounds (server/cost.py) both read them, and :func:`estimate` prices a request from the
layout and its method's slots (the work of the gather and the splat, and GPU memory) without GL:
the slots come from the method's pass declarations, which are data.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cache, lru_cache
from typing import TYPE_CHECKING, Any

from renderer.core.records import VPL_STRIDE_BYTES, VPL_TEXELS
from renderer.core.sampling import VIEW_CANDIDATES, VIEW_PROBES
from renderer.methods import method

if TYPE_CHECKING:
    from renderer.request import RenderRequest

AUTO_HALF_GATHER_PIXELS = 512 * 512  # from here up the default gather runs at half resolution
AUTO_WIDE_INTERLEAVE_VPLS = 1024  # from here up (and from AUTO_WIDE_INTERLEAVE_SIDE up) the default k is 8
AUTO_WIDE_INTERLEAVE_SIDE = 800
DEFAULT_POINTS_PER_ISM = 2048
POINT_BYTES = 16  # one vec4 per cloud point

NEAR_TILE = 8  # gathered pixels a side of a near-field bin (renderer/passes/near_field.py)
NEAR_TILE_CAPACITY = 512  # VPLs a bin lists; a fuller bin is gathered without a near field (the box at
# 800x800 with 1024 VPLs, near_field 3: 244 at most)

TEXTURE_FORMATS = {  # format name -> (components, dtype)
    "rgba32f": (4, "f4"),
    "rgba16f": (4, "f2"),
    "r32f": (1, "f4"),
    "rgba8": (4, "f1"),
}

# How a slot is shown when it is a view (present.frag's uMode). "radiance" slots are named after
# their prefix ("final.radiance" is the view "final") and get exposure and the tone map.
VIEW_MAPPINGS = {
    "radiance": 0, "position": 1, "normal": 2, "albedo": 3, "distance": 4, "shadow_depth": 5, "flux": 6,
    "ism_depth": 7,
}


@dataclass(frozen=True)
class Slot:
    """A resource one pass writes and later passes read; ``view`` says how it is shown (None: not a view)."""

    name: str
    format: str  # a key of TEXTURE_FORMATS, "depth", or "ssbo"
    size: str  # size class: screen, indirect, indirect_interleaved, shadow, rsm, atlas, vpl, vpl_texels,
    # atlas_words, rsm_texels, near_bins
    doc: str
    view: str | None = None

    @property
    def view_name(self) -> str:
        return self.name.split(".")[0] if self.view == "radiance" else self.name


@dataclass(frozen=True)
class Layout:
    """Everything that sizes a resource or changes a shader: a change here means reallocation."""

    method: str
    width: int
    height: int
    vpl_count: int
    ism_size: int
    points_per_ism: int
    point_count: int
    rsm_size: int
    shadow_map_size: int
    vpl_sampling: str
    indirect_scale: int = 1
    light_views: int = 1  # shadow-map / RSM tiles: 1 per spot or directional light, 6 per point light
    multi_view_lights: bool = False  # a light with several views (shaders/direct.glsl: MULTI_VIEW_LIGHTS)
    bounces: int = 1  # VPL generations: vpl_count VPLs each (renderer/passes/bounce.py)
    ism_near: float = 0.5  # share of each ISM's points near its VPL (renderer/passes/ism_splat.py)
    ism_triangles: int = 2048  # the largest triangles drawn exactly into every ISM (the same pass)

    @property
    def total_vpls(self) -> int:
        """VPLs of every generation: each has its ISM tile, its record and its place in the gather."""
        return self.vpl_count * self.bounces

    @property
    def light_tiles_per_row(self) -> int:
        return math.isqrt(self.light_views - 1) + 1

    def light_atlas(self, tile: int) -> tuple[int, int]:
        """Size of an atlas of `light_views` square tiles of `tile` texels, row by row."""
        columns = self.light_tiles_per_row
        return columns * tile, -(-self.light_views // columns) * tile

    @property
    def tiles_per_row(self) -> int:
        return math.isqrt(self.total_vpls - 1) + 1

    @property
    def atlas_size(self) -> tuple[int, int]:
        rows = -(-self.total_vpls // self.tiles_per_row)
        return self.tiles_per_row * self.ism_size, rows * self.ism_size

    @property
    def indirect_size(self) -> tuple[int, int]:
        return -(-self.width // self.indirect_scale), -(-self.height // self.indirect_scale)

    @property
    def near_tiles(self) -> tuple[int, int]:
        """Tiles a row and rows of the near field's bins over the gathered pixels."""
        width, height = self.indirect_size
        return -(-width // NEAR_TILE), -(-height // NEAR_TILE)

    def size_of(self, size_class: str) -> tuple[int, int]:
        sizes = {
            "screen": (self.width, self.height),
            # the indirect gather's resolution, and room for its k x k deinterleaved sub-images
            "indirect": self.indirect_size,
            "indirect_interleaved": (self.indirect_size[0] + 7, self.indirect_size[1] + 7),
            "shadow": self.light_atlas(self.shadow_map_size),
            "rsm": self.light_atlas(self.rsm_size),
            "atlas": self.atlas_size,
            "vpl_texels": (VPL_TEXELS, self.total_vpls),  # a row per VPL (records.py)
        }
        return sizes[size_class]

    def buffer_bytes(self, size_class: str) -> int:
        if size_class == "vpl":
            return self.total_vpls * VPL_STRIDE_BYTES
        if size_class == "points":  # one vec4 per cloud point
            return self.point_count * 16
        if size_class == "rsm_texels":  # one vec4 per RSM texel
            return self.light_views * self.rsm_size * self.rsm_size * 16
        if size_class == "near_bins":  # per tile a count, then a list (renderer/passes/near_field.py)
            columns, rows = self.near_tiles
            return columns * rows * (1 + NEAR_TILE_CAPACITY) * 4
        if size_class == "atlas_words":
            width, height = self.atlas_size
            return width * height * 4
        raise KeyError(size_class)



def slot_bytes(slot: Slot, layout: Layout) -> int:
    """GPU memory a slot takes at a layout (what allocate_slot will allocate)."""
    if slot.format == "ssbo":
        return max(layout.buffer_bytes(slot.size), 16)
    width, height = layout.size_of(slot.size)
    if slot.format == "depth":
        return width * height * 4
    components, dtype = TEXTURE_FORMATS[slot.format]
    return width * height * components * {"f1": 1, "f2": 2, "f4": 4}[dtype]


def requested_interleave(request: RenderRequest) -> int:
    """k of the interleaved sampling as asked: the request's, else 8 from AUTO_WIDE_INTERLEAVE_VPLS VPLs
    and AUTO_WIDE_INTERLEAVE_SIDE pixels a side up (16 VPLs per pixel instead of 64), else 4. Against
    Mitsuba at 800x800 with 1024 VPLs (half-resolution gather, seeds 0-2) k = 8 has the lower error
    at 1 sample (0.071-0.074 rel RMSE after a 4x box, k = 4: 0.073-0.077) and the same within the
    seeds' spread at 16 (0.049-0.050 against 0.047-0.049), for a quarter of the gather. At 256x256
    its blur window (8 of 256 pixels) costs accuracy: 0.050 at 16 samples against k = 4's 0.041."""
    if request.interleave is not None:
        return request.interleave
    wide = (request.vpl_count >= AUTO_WIDE_INTERLEAVE_VPLS
            and min(request.width, request.height) >= AUTO_WIDE_INTERLEAVE_SIDE)
    return 8 if wide else 4


def gather_interleave(request: RenderRequest) -> int:
    """The k the gather runs with: k x k groups need at least k^2 VPLs, and k stays a power of two
    (shifts, not divisions, in the shaders)."""
    return 1 << (min(requested_interleave(request), math.isqrt(request.vpl_count)).bit_length() - 1)


def indirect_scale_of(request: RenderRequest) -> int:
    """The gather's resolution divisor: the request's, else 2 from AUTO_HALF_GATHER_PIXELS up. Against
    Mitsuba (800x800 and 512x512 Cornell box, 1, 4 and 16 samples) the half-resolution gather's error
    equals the full one's within 3%: the ISMs' error dominates, and the indirect light is smooth
    where the edge-aware upsampling has neighbours to blend."""
    if request.indirect_scale is not None:
        return request.indirect_scale
    return 2 if request.width * request.height >= AUTO_HALF_GATHER_PIXELS else 1


def points_per_ism_of(request: RenderRequest) -> int:
    if request.points_per_ism is not None:
        return request.points_per_ism
    return min(request.point_count, DEFAULT_POINTS_PER_ISM)


def layout_of(request: RenderRequest) -> Layout:
    """What sizes the resources and shapes the shaders for this request."""
    return Layout(
        method=request.method, width=request.width, height=request.height, vpl_count=request.vpl_count,
        ism_size=request.ism_size, points_per_ism=points_per_ism_of(request),
        point_count=request.point_count, rsm_size=request.rsm_size, shadow_map_size=request.shadow_map_size,
        vpl_sampling=request.vpl_sampling, indirect_scale=indirect_scale_of(request),
        light_views=request.light_view_count, multi_view_lights=request.multi_view_lights,
        bounces=request.bounces, ism_near=request.ism_near,
        ism_triangles=request.ism_triangles,
    )


# -- pricing ------------------------------------------------------------------------------------------
# Which request field sizes each slot size class (the field named when memory is over its bound).
SIZE_CLASS_FIELDS = {"screen": "width", "indirect": "width", "indirect_interleaved": "width", "shadow":
                     "shadow_map_size", "rsm": "rsm_size", "atlas": "ism_size", "atlas_words": "ism_size",
                     "rsm_texels": "rsm_size", "points": "point_count", "vpl": "vpl_count", "vpl_texels": "vpl_count",
                     "near_bins": "width"}


@dataclass(frozen=True)
class Cost:
    gather: float  # pixel-VPL evaluations
    splats: float
    memory_bytes: int
    memory_by_field: dict[str, int]


def allocated_slots(passes: Iterable[Any]) -> tuple[Slot, ...]:
    """Every slot the passes write (what their pipeline allocates), from their declarations; a kept
    pass's twice (its copy for a still view's first sample, renderer/core/kept.py)."""
    return tuple(slot for p in passes for slot in p.outputs * (2 if p.kept else 1))


@cache
def method_slots(name: str) -> tuple[Slot, ...]:
    """What a method's pipeline allocates (allocated_slots of its passes)."""
    return allocated_slots(method(name).build_passes())


def estimate(request: RenderRequest) -> Cost:
    """The gather (every pixel of the indirect resolution evaluates vpl_count / k^2 VPLs of each
    generation, once per sample), the splat (vpl_count x (points_per_ism + ism_triangles) per
    generation and sample: a large triangle costs an invocation as a point does, and more texels)
    and GPU memory (the method's slots at the layout, and the point cloud). A path-traced method
    runs in the reference pool: no GPU memory, no gather."""
    if method(request.method).path_traced:
        return Cost(0.0, 0.0, 0, {})
    layout = layout_of(request)
    k = gather_interleave(request)
    width, height = layout.indirect_size
    gather = width * height * request.vpl_count * request.bounces / (k * k) * request.samples
    if request.vpl_sampling == "view":  # each candidate weighed at every probe: gather-like evaluations
        gather += VIEW_CANDIDATES * request.vpl_count * VIEW_PROBES**2 * request.samples
    splatted = method(request.method).splats
    per_ism = layout.points_per_ism + layout.ism_triangles
    splats = float(layout.total_vpls * per_ism) * request.samples if splatted else 0.0
    by_field = dict(_slot_bytes_by_field(request.method, layout))
    by_field["point_count"] = by_field.get("point_count", 0) + request.point_count * POINT_BYTES
    if request.vpl_sampling == "view":  # the candidates and their weights
        scratch = VIEW_CANDIDATES * request.vpl_count * (VPL_STRIDE_BYTES + 4)
        by_field["vpl_count"] = by_field.get("vpl_count", 0) + scratch
    return Cost(gather, splats, sum(by_field.values()), by_field)


@lru_cache(maxsize=64)
def _slot_bytes_by_field(method_name: str, layout: Layout) -> tuple[tuple[str, int], ...]:
    """GPU bytes of a method's slots at a layout, by the field that scales them: the stream asks for
    every frame's cost, and summing 35 slots took 1.7 ms of the web process's time per frame."""
    by_field: dict[str, int] = defaultdict(int)
    for slot in method_slots(method_name):
        by_field[SIZE_CLASS_FIELDS[slot.size]] += slot_bytes(slot, layout)
    return tuple(by_field.items())
