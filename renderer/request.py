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

from renderer.errors import RequestError, quote
from renderer.lights import LIGHT_TYPES, MAX_LIGHTS, VIEWS_PER_LIGHT, Light, SpotLight, check_vectors, make_light
from renderer.methods import DEFAULT_METHOD, METHOD_NAMES, all_views, views_of

Vec3 = tuple[float, float, float]

# Views are the slots the methods declare (renderer/methods); every method's views, in pipeline order.
VIEWS = all_views()
TONE_MAPS = ("aces", "reinhard", "clamp")
# `visibility` is the first version's spelling of the method: "none" is the method "rsm".
VISIBILITY_MODES = ("ism", "none")
VPL_SAMPLING_MODES = ("flux", "stratified", "importance")

MAX_ATLAS_TEXELS = 1 << 28  # 4096 VPLs at 256^2: 1 GiB of 32-bit depth, the largest atlas allowed
MAX_SPLATS = 1 << 28  # vpl_count * points_per_ism: one compute invocation each
AUTO_HALF_GATHER_PIXELS = 512 * 512  # from here up the default gather runs at half resolution
AUTO_WIDE_INTERLEAVE_VPLS = 1024  # from here up (and from AUTO_WIDE_INTERLEAVE_SIDE up) the default k is 8
AUTO_WIDE_INTERLEAVE_SIDE = 800
MAX_ATLAS_SIDE = 16384  # texels: the shadow and RSM atlases of every light view (GL's texture limit)


@dataclass(frozen=True)
class Spec:
    """How one scalar or vector field is checked: its kind, bounds, choices and documentation."""

    kind: str  # "int", "float", "str", "vec3", "bool"
    default: Any
    doc: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] | None = None
    nullable: bool = False
    power_of_two: bool = False


CAMERA_FIELDS: dict[str, Spec] = {
    "position": Spec("vec3", None, "eye position in metres (default: the scene's camera)"),
    "target": Spec("vec3", None, "point looked at, metres"),
    "up": Spec("vec3", None, "up direction (need not be unit length)"),
    "fov_y": Spec("float", None, "vertical field of view, degrees", 1.0, 170.0),
}

LIGHT_FIELDS: dict[str, Spec] = {
    "type": Spec("str", None, "spot, point or directional (default: the scene light's, spot)",
                 choices=tuple(LIGHT_TYPES)),
    "position": Spec("vec3", None, "spot, point: light position, metres (default: the scene's light)"),
    "target": Spec("vec3", None, "spot: point the axis aims at, metres"),
    "intensity": Spec("vec3", None, "spot: radiant intensity on the axis; point: in every direction; RGB, W/sr",
                      0.0, 1.0e6),
    "cutoff_deg": Spec("float", None, "spot: half-angle where the falloff reaches 0, degrees", 1.0, 89.0),
    "beam_deg": Spec("float", None, "spot: half-angle of full intensity, degrees (<= cutoff_deg)", 0.0, 89.0),
    "direction": Spec("vec3", None, "directional: the direction the light travels (default: the scene "
                      "spot's axis)"),
    "irradiance": Spec("vec3", None, "directional: RGB W/m^2 on a surface facing the light (default: the "
                       "scene spot's at its target)", 0.0, 1.0e6),
}

OBJECT_FIELDS: dict[str, Spec] = {
    "translate": Spec("vec3", None, "offset, metres", -1.0e4, 1.0e4),
    "rotate_deg": Spec("vec3", None, "rotation about the object's box centre, degrees: X, then Y, then Z",
                       -3600.0, 3600.0),
    "scale": Spec("float", None, "uniform scale about the object's box centre", 0.01, 100.0),
}
MAX_OBJECTS_MOVED = 64

