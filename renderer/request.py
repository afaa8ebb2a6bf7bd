"""The render request: one JSON format for the CLI, the REST endpoint and the tests.

A request is a JSON object. Every field is optional; a missing field takes the default documented in
:data:`FIELDS` (``camera`` and ``light`` fields default to the scene's own camera and light, field by
field). Unknown fields and out-of-range values raise :class:`RequestError` naming the field, e.g.
``light.cutoff_deg: must be <= 89``.

The parsed form is a tree of frozen dataclasses that the renderer consumes; it knows nothing of HTTP.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from renderer.camera import CAMERA_FIELDS, Camera
from renderer.errors import RequestError
from renderer.fields import Spec, check_value, parse_fields
from renderer.layout import points_per_ism_of
from renderer.lights import DEFAULT_TYPE, LIGHT_FIELDS, MAX_LIGHTS, Light, SpotLight, make_light, view_count
from renderer.methods import DEFAULT_METHOD, METHOD_NAMES, VISIBILITY_MAP_VIEWS, all_views, method

__all__ = [
    "CAMERA_FIELDS", "FIELDS", "LIGHT_FIELDS", "MAX_OBJECTS_MOVED", "OBJECT_FIELDS", "VIEWS", "Camera", "RenderRequest",
    "RequestError", "Spec", "SpotLight", "describe_fields", "load_request", "parse_request",
]

# Views are the slots the methods declare (renderer/methods); every method's views, in pipeline order.
VIEWS = all_views()
TONE_MAPS = ("aces", "reinhard", "clamp")
# `visibility` is the first version's spelling of the method: "none" is the method "rsm".
VISIBILITY_MODES = ("ism", "none")
VPL_SAMPLING_MODES = ("flux", "stratified", "importance", "view")

MAX_ATLAS_TEXELS = 1 << 28  # 4096 VPLs at 256^2: 1 GiB of 32-bit depth, the largest atlas allowed
MAX_SPLATS = 1 << 28  # vpl_count * points_per_ism: one compute invocation each
MAX_ATLAS_SIDE = 16384  # texels: the shadow and RSM atlases of every light view (GL's texture limit)


OBJECT_FIELDS: dict[str, Spec] = {
    "translate": Spec("vec3", None, "offset, metres", -1.0e4, 1.0e4),
    "rotate_deg": Spec("vec3", None, "rotation about the object's box centre, degrees: X, then Y, then Z",
                       -3600.0, 3600.0),
    "scale": Spec("float", None, "uniform scale about the object's box centre", 0.01, 100.0),
}
MAX_OBJECTS_MOVED = 64

FIELDS: dict[str, Spec] = {
    "scene": Spec("str", "cornell_box", "a scene as GET /api/scenes names it (cornell_box, sibenik/sibenik.obj: "
                  "a file under the scene folders); the CLI and Python API also take a path to an OBJ/glTF/GLB"),
    "width": Spec("int", 512, "image width, pixels", 16, 4096),
    "height": Spec("int", 512, "image height, pixels", 16, 4096),
    "vpl_count": Spec("int", 256, "number of virtual point lights", 1, 4096),
    "point_count": Spec("int", 100_000, "points sampled on the scene for the ISMs", 1000, 1_000_000),
    "points_per_ism": Spec(
        "int", None, "points splatted into each ISM (default: min(point_count, 2048))", 16, 1_000_000,
        nullable=True,
    ),
    "ism_near": Spec(
        "float", 0.5, "share of each ISM's points taken near its VPL, from runs of the point cloud in Morton order "
        "thinning with distance (so a VPL beside a wall sees the wall closed); the rest are a random subset of "
        "the cloud; 0: all random", 0.0, 0.75,
    ),
    "ism_triangles": Spec(
        "int", 2048, "the scene's largest triangles drawn exactly into every ISM (ray-triangle per texel), so a "
        "wall a few points stand for still closes it; the rest of the scene is points; 0: points only", 0, 16384,
    ),
    "ism_size": Spec("int", 64, "ISM tile size in texels (power of two)", 16, 256, power_of_two=True),
    "method": Spec("str", DEFAULT_METHOD, "GI method: ism (ISM visibility), rsm (no indirect visibility), ir "
                   "(exact shadow maps per VPL) or reference (Mitsuba 3 path tracing)", choices=METHOD_NAMES),
    "view": Spec("str", "final", "what to output: final, direct, indirect or a buffer of the method",
                 choices=VIEWS),
    "seed": Spec("int", 0, "seed of the point cloud and of the static VPL pattern", 0, 2**31 - 1),
    "bounces": Spec("int", 1, "indirect bounces: VPL generations, each lit by the one before through its ISMs "
                    "(Ritschel et al. 2008); the indirect view is their sum", 1, 3),
    "samples": Spec("int", 1, "frames averaged: each jitters the pixel and draws a fresh stratified VPL set",
                    1, 1024),
    "reference_spp": Spec("int", 256, "samples per pixel of the reference method's path tracer", 1, 65536),
    "exposure": Spec("float", 0.0, "exposure in stops (PNG only; .npy is unexposed)", -20.0, 20.0, display=True),
    "tone_map": Spec("str", "aces", "display tone map (PNG only)", choices=TONE_MAPS, display=True),
    "interleave": Spec(
        "int", None, "interleaved sampling: k x k VPL groups (power of two), 1 = every VPL per pixel (default: 8 "
        "from 1024 VPLs at 800x800 up, else 4)", 1, 8, power_of_two=True, nullable=True,
    ),
    "indirect_scale": Spec(
        "int", None, "indirect light gathered at 1/s of the resolution, upsampled edge-aware (1 or 2; default: 2 "
        "from 512x512 pixels up, where it costs no accuracy, else 1)", 1, 2, nullable=True,
    ),
    "visibility": Spec("str", "ism", "indirect visibility: ism, or none (= method rsm)", choices=VISIBILITY_MODES),
    "vpl_sampling": Spec(
        "str", "flux", "VPL strata of the RSM: equal flux (flux), or equal texel counts with the VPL at a "
        "uniform texel (stratified) or one chosen by flux (importance); view: equal-flux candidates resampled "
        "toward what the camera sees (light through openings: a sun over a cathedral)",
        choices=VPL_SAMPLING_MODES,
    ),
    "r_min": Spec(
        "float", None, "clamp of the VPL distance, metres (default: 2% of the scene diagonal); accumulated "
        "sample s uses r_min / sqrt(s + 1)", 0.0, 1.0e4,
        nullable=True,
    ),
    "ism_bias": Spec(
        "float", None, "ISM depth-test bias, metres (default: 1% of the scene diagonal)", 0.0, 1.0e4,
        nullable=True,
    ),
    "visibility_jitter": Spec("float", 0.0, "random offset of ISM lookups, texels", 0.0, 4.0),
    "near_field": Spec(
        "float", 3.0, "radius, in blur windows, within which each VPL's light is gathered at every pixel "
        "instead of interleaved (crease and contact lines); 0: none", 0.0, 4.0,
    ),
    "rsm_size": Spec("int", 256, "reflective shadow map size (power of two)", 16, 1024, power_of_two=True),
    "shadow_map_size": Spec("int", 1024, "spot shadow map size (power of two)", 256, 4096, power_of_two=True),
    "ism_tile": Spec("int", -1, "VPL atlas views (ism.raw, ism.filled, ir.depth): show only this VPL's tile, "
                     "numbered row by row from the atlas' bottom left (the page's tile index); -1: the whole atlas",
                     -1, 16383),
}
DISPLAY_FIELDS = tuple(name for name, spec in FIELDS.items() if spec.display)  # how a frame is shown (Spec.display)


def _default(name: str) -> Any:
    """A field's default as the table states it (the dataclass takes its defaults from here)."""
    return FIELDS[name].default


