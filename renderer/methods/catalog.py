"""The method catalogue, without GL (after Mitsuba 3's plugin registry): one descriptor per method.

Request validation, pricing, the renderer, the diagnostics and the stream's hello ask a method's
descriptor, never its name: its kind (``raster``, a GL pass list; ``path_traced``, Mitsuba 3 in a
reference process), its views, its visibility facts and a lazily imported pass builder, so that
``import renderer.request`` needs no GL. A new method is a descriptor here (and, for a raster method,
its difference from the shared GI pass list in renderer/methods/raster.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import import_module
from typing import TYPE_CHECKING

from renderer.errors import RequestError

if TYPE_CHECKING:
    from renderer.core.pipeline import RenderPass

RASTER, PATH_TRACED = "raster", "path_traced"
# The views every raster GI method shares: radiance first (final leads), then its buffers in pipeline
# order: a method's own buffers (its visibility maps) come after the RSM's, the VPL overlay last.
# (tests/test_pipeline.py checks these against the pass lists.)
RADIANCE_VIEWS = ("final", "indirect", "direct")
SHARED_BUFFERS = ("gbuffer.position", "gbuffer.normal", "gbuffer.albedo", "gbuffer.depth", "shadow.depth",
                  "rsm.position", "rsm.normal", "rsm.flux")
OVERLAY_VIEWS = ("vpl.positions",)
# The request's fields the path tracer reads, besides the camera, the lights and the objects: what its
# images (and so the reference cache's keys) depend on. Every other field but the method, the view and
# the display fields is the rasteriser's, which a path-traced method ignores.
PATH_TRACER_FIELDS = ("scene", "width", "height", "seed", "reference_spp", "bounces")
PATH_TRACER_OBJECTS = ("camera", "light", "lights", "objects")


@dataclass(frozen=True)
class Method:
    """One GI method. ``visibility``: the slot the gather tests VPL visibility in (None: none);
    ``bias_fraction``: the default depth bias of that test as a fraction of the scene diagonal;
    ``slope_texels``: the slope term of the paraboloid depth test (ism.glsl's ISM_SLOPE_TEXELS);
    ``exact_slope_texels``: the same for texels a large triangle was drawn into exactly (flagged in
    the depth's lowest bit; None: the flag is not used);
    ``splats``: whether each VPL's map is splatted from ``points_per_ism`` cloud points;
    ``draws_scene_per_vpl``: whether each VPL's map is the whole scene rasterised, which
    the server bounds by ISM_MAX_EXACT_TRIANGLES; ``map_name``: what its visibility maps are called
    (the page's label of ``ism_size``, which sizes them)."""

    name: str
    description: str
    kind: str = RASTER
    own_buffers: tuple[str, ...] = ()
    visibility: str | None = None
    bias_fraction: float = 0.0
    slope_texels: float = 0.0
    exact_slope_texels: float | None = None
    splats: bool = False
    draws_scene_per_vpl: bool = False
    map_name: str = ""
    builder: str = ""  # "module:function" building the pass list (imported on first use)

    @property
    def views(self) -> tuple[str, ...]:
        if self.kind == PATH_TRACED:
            return RADIANCE_VIEWS
        return (*RADIANCE_VIEWS, *SHARED_BUFFERS, *self.own_buffers, *OVERLAY_VIEWS)

    @property
    def path_traced(self) -> bool:
        return self.kind == PATH_TRACED

    @property
    def ignored_fields(self) -> tuple[str, ...]:
        """The request fields this method does not use (the page disables their controls): a path
        tracer reads only PATH_TRACER_FIELDS; a method that splats no points none of the splat's; one
        without visibility maps not their size and bias either."""
        splat = ("points_per_ism", "ism_near", "ism_triangles")
        if self.path_traced:
            from renderer.request import DISPLAY_FIELDS, FIELDS  # the table needs this catalogue first

            used = {*PATH_TRACER_FIELDS, "method", "visibility", "view", *DISPLAY_FIELDS}
            return tuple(name for name in FIELDS if name not in used)
        return (*(() if self.splats else splat), *(() if self.visibility else ("ism_size", "ism_bias")))

    def depth_test_defines(self, slope: bool = True) -> dict[str, float]:
        """The defines of ism.glsl's depth test for this method (`slope`: the slope term too, which the
        bounce pass leaves at its default)."""
        defines = {"ISM_SLOPE_TEXELS": self.slope_texels} if slope else {}
        if self.exact_slope_texels is not None:
            defines["ISM_EXACT_SLOPE_TEXELS"] = self.exact_slope_texels
        return defines

    def build_passes(self) -> list[RenderPass]:
        """A fresh pass list, in execution order (imports the GL passes)."""
        if not self.builder:
            raise RequestError("method", f"{self.name} is not rendered by a GL pass list")
        module, function = self.builder.split(":")
        return getattr(import_module(module), function)(self)


METHODS: dict[str, Method] = {m.name: m for m in (
    Method("ism", "GI from VPLs (one generation per bounce), their visibility from imperfect shadow maps "
           "(Ritschel et al. 2008)", map_name="ISM",
           own_buffers=("ism.raw", "ism.filled"), visibility="ism.filled", bias_fraction=0.01,
           # ISMs spread depths over a few texels by splatting and pull-push
           slope_texels=3.0, exact_slope_texels=1.0, splats=True, builder="renderer.methods.raster:build_ism"),
    Method("ir", "instant radiosity with exact visibility (Keller 1997): paraboloid shadow maps of the "
           "triangles per VPL", own_buffers=("ir.depth",), visibility="ir.depth", map_name="VPL shadow map",
           # exact maps hold the true nearest surface: a quarter of the ISMs' bias is enough
           bias_fraction=0.0025, slope_texels=1.0, draws_scene_per_vpl=True,
           builder="renderer.methods.raster:build_ir"),
    Method("rsm", "reflective shadow maps without indirect visibility (Dachsbacher and Stamminger 2005)",
           builder="renderer.methods.raster:build_rsm"),
    Method("reference", "Mitsuba 3 path tracing: the ground truth", kind=PATH_TRACED),
)}
DEFAULT_METHOD = "ism"
METHOD_NAMES = tuple(METHODS)
# The methods' own buffers are their visibility maps, one tile per VPL of the sample that drew them: a
# mean over samples (each with other VPLs) would be no map at all, so these views show one sample.
# Each is an atlas laid out by common.glsl's atlasTileOrigin: `ism_tile` shows one of its tiles.
VISIBILITY_MAP_VIEWS = tuple(dict.fromkeys(view for m in METHODS.values() for view in m.own_buffers))


def accumulates(view: str) -> bool:
    """Whether samples of `view` average into a meaningful image: not the per-VPL maps, and not the
    VPLs as dots (every sample draws other VPLs: a mean over 64 samples showed 64 sets of dots under a
    label of 256 VPLs)."""
    return view not in VISIBILITY_MAP_VIEWS and view not in OVERLAY_VIEWS


def method(name: str) -> Method:
    """A method's descriptor, or an error naming the known ones."""
    if name not in METHODS:
        raise RequestError("method", f"must be one of {', '.join(METHODS)}, not {name!r}")
    return METHODS[name]


def all_views() -> tuple[str, ...]:
    """Every method's views, without repeats (the request's ``view`` choices)."""
    return tuple(dict.fromkeys(view for m in METHODS.values() for view in m.views))


def describe_methods() -> list[dict[str, object]]:
    """The catalogue as JSON for clients (the stream's hello), in catalogue order."""
    return [{"name": m.name, "description": m.description, "kind": m.kind, "views": list(m.views),
             "ignores": list(m.ignored_fields), "map_name": m.map_name} for m in METHODS.values()]


# What each view's colours mean (renderer/passes/present.py maps buffers to [0, 1] this way).
LEGENDS = {
    "final": "final: direct + indirect radiance, W/(sr m²), with the exposure and tone map",
    "direct": "direct light only (global illumination off)",
    "indirect": "indirect light only: every bounce, from the VPLs",
    "gbuffer.position": "G-buffer position: RGB = x, y, z across the scene's box",
    "gbuffer.normal": "G-buffer normal: RGB = n × 0.5 + 0.5",
    "gbuffer.albedo": "G-buffer albedo, linear RGB",
    "gbuffer.depth": "distance from the eye: white near, black far",
    "shadow.depth": "shadow maps, one tile per light view (a point light has 6): distance from the light, white "
                    "near, black far",
    "rsm.position": "RSM position, one tile per light view: RGB = x, y, z across the scene's box",
    "rsm.normal": "RSM normal: RGB = n × 0.5 + 0.5",
    "rsm.flux": "RSM reflected flux per texel, 1 = the brightest texel a light can give",
    "vpl.positions": "the VPLs as dots over the frame (later bounces too)",
    "ism.raw": "ISM atlas as splatted, one tile per VPL: depth white near, black far; dark red = holes",
    "ism.filled": "ISM atlas after pull-push: holes filled from coarser levels (ISMs without points, "
                  "every surface drawn exactly, keep their holes); dark red = tiles left empty",
    "ir.depth": "exact paraboloid shadow maps of the VPLs (method ir): white near, black far",
}


def view_legends() -> dict[str, str]:
    return dict(LEGENDS)
