"""Lights as data: one frozen dataclass per kind, saying what it needs from the passes.

A light knows its own conventions (those of Mitsuba 3's emitters of the same name), checks itself,
and gives the light passes its :class:`LightView` s: the projections its shadow maps and RSMs are
rendered with, one tile of the shadow and RSM atlases each. A spot and a directional light have one
view, a point light six (the faces of a cube, 90 degrees each, which partition every direction).

- ``spot``: radiant intensity I on the axis (W/sr), falloff linear in the angle from 1 at
  ``beam_deg`` to 0 at ``cutoff_deg``; one perspective view of FOV 2 cutoff.
- ``point``: the same intensity I (W/sr) in every direction; six perspective 90-degree views.
- ``directional``: irradiance E (W/m^2) on a surface facing the light, travelling along
  ``direction``; one orthographic view fitted to the scene's bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from renderer.errors import RequestError
from renderer.maths import any_up, look_at, near_far, perspective

Vec3 = tuple[float, float, float]

# Light kinds as the shaders number them (lights.glsl).
SPOT, POINT, DIRECTIONAL = 0, 1, 2
MAX_LIGHTS = 8
VIEWS_PER_LIGHT = {"spot": 1, "point": 6, "directional": 1}
MAX_LIGHT_VIEWS = 6 * MAX_LIGHTS

# Cube faces of a point light, in the order the shaders pick them (lights.glsl: cubeFace): +x, -x,
# +y, -y, +z, -z, each with an up vector perpendicular to it.
CUBE_FACES = (
    ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0)), ((-1.0, 0.0, 0.0), (0.0, -1.0, 0.0)),
    ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), ((0.0, -1.0, 0.0), (0.0, 0.0, -1.0)),
    ((0.0, 0.0, 1.0), (0.0, -1.0, 0.0)), ((0.0, 0.0, -1.0), (0.0, -1.0, 0.0)),
)


@dataclass(frozen=True)
class LightView:
    """One shadow-map / RSM tile of a light.

    ``view_projection`` (4, 4) float64 renders the tile. A perspective view has ``tan_half_fov``
    (a texel of an S-texel tile subtends (2 tan / S)^2 cos^3 alpha sr); an orthographic one
    ``extent`` (the width and height it covers, metres).
    """

    light: int  # index into the frame's lights
    view_projection: np.ndarray = field(compare=False)
    orthographic: bool = False
    tan_half_fov: float = 1.0
    extent: tuple[float, float] = (0.0, 0.0)
    depth_range: tuple[float, float] = (0.0, 1.0)  # near and far, metres (perspective views)


def _perspective_view(light: int, position: np.ndarray, forward: np.ndarray, up: np.ndarray, fov_deg: float,
                      bounds: np.ndarray) -> LightView:
    near, far = near_far(position, bounds)
    view_projection = perspective(fov_deg, 1.0, near, far) @ look_at(position, position + forward, up)
    return LightView(light, view_projection, tan_half_fov=math.tan(math.radians(fov_deg) / 2.0),
                     depth_range=(near, far))


@dataclass(frozen=True)
class SpotLight:
    """A spot light: radiant intensity on the axis (W/sr), linear falloff in the angle between
    ``beam_deg`` (full intensity) and ``cutoff_deg`` (zero). Its shadow map and RSM are square
    perspective views covering the cone (FOV = 2 cutoff)."""

    position: Vec3
    target: Vec3
    intensity: Vec3 = (1.0, 1.0, 1.0)
    cutoff_deg: float = 45.0
    beam_deg: float = 30.0
    type: str = "spot"

    kind: ClassVar[int] = SPOT
    fields_of_type: ClassVar[tuple[str, ...]] = ("position", "target", "intensity", "cutoff_deg", "beam_deg")

    def check(self, name: str = "light") -> None:
        """Raise :class:`RequestError` naming the field for a light that cannot be rendered."""
        check_vectors(name, {"position": self.position, "target": self.target, "intensity": self.intensity})
        if math.dist(self.position, self.target) < 1e-9:
            raise RequestError(f"{name}.target", "must differ from the position")
        if self.beam_deg > self.cutoff_deg:
            raise RequestError(f"{name}.beam_deg", f"must be <= {name}.cutoff_deg ({self.cutoff_deg})")

    @property
    def axis(self) -> np.ndarray:
        axis = np.array(self.target, dtype=np.float64) - np.array(self.position, dtype=np.float64)
        return axis / np.linalg.norm(axis)

    def views(self, index: int, bounds: np.ndarray) -> list[LightView]:
        position = np.array(self.position, dtype=np.float64)
        return [_perspective_view(index, position, self.axis, any_up(self.axis), 2.0 * self.cutoff_deg, bounds)]

    def record(self) -> dict[str, Any]:
        return {"type": SPOT, "position": self.position, "axis": tuple(self.axis.tolist()),
                "intensity": self.intensity, "cutoff": math.radians(self.cutoff_deg),
                "beam": math.radians(self.beam_deg)}


@dataclass(frozen=True)
class PointLight:
    """An isotropic point light: radiant intensity (W/sr) in every direction; six cube-face views."""

    position: Vec3
    intensity: Vec3 = (1.0, 1.0, 1.0)
    type: str = "point"

    kind: ClassVar[int] = POINT
    fields_of_type: ClassVar[tuple[str, ...]] = ("position", "intensity")

    def check(self, name: str = "light") -> None:
        check_vectors(name, {"position": self.position, "intensity": self.intensity})

    def views(self, index: int, bounds: np.ndarray) -> list[LightView]:
        position = np.array(self.position, dtype=np.float64)
        return [_perspective_view(index, position, np.array(f), np.array(u), 90.0, bounds) for f, u in CUBE_FACES]

    def record(self) -> dict[str, Any]:
        return {"type": POINT, "position": self.position, "axis": (0.0, 0.0, 1.0), "intensity": self.intensity,
                "cutoff": math.pi, "beam": math.pi}


@dataclass(frozen=True)
class DirectionalLight:
    """A distant light: irradiance (W/m^2) on a surface facing it, travelling along ``direction``
    (need not be unit length). Its shadow map and RSM are one orthographic view whose rectangle is
    the scene box's projection across the light, and whose depth range is the box's."""

    direction: Vec3
    irradiance: Vec3 = (1.0, 1.0, 1.0)
    type: str = "directional"

    kind: ClassVar[int] = DIRECTIONAL
    fields_of_type: ClassVar[tuple[str, ...]] = ("direction", "irradiance")

    def check(self, name: str = "light") -> None:
        check_vectors(name, {"direction": self.direction, "irradiance": self.irradiance})
        if math.hypot(*self.direction) < 1e-9:
            raise RequestError(f"{name}.direction", "must not be zero")

    @property
    def unit_direction(self) -> np.ndarray:
        direction = np.array(self.direction, dtype=np.float64)
        return direction / np.linalg.norm(direction)

    def views(self, index: int, bounds: np.ndarray) -> list[LightView]:
        forward = self.unit_direction
        centre = (bounds[0] + bounds[1]) / 2.0
        view = look_at(centre - forward, centre, any_up(forward))
        corners = np.array([[bounds[i][0], bounds[j][1], bounds[k][2]] for i in (0, 1) for j in (0, 1)
                            for k in (0, 1)])
        local = (view[:3, :3] @ corners.T).T + view[:3, 3]
        low, high = local.min(axis=0), local.max(axis=0)
        pad = 1e-3 * max(float(np.max(high - low)), 1e-6)  # the box's own faces stay inside the map
        low, high = low - pad, high + pad
        projection = orthographic(low[0], high[0], low[1], high[1], -high[2], -low[2])
        return [LightView(index, projection @ view, orthographic=True,
                          extent=(float(high[0] - low[0]), float(high[1] - low[1])))]

    def record(self) -> dict[str, Any]:
        return {"type": DIRECTIONAL, "position": (0.0, 0.0, 0.0), "axis": tuple(self.unit_direction.tolist()),
                "intensity": self.irradiance, "cutoff": 0.0, "beam": 0.0}


Light = SpotLight | PointLight | DirectionalLight
LIGHT_TYPES: dict[str, type[SpotLight] | type[PointLight] | type[DirectionalLight]] = {
    "spot": SpotLight, "point": PointLight, "directional": DirectionalLight,
}


def light_defaults(kind: str, scene_light: SpotLight) -> dict[str, Any]:
    """What a light of `kind` takes from the scene's (spot) light for the fields a request leaves out:
    a point light its position and intensity; a directional light the spot's axis as its direction and
    the irradiance the spot gives at its target, I / r^2."""
    if kind == "spot":
        return {k: v for k, v in vars(scene_light).items() if k != "type"}
    if kind == "point":
        return {"position": scene_light.position, "intensity": scene_light.intensity}
    distance = math.dist(scene_light.position, scene_light.target)
    return {"direction": tuple((scene_light.axis).tolist()),
            "irradiance": tuple(c / distance**2 for c in scene_light.intensity)}


def make_light(fields: dict[str, Any], scene_light: SpotLight, name: str) -> Light:
    """A light from a request's fields for it (``type`` defaults to the scene light's), missing fields
    from :func:`light_defaults`; a field its type does not have is an error naming it."""
    kind = fields.get("type", scene_light.type)
    light_type = LIGHT_TYPES[kind]
    for key in fields:
        if key != "type" and key not in light_type.fields_of_type:
            raise RequestError(f"{name}.{key}", f"is not a field of a {kind} light (its fields: type, "
                                                f"{', '.join(light_type.fields_of_type)})")
    values = {**light_defaults(kind, scene_light), **{k: v for k, v in fields.items() if k != "type"}}
    light = light_type(**values)  # type: ignore[arg-type]
    light.check(name)
    return light

MAX_COORDINATE = 1.0e6  # metres: beyond this a float32 shader loses the scene


def orthographic(left: float, right: float, bottom: float, top: float, near: float, far: float) -> np.ndarray:
    """OpenGL orthographic projection (4, 4) float64: the box maps to NDC [-1, 1]^3."""
    projection = np.eye(4)
    projection[0, 0], projection[0, 3] = 2.0 / (right - left), -(right + left) / (right - left)
    projection[1, 1], projection[1, 3] = 2.0 / (top - bottom), -(top + bottom) / (top - bottom)
    projection[2, 2], projection[2, 3] = -2.0 / (far - near), -(far + near) / (far - near)
    return projection


def check_vectors(name: str, vectors: dict[str, Vec3]) -> None:
    """Finite, float32-safe components, else an error naming the field."""
    for key, vector in vectors.items():
        for i, value in enumerate(vector):
            if not math.isfinite(value) or abs(value) > MAX_COORDINATE:
                raise RequestError(f"{name}.{key}[{i}]", f"must be finite and within +-{MAX_COORDINATE:g}")
