"""A spot light: radiant intensity I on the axis (W/sr), falloff linear in the angle from 1 at
``beam_deg`` to 0 at ``cutoff_deg`` (Mitsuba 3's ``spot``); one perspective view of FOV 2 cutoff."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from renderer.errors import RequestError
from renderer.fields import Slider, Spec
from renderer.lights.base import LightType, LightView, Vec3, as_tuple, perspective_view, shifted
from renderer.maths import any_up, turn

SPOT = 0


@dataclass(frozen=True)
class SpotLight(LightType):
    position: Vec3
    target: Vec3
    intensity: Vec3 = (1.0, 1.0, 1.0)
    cutoff_deg: float = 45.0
    beam_deg: float = 30.0
    type: str = "spot"

    type_name: ClassVar[str] = "spot"
    kind: ClassVar[int] = SPOT
    emission_field: ClassVar[str] = "intensity"
    view_count: ClassVar[int] = 1
    vectors: ClassVar[tuple[str, ...]] = ("position", "target", "intensity")
    fields: ClassVar[dict[str, Spec]] = {
        "position": Spec("vec3", None, "light position (default: the scene's light)", unit="m"),
        "target": Spec("vec3", None, "point the axis aims at", unit="m"),
        "intensity": Spec("vec3", None, "radiant intensity on the axis, RGB", 0.0, 1.0e6, unit="W/sr",
                          slider=Slider("log", 1e-2, 1e6)),
        "cutoff_deg": Spec("float", None, "half-angle where the falloff reaches 0", 1.0, 89.0, unit="°",
                           slider=Slider("linear", 5.0, 89.0, 1.0)),
        "beam_deg": Spec("float", None, "half-angle of full intensity (<= cutoff_deg)", 0.0, 89.0, unit="°",
                         slider=Slider("linear", 0.0, 89.0, 1.0, at_most="cutoff_deg")),
    }

    @classmethod
    def defaults_from(cls, scene_light: Any) -> dict[str, Any]:
        return {key: getattr(scene_light, key) for key in cls.fields}

    def check(self, name: str = "light") -> None:
        super().check(name)
        if math.dist(self.position, self.target) < 1e-9:
            raise RequestError(f"{name}.target", "must differ from the position")
        if self.beam_deg > self.cutoff_deg:
            raise RequestError(f"{name}.beam_deg", f"must be <= {name}.cutoff_deg ({self.cutoff_deg})")

    @property
    def axis(self) -> np.ndarray:
        axis = np.array(self.target, dtype=np.float64) - np.array(self.position, dtype=np.float64)
        return axis / np.linalg.norm(axis)

    def views(self, index: int, bounds: np.ndarray, scale: float | None = None) -> list[LightView]:
        position = np.array(self.position, dtype=np.float64)
        return [perspective_view(index, position, self.axis, any_up(self.axis), 2.0 * self.cutoff_deg, bounds,
                                 scale)]

    def record(self) -> dict[str, Any]:
        return {"type": SPOT, "position": self.position, "axis": tuple(self.axis.tolist()),
                "intensity": self.intensity, "cutoff": math.radians(self.cutoff_deg),
                "beam": math.radians(self.beam_deg)}

    def emitter(self) -> dict[str, Any]:
        import mitsuba as mi

        return {"type": "spot", "intensity": {"type": "rgb", "value": list(self.intensity)},
                "cutoff_angle": self.cutoff_deg, "beam_width": self.beam_deg,
                "to_world": mi.ScalarTransform4f().look_at(origin=list(self.position), target=list(self.target),
                                                           up=any_up(self.axis).tolist())}

    @classmethod
    def moved(cls, fields: dict[str, Any], shift: np.ndarray, drag: tuple[float, float],
              view_forward: np.ndarray | None = None) -> dict[str, Any]:
        """Position and aim point move together (like a camera pan)."""
        return shifted(fields, ("position", "target"), shift)

    @classmethod
    def aimed(cls, fields: dict[str, Any], yaw_deg: float, pitch_deg: float,
              view_forward: np.ndarray | None = None) -> dict[str, Any]:
        """The axis turns about the position."""
        if "target" not in fields:
            return dict(fields)
        position = np.asarray(fields["position"], dtype=np.float64)
        axis = np.asarray(fields["target"], dtype=np.float64) - position
        return {**fields, "target": as_tuple(position + turn(axis, yaw_deg, pitch_deg, view_forward))}