@dataclass(frozen=True)
class RenderRequest:
    """A validated render request. ``camera``/``light`` hold only the fields the request set."""

    scene: str = _default("scene")
    width: int = _default("width")
    height: int = _default("height")
    camera: tuple[tuple[str, Any], ...] = ()
    light: tuple[tuple[str, Any], ...] = ()
    lights: tuple[tuple[tuple[str, Any], ...], ...] | None = None
    objects: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = ()
    vpl_count: int = _default("vpl_count")
    point_count: int = _default("point_count")
    points_per_ism: int | None = _default("points_per_ism")
    ism_near: float = _default("ism_near")
    ism_triangles: int = _default("ism_triangles")
    ism_size: int = _default("ism_size")
    method: str = _default("method")
    view: str = _default("view")
    seed: int = _default("seed")
    bounces: int = _default("bounces")
    samples: int = _default("samples")
    reference_spp: int = _default("reference_spp")
    exposure: float = _default("exposure")
    tone_map: str = _default("tone_map")
    interleave: int | None = _default("interleave")
    indirect_scale: int | None = _default("indirect_scale")
    visibility: str = _default("visibility")
    vpl_sampling: str = _default("vpl_sampling")
    r_min: float | None = _default("r_min")
    ism_bias: float | None = _default("ism_bias")
    visibility_jitter: float = _default("visibility_jitter")
    near_field: float = _default("near_field")
    rsm_size: int = _default("rsm_size")
    shadow_map_size: int = _default("shadow_map_size")
    ism_tile: int = _default("ism_tile")
    base_dir: str | None = field(default=None, compare=False)

    @property
    def light_fields(self) -> tuple[dict[str, Any], ...]:
        """Each light's fields as given: ``lights``, else the ``light`` shorthand's one."""
        return tuple(dict(light) for light in (self.lights if self.lights is not None else (self.light,)))

    @property
    def light_view_counts(self) -> tuple[int, ...]:
        """Shadow-map / RSM tiles of each light (a light without a type is the scene's spot)."""
        return tuple(view_count(light) for light in self.light_fields)

    @property
    def light_types(self) -> tuple[str, ...]:
        """Each light's type (a light without one is the scene's spot)."""
        return tuple(str(light.get("type", DEFAULT_TYPE)) for light in self.light_fields)

    @property
    def light_view_count(self) -> int:
        return sum(self.light_view_counts)

    @property
    def multi_view_lights(self) -> bool:
        """Whether a light has several views (a point light's cube faces): the view then depends on the point."""
        return max(self.light_view_counts, default=1) > 1

    def resolve_camera(self, default: Camera) -> Camera:
        """The scene's default camera with this request's camera fields applied."""
        camera = replace(default, **dict(self.camera))
        camera.check("camera")
        return camera

    def resolve_lights(self, default: SpotLight) -> tuple[Light, ...]:
        """The lights: ``lights`` (each missing field from the scene's light, see
        each type's ``defaults_from``), else the scene's light with ``light``'s fields applied."""
        if self.lights is None:
            return (make_light(dict(self.light), default, "light"),)
        return tuple(make_light(dict(fields), default, f"lights[{i}]") for i, fields in enumerate(self.lights))

    def object_transforms(self) -> dict[str, Any]:
        """``objects`` as :class:`renderer.scenes.objects.ObjectTransform` s by name."""
        from renderer.scenes.objects import ObjectTransform

        return {name: ObjectTransform(**dict(fields)) for name, fields in self.objects}

    def resolve_light(self, default: SpotLight) -> Light:
        """The first light (the one light of a request that uses the ``light`` shorthand)."""
        return self.resolve_lights(default)[0]

    def with_overrides(self, **changes: Any) -> RenderRequest:
        """A copy with top-level fields replaced, validated like a parsed request."""
        data = self.to_dict()
        changes = {k: v for k, v in changes.items() if v is not None}
        # method and visibility are two spellings of one choice: the one that changes wins.
        if "visibility" in changes and "method" not in changes:
            data.pop("method")
        if "method" in changes and "visibility" not in changes:
            data.pop("visibility")
        # light and lights are two spellings of the lights: the one that changes wins.
        for given, other in (("light", "lights"), ("lights", "light")):
            if given in changes:
                data.pop(other, None)
        data.update(changes)
        return parse_request(data, base_dir=self.base_dir)

    def to_dict(self) -> dict[str, Any]:
        data: dict[str, Any] = {}
        for f in fields(self):
            if f.name == "base_dir":
                continue
            value = getattr(self, f.name)
            if f.name in ("camera", "light"):
                value = _object_to_dict(value)
            if f.name == "lights":
                if value is None:
                    continue
                value = [_object_to_dict(light) for light in value]
            if f.name == "objects":
                value = {name: _object_to_dict(fields) for name, fields in value}
            data[f.name] = value
        return data