FIELDS: dict[str, Spec] = {
    "scene": Spec("str", "cornell_box", "built-in scene name or path to an OBJ/glTF/GLB file"),
    "width": Spec("int", 512, "image width, pixels", 16, 4096),
    "height": Spec("int", 512, "image height, pixels", 16, 4096),
    "vpl_count": Spec("int", 256, "number of virtual point lights", 1, 4096),
    "point_count": Spec("int", 100_000, "points sampled on the scene for the ISMs", 1000, 1_000_000),
    "points_per_ism": Spec(
        "int", None, "points splatted into each ISM (default: min(point_count, 2048))", 16, 1_000_000,
        nullable=True,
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
    "exposure": Spec("float", 0.0, "exposure in stops (PNG only; .npy is unexposed)", -20.0, 20.0),
    "tone_map": Spec("str", "aces", "display tone map (PNG only)", choices=TONE_MAPS),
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
        "uniform texel (stratified) or one chosen by flux (importance)",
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
    "rsm_size": Spec("int", 256, "reflective shadow map size (power of two)", 16, 1024, power_of_two=True),
    "shadow_map_size": Spec("int", 1024, "spot shadow map size (power of two)", 256, 4096, power_of_two=True),
}


@dataclass(frozen=True)
class Camera:
    position: Vec3
    target: Vec3
    up: Vec3 = (0.0, 1.0, 0.0)
    fov_y: float = 45.0


@dataclass(frozen=True)
class RenderRequest:
    """A validated render request. ``camera``/``light`` hold only the fields the request set."""

    scene: str = "cornell_box"
    width: int = 512
    height: int = 512
    camera: tuple[tuple[str, Any], ...] = ()
    light: tuple[tuple[str, Any], ...] = ()
    lights: tuple[tuple[tuple[str, Any], ...], ...] | None = None
    objects: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = ()
    vpl_count: int = 256
    point_count: int = 100_000
    points_per_ism: int | None = None
    ism_size: int = 64
    method: str = DEFAULT_METHOD
    view: str = "final"
    seed: int = 0
    bounces: int = 1
    samples: int = 1
    reference_spp: int = 256
    exposure: float = 0.0
    tone_map: str = "aces"
    interleave: int | None = None
    indirect_scale: int | None = None
    visibility: str = "ism"
    vpl_sampling: str = "flux"
    r_min: float | None = None
    ism_bias: float | None = None
    visibility_jitter: float = 0.0
    rsm_size: int = 256
    shadow_map_size: int = 1024
    base_dir: str | None = field(default=None, compare=False)

    @property
    def light_view_count(self) -> int:
        """Shadow-map / RSM tiles of the lights (a light without a type is the scene's spot)."""
        lights = self.lights if self.lights is not None else (self.light,)
        return sum(VIEWS_PER_LIGHT[dict(light).get("type", "spot")] for light in lights)

    @property
    def resolved_interleave(self) -> int:
        """k of the interleaved sampling: the request's, else 8 from AUTO_WIDE_INTERLEAVE_VPLS VPLs and
        AUTO_WIDE_INTERLEAVE_SIDE pixels a side up (16 VPLs per pixel instead of 64), else 4. Against
        Mitsuba at 800x800 with 1024 VPLs (half-resolution gather, seeds 0-2) k = 8 has the lower error
        at 1 sample (0.071-0.074 rel RMSE after a 4x box, k = 4: 0.073-0.077) and the same within the
        seeds' spread at 16 (0.049-0.050 against 0.047-0.049), for a quarter of the gather. At 256x256
        its blur window (8 of 256 pixels) costs accuracy: 0.050 at 16 samples against k = 4's 0.041."""
        if self.interleave is not None:
            return self.interleave
        wide = self.vpl_count >= AUTO_WIDE_INTERLEAVE_VPLS and min(self.width, self.height) >= AUTO_WIDE_INTERLEAVE_SIDE
        return 8 if wide else 4

    @property
    def resolved_indirect_scale(self) -> int:
        """The gather's resolution divisor: the request's, else 2 from AUTO_HALF_GATHER_PIXELS up. Against
        Mitsuba (800x800 and 512x512 Cornell box, 1, 4 and 16 samples) the half-resolution gather's error
        equals the full one's within 3%: the ISMs' error dominates, and the indirect light is smooth
        where the edge-aware upsampling has neighbours to blend."""
        if self.indirect_scale is not None:
            return self.indirect_scale
        return 2 if self.width * self.height >= AUTO_HALF_GATHER_PIXELS else 1

    @property
    def resolved_points_per_ism(self) -> int:
        return self.points_per_ism if self.points_per_ism is not None else min(self.point_count, 2048)

    def resolve_camera(self, default: Camera) -> Camera:
        """The scene's default camera with this request's camera fields applied."""
        camera = replace(default, **dict(self.camera))
        check_vectors("camera", {"position": camera.position, "target": camera.target, "up": camera.up})
        _check_frame("camera", camera.position, camera.target, camera.up)
        return camera

    def resolve_lights(self, default: SpotLight) -> tuple[Light, ...]:
        """The lights: ``lights`` (each missing field from the scene's light, see
        :func:`renderer.lights.light_defaults`), else the scene's light with ``light``'s fields applied."""
        if self.lights is None:
            return (make_light(dict(self.light), default, "light"),)
        return tuple(make_light(dict(fields), default, f"lights[{i}]") for i, fields in enumerate(self.lights))

    def object_transforms(self) -> dict[str, Any]:
        """``objects`` as :class:`renderer.objects.ObjectTransform` s by name."""
        from renderer.objects import ObjectTransform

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
            values[key] = _parse_object(key, value, specs)
        elif key == "lights":
            values[key] = _parse_lights(value)
        elif key == "objects":
            values[key] = _parse_objects(value)
        elif key in FIELDS:
            values[key] = _check(key, value, FIELDS[key])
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


def _parse_object(name: str, value: Any, specs: dict[str, Spec]) -> tuple[tuple[str, Any], ...]:
    if value is None:
        return ()
    if not isinstance(value, Mapping):
        raise RequestError(name, "must be an object")
    parsed = []
    for key, item in value.items():
        if key not in specs:
            raise RequestError(f"{name}.{key}", f"unknown field (known: {', '.join(specs)})")
        checked = _check(f"{name}.{key}", item, specs[key])
        if checked is not None:
            parsed.append((key, checked))
    return tuple(sorted(parsed))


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
        parsed.append((name, _parse_object(f"objects.{name}", transform, OBJECT_FIELDS)))
    return tuple(sorted(parsed))


def _parse_lights(value: Any) -> tuple[tuple[tuple[str, Any], ...], ...] | None:
    if value is None:
        return None
    if not isinstance(value, list | tuple):
        raise RequestError("lights", "must be a list of light objects")
    if not 1 <= len(value) <= MAX_LIGHTS:
        raise RequestError("lights", f"must hold 1 to {MAX_LIGHTS} lights, not {len(value)}")
    return tuple(_parse_object(f"lights[{i}]", light, LIGHT_FIELDS) or () for i, light in enumerate(value))


def _check(name: str, value: Any, spec: Spec) -> Any:
    """Type- and range-check one value against its spec."""
    if value is None:
        if spec.nullable or spec.default is None:
            return None
        raise RequestError(name, "must not be null")
    if spec.kind == "vec3":
        if not isinstance(value, list | tuple) or len(value) != 3:
            raise RequestError(name, "must be a list of 3 numbers")
        vector = tuple(_number(f"{name}[{i}]", v, spec) for i, v in enumerate(value))
        return vector
    if spec.kind == "str":
        if not isinstance(value, str):
            raise RequestError(name, "must be a string")
        if spec.choices is not None and value not in spec.choices:
            raise RequestError(name, f"must be one of {', '.join(spec.choices)}, not {quote(value)}")
        return value
    if spec.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int | float) or int(value) != value:
            raise RequestError(name, "must be an integer")
        value = int(value)
        _range(name, value, spec)
        if spec.power_of_two and value & (value - 1):
            raise RequestError(name, f"must be a power of two, not {value}")
        return value
    return _number(name, value, spec)


