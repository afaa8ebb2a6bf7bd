"""An isotropic point light: the same radiant intensity I (W/sr) in every direction (Mitsuba 3's
``point``); six perspective 90-degree views, the faces of a cube, which partition every direction."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from renderer.fields import Slider, Spec
from renderer.lights.base import LightType, LightView, Vec3, perspective_view, shifted

POINT = 1

# Cube faces, in the order the shaders pick them (lights.glsl: cubeFace): +x, -x, +y, -y, +z, -z,
# each with an up vector perpendicular to it.
CUBE_FACES = (
    ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0)), ((-1.0, 0.0, 0.0), (0.0, -1.0, 0.0)),
    ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), ((0.0, -1.0, 0.0), (0.0, 0.0, -1.0)),
    ((0.0, 0.0, 1.0), (0.0, -1.0, 0.0)), ((0.0, 0.0, -1.0), (0.0, -1.0, 0.0)),
)


@dataclass(frozen=True)
class PointLight(LightType):
    position: Vec3
    intensity: Vec3 = (1.0, 1.0, 1.0)
    type: str = "point"

    type_name: ClassVar[str] = "point"
    kind: ClassVar[int] = POINT
    emission_field: ClassVar[str] = "intensity"
    view_count: ClassVar[int] = len(CUBE_FACES)
    vectors: ClassVar[tuple[str, ...]] = ("position", "intensity")
    fields: ClassVar[dict[str, Spec]] = {
        "position": Spec("vec3", None, "light position (default: the scene's light)", unit="m"),
        "intensity": Spec("vec3", None, "radiant intensity in every direction, RGB", 0.0, 1.0e6, unit="W/sr",
                          slider=Slider("log", 1e-2, 1e6)),
    }

    @classmethod
    def defaults_from(cls, scene_light: Any) -> dict[str, Any]:
        return {"position": scene_light.position, "intensity": scene_light.intensity}

    def views(self, index: int, bounds: np.ndarray, scale: float | None = None) -> list[LightView]:
        position = np.array(self.position, dtype=np.float64)
        return [perspective_view(index, position, np.array(f), np.array(u), 90.0, bounds, scale)
                for f, u in CUBE_FACES]

    def record(self) -> dict[str, Any]:
        return {"type": POINT, "position": self.position, "axis": (0.0, 0.0, 1.0), "intensity": self.intensity,
                "cutoff": math.pi, "beam": math.pi}

    def emitter(self) -> dict[str, Any]:
        return {"type": "point", "position": list(self.position),
                "intensity": {"type": "rgb", "value": list(self.intensity)}}

    @classmethod
    def moved(cls, fields: dict[str, Any], shift: np.ndarray, drag: tuple[float, float],
              view_forward: np.ndarray | None = None) -> dict[str, Any]:
        """The position moves; a point light shines everywhere, so aiming it changes nothing."""
        return shifted(fields, ("position",), shift)