def _object_to_dict(items: tuple[tuple[str, Any], ...]) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in items}


def parse_request(data: Mapping[str, Any], base_dir: str | Path | None = None) -> RenderRequest:
    """Validate a JSON-like mapping into a :class:`RenderRequest`.

    Raises
    ------
    RequestError
        Naming the first field that is unknown, of the wrong type or out of range.
    """
    if not isinstance(data, Mapping):
        raise RequestError("request", "must be a JSON object")
    values: dict[str, Any] = {}
    for key, value in data.items():
        if key in ("camera", "light"):
            specs = CAMERA_FIELDS if key == "camera" else LIGHT_FIELDS
            values[key] = parse_fields(key, value, specs)
        elif key == "lights":
            values[key] = _parse_lights(value)
        elif key == "objects":
            values[key] = _parse_objects(value)
        elif key in FIELDS:
            values[key] = check_value(key, value, FIELDS[key])
        else:
            known = ", ".join(sorted([*FIELDS, "camera", "light", "lights", "objects"]))
            raise RequestError(key, f"unknown field (known: {known})")
    if values.get("light") and values.get("lights") is not None:
        raise RequestError("lights", "give either light (one light) or lights (a list), not both")
    _resolve_method(values)
    request = RenderRequest(**values, base_dir=str(base_dir) if base_dir is not None else None)
    _check_combinations(request)
    return request


