"""Lights as data: one frozen dataclass per kind, saying what it needs from the passes.

A light knows its own conventions (those of Mitsuba 3's emitters of the same name), checks itself,
and gives the passes a :class:`LightView`: the projection its shadow map and RSM are rendered with,
and the uniforms of its shading functions. Today there is the spot light of the method; a new kind
adds a class here and its shadow-map projection, not an edit to every pass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from renderer.errors import RequestError
from renderer.maths import any_up, look_at, near_far, perspective

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class LightView:
    """What the light passes need of one light in one frame.

    ``view_projection`` (4, 4) float64 renders its shadow map and RSM; ``uniforms`` feed spot.glsl.
    """

    view_projection: np.ndarray = field(compare=False)
    axis: np.ndarray = field(compare=False)
    tan_half_fov: float
    uniforms: dict[str, Any] = field(compare=False)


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

    kind: ClassVar[str] = "spot"
    shadow_projection: ClassVar[str] = "perspective"

    def check(self, name: str = "light") -> None:
        """Raise :class:`RequestError` naming the field for a light that cannot be rendered."""
        check_vectors(name, {"position": self.position, "target": self.target, "intensity": self.intensity})
        if math.dist(self.position, self.target) < 1e-9:
            raise RequestError(f"{name}.target", "must differ from the position")
        if self.beam_deg > self.cutoff_deg:
            raise RequestError(f"{name}.beam_deg", f"must be <= {name}.cutoff_deg ({self.cutoff_deg})")

    def view(self, bounds: np.ndarray) -> LightView:
        """The light's shadow-map/RSM projection for a scene with these (2, 3) bounds."""
        position = np.array(self.position, dtype=np.float64)
        axis = np.array(self.target, dtype=np.float64) - position
        axis /= np.linalg.norm(axis)
        near, far = near_far(position, bounds)
        view_projection = perspective(2.0 * self.cutoff_deg, 1.0, near, far) @ look_at(
            position, position + axis, any_up(axis)
        )
        uniforms = {
            "uLightPosition": tuple(self.position),
            "uLightAxis": tuple(axis.tolist()),
            "uLightIntensity": tuple(self.intensity),
            "uLightCutoff": math.radians(self.cutoff_deg),
            "uLightBeam": math.radians(self.beam_deg),
        }
        return LightView(view_projection, axis, math.tan(math.radians(self.cutoff_deg)), uniforms)


Light = SpotLight  # the union of the light kinds, as they are added
LIGHT_TYPES: dict[str, type[SpotLight]] = {"spot": SpotLight}

MAX_COORDINATE = 1.0e6  # metres: beyond this a float32 shader loses the scene


def check_vectors(name: str, vectors: dict[str, Vec3]) -> None:
    """Finite, float32-safe components, else an error naming the field."""
    for key, vector in vectors.items():
        for i, value in enumerate(vector):
            if not math.isfinite(value) or abs(value) > MAX_COORDINATE:
                raise RequestError(f"{name}.{key}[{i}]", f"must be finite and within +-{MAX_COORDINATE:g}")