def _number(name: str, value: Any, spec: Spec) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise RequestError(name, "must be a finite number")
    value = float(value)
    _range(name, value, spec)
    return value


def _range(name: str, value: float, spec: Spec) -> None:
    if spec.lo is not None and value < spec.lo:
        raise RequestError(name, f"must be >= {spec.lo:g}, not {value:g}")
    if spec.hi is not None and value > spec.hi:
        raise RequestError(name, f"must be <= {spec.hi:g}, not {value:g}")


def _check_combinations(request: RenderRequest) -> None:
    """Bounds that involve several fields."""
    per_ism = request.resolved_points_per_ism
    if per_ism > request.point_count:
        raise RequestError("points_per_ism", f"must be <= point_count ({request.point_count})")
    total_vpls = request.vpl_count * request.bounces
    if total_vpls * per_ism > MAX_SPLATS:
        raise RequestError("points_per_ism", f"vpl_count * bounces * points_per_ism must be <= {MAX_SPLATS}")
    if total_vpls * request.ism_size**2 > MAX_ATLAS_TEXELS:
        raise RequestError("ism_size", f"vpl_count * bounces * ism_size^2 must be <= {MAX_ATLAS_TEXELS}")
    if request.bounces > 1 and request.vpl_count > request.point_count:
        raise RequestError("vpl_count", f"with bounces > 1 must be <= point_count ({request.point_count}): later "
                                        "generations sit on cloud points")
    if request.vpl_count > request.rsm_size**2:
        raise RequestError("vpl_count", f"must be <= rsm_size^2 ({request.rsm_size**2})")
    views = request.light_view_count
    columns = math.isqrt(views - 1) + 1
    for name, tile in (("shadow_map_size", request.shadow_map_size), ("rsm_size", request.rsm_size)):
        if columns * tile > MAX_ATLAS_SIDE:
            raise RequestError(name, f"{views} light views (a point light has 6) in tiles of {tile} make an atlas "
                                     f"{columns * tile} texels wide, over {MAX_ATLAS_SIDE}: use a smaller {name}")
    if request.view not in views_of(request.method):
        raise RequestError("view", f"{request.view} is not a view of method {request.method!r} "
                                   f"(its views: {', '.join(views_of(request.method))})")


def _check_frame(name: str, position: Vec3, target: Vec3, up: Vec3 | None) -> None:
    forward = [t - p for t, p in zip(target, position, strict=True)]
    if math.hypot(*forward) < 1e-9:
        raise RequestError(f"{name}.target", "must differ from the position")
    if up is not None:
        cross = (
            forward[1] * up[2] - forward[2] * up[1],
            forward[2] * up[0] - forward[0] * up[2],
            forward[0] * up[1] - forward[1] * up[0],
        )
        if math.hypot(*cross) < 1e-9 * max(math.hypot(*up), 1e-30):
            raise RequestError(f"{name}.up", "must not be parallel to the view direction")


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