def _resolve_method(values: dict[str, Any]) -> None:
    """Make `method` and its old spelling `visibility` agree (visibility "none" is method "rsm")."""
    method, visibility = values.get("method"), values.get("visibility")
    if method is None:
        method = "rsm" if visibility == "none" else DEFAULT_METHOD
    elif visibility is not None and (visibility == "none") != (method == "rsm"):
        raise RequestError("visibility", f"{visibility!r} contradicts method {method!r} (visibility 'none' is "
                                         "method 'rsm'; give one of the two)")
    values["method"] = method
    values["visibility"] = "none" if method == "rsm" else "ism"


def load_request(path: str | Path) -> RenderRequest:
    """Read and validate a request JSON file; relative scene paths resolve from its folder."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise RequestError("request", f"{path} is not valid JSON: {exc}") from None
    return parse_request(data, base_dir=path.parent)


def _parse_objects(value: Any) -> tuple[tuple[str, tuple[tuple[str, Any], ...]], ...]:
    if value is None:
        return ()
    if not isinstance(value, Mapping):
        raise RequestError("objects", "must be an object: {name: {translate, rotate_deg, scale}}")
    if len(value) > MAX_OBJECTS_MOVED:
        raise RequestError("objects", f"at most {MAX_OBJECTS_MOVED} objects can move, not {len(value)}")
    parsed = []
    for name, transform in value.items():
        if not isinstance(name, str) or not name or len(name) > 200:
            raise RequestError("objects", "object names must be strings of 1 to 200 characters")
        parsed.append((name, parse_fields(f"objects.{name}", transform, OBJECT_FIELDS)))
    return tuple(sorted(parsed))


def _parse_lights(value: Any) -> tuple[tuple[tuple[str, Any], ...], ...] | None:
    if value is None:
        return None
    if not isinstance(value, list | tuple):
        raise RequestError("lights", "must be a list of light objects")
    if not 1 <= len(value) <= MAX_LIGHTS:
        raise RequestError("lights", f"must hold 1 to {MAX_LIGHTS} lights, not {len(value)}")
    return tuple(parse_fields(f"lights[{i}]", light, LIGHT_FIELDS) or () for i, light in enumerate(value))


def _check_combinations(request: RenderRequest) -> None:
    """Bounds that involve several fields."""
    per_ism = points_per_ism_of(request)
    if per_ism > request.point_count:
        raise RequestError("points_per_ism", f"must be <= point_count ({request.point_count})")
    total_vpls = request.vpl_count * request.bounces
    if total_vpls * per_ism > MAX_SPLATS:
        raise RequestError("points_per_ism", f"vpl_count * bounces * points_per_ism must be <= {MAX_SPLATS}")
    if total_vpls * request.ism_size**2 > MAX_ATLAS_TEXELS:
        raise RequestError("ism_size", f"vpl_count * bounces * ism_size^2 must be <= {MAX_ATLAS_TEXELS}")
    if request.bounces > 1 and request.vpl_count > request.point_count:
        raise RequestError("vpl_count", f"with bounces > 1 must be <= point_count ({request.point_count}): later "
                                        "generations sit on cloud points (fewer VPLs, more points or 1 bounce)")
    if request.vpl_count > request.rsm_size**2:
        raise RequestError("vpl_count", f"must be <= rsm_size^2 ({request.rsm_size**2})")
    views = request.light_view_count
    columns = math.isqrt(views - 1) + 1
    for name, tile in (("shadow_map_size", request.shadow_map_size), ("rsm_size", request.rsm_size)):
        if columns * tile > MAX_ATLAS_SIDE:
            raise RequestError(name, f"{views} light views (a point light has 6) in tiles of {tile} make an atlas "
                                     f"{columns * tile} texels wide, over {MAX_ATLAS_SIDE}: use a smaller {name}")
    if request.ism_tile >= total_vpls:
        raise RequestError("ism_tile", f"must be < vpl_count * bounces ({total_vpls}), the atlas' tiles, or -1")
    if request.ism_tile >= 0 and request.view not in VISIBILITY_MAP_VIEWS:
        raise RequestError("ism_tile", f"shows one tile of a VPL atlas view ({', '.join(VISIBILITY_MAP_VIEWS)}), "
                                       f"not of {request.view}: leave it -1")
    method_views = method(request.method).views
    if request.view not in method_views:
        raise RequestError("view", f"{request.view} is not a view of method {request.method!r} "
                                   f"(its views: {', '.join(method_views)})")


def describe_fields() -> str:
    """A markdown table of every request field, its default and bounds (for the README and --help)."""
    rows = ["| field | default | range | meaning |", "|---|---|---|---|"]
    for prefix, specs in (("", FIELDS), ("camera.", CAMERA_FIELDS), ("light.", LIGHT_FIELDS)):
        for key, spec in specs.items():
            bounds = ", ".join(spec.choices) if spec.choices else (
                f"{spec.lo:g} .. {spec.hi:g}" if spec.lo is not None and spec.hi is not None else ""
            )
            default = "scene's" if spec.default is None and prefix else json.dumps(spec.default)
            rows.append(f"| `{prefix}{key}` | {default} | {bounds} | {spec.doc} |")
    for key, spec in OBJECT_FIELDS.items():
        bounds = f"{spec.lo:g} .. {spec.hi:g}"
        rows.append(f"| `objects.<name>.{key}` | {'1' if key == 'scale' else '[0, 0, 0]'} | {bounds} | {spec.doc} |")
    rows.append(f"| `lights` | null | 1 .. {MAX_LIGHTS} lights | a list of light objects with the `light.` fields; "
                "`light` is the shorthand for one (give one of the two) |")
    return "\n".join(rows)
