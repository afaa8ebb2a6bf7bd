"""A distant light: irradiance E (W/m^2) on a surface facing it, travelling along ``direction``
(need not be unit length; Mitsuba 3's ``directional``). Its shadow map and RSM are one orthographic
view whose rectangle is the scene box's projection across the light, and whose depth range is the
box's."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from renderer.errors import RequestError
from renderer.fields import Slider, Spec
from renderer.lights.base import LightType, LightView, Vec3, as_tuple
from renderer.maths import any_up, look_at, turn

DIRECTIONAL = 2
DRAG_DEGREES = 90.0  # a drag across the view height turns a sun by this much (it has no position to move)


@dataclass(frozen=True)
class DirectionalLight(LightType):
    direction: Vec3
    irradiance: Vec3 = (1.0, 1.0, 1.0)
    type: str = "directional"

    type_name: ClassVar[str] = "directional"
    kind: ClassVar[int] = DIRECTIONAL
    emission_field: ClassVar[str] = "irradiance"
    view_count: ClassVar[int] = 1
    vectors: ClassVar[tuple[str, ...]] = ("direction", "irradiance")
    fields: ClassVar[dict[str, Spec]] = {
        "direction": Spec("vec3", None, "the direction the light travels (default: the scene spot's axis)"),
        "irradiance": Spec("vec3", None, "RGB irradiance on a surface facing the light (default: the scene "
                           "spot's at its target)", 0.0, 1.0e6, unit="W/m²", slider=Slider("log", 1e-2, 1e6)),
    }

    @classmethod
    def defaults_from(cls, scene_light: Any) -> dict[str, Any]:
        """The spot's axis as the direction and the irradiance it gives at its target, I / r^2."""
        distance = math.dist(scene_light.position, scene_light.target)
        return {"direction": tuple(scene_light.axis.tolist()),
                "irradiance": tuple(c / distance**2 for c in scene_light.intensity)}

    def check(self, name: str = "light") -> None:
        super().check(name)
        if math.hypot(*self.direction) < 1e-9:
            raise RequestError(f"{name}.direction", "must not be zero")

    @property
    def unit_direction(self) -> np.ndarray:
        direction = np.array(self.direction, dtype=np.float64)
        return direction / np.linalg.norm(direction)

    def views(self, index: int, bounds: np.ndarray, scale: float | None = None) -> list[LightView]:
        # Orthographic, fitted to the box: no near plane to keep in front of anything.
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

    def emitter(self) -> dict[str, Any]:
        return {"type": "directional", "direction": list(self.unit_direction),
                "irradiance": {"type": "rgb", "value": list(self.irradiance)}}

    @classmethod
    def moved(cls, fields: dict[str, Any], shift: np.ndarray, drag: tuple[float, float],
              view_forward: np.ndarray | None = None) -> dict[str, Any]:
        """A sun has no position: a drag that would move it turns it as seen on screen (right turns it
        right; about its own right axis, a sun straight down had none, so a drag up did nothing)."""
        return cls.aimed(fields, drag[0] * DRAG_DEGREES, -drag[1] * DRAG_DEGREES, view_forward)

    @classmethod
    def aimed(cls, fields: dict[str, Any], yaw_deg: float, pitch_deg: float,
              view_forward: np.ndarray | None = None) -> dict[str, Any]:
        direction = np.asarray(fields["direction"], dtype=np.float64)
        return {**fields, "direction": as_tuple(turn(direction, yaw_deg, pitch_deg, view_forward))}


def orthographic(left: float, right: float, bottom: float, top: float, near: float, far: float) -> np.ndarray:
    """OpenGL orthographic projection (4, 4) float64: the box maps to NDC [-1, 1]^3."""
    projection = np.eye(4)
    projection[0, 0], projection[0, 3] = 2.0 / (right - left), -(right + left) / (right - left)
    projection[1, 1], projection[1, 3] = 2.0 / (top - bottom), -(top + bottom) / (top - bottom)
    projection[2, 2], projection[2, 3] = -2.0 / (far - near), -(far + near) / (far - near)
    return projection
