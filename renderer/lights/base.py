"""What every light type shares: its views (shadow-map / RSM tiles), its checks, its motion.

A light type is a frozen dataclass deriving :class:`LightType`. It states, as class data, its name,
its shader number (lights.glsl's LIGHT_* defines), its fields (:class:`renderer.fields.Spec`, which
the request, the server's models, the README and the page's sliders are built from) and how many
views it renders; as methods, its defaults from a scene's spot light, its views, its GPU record, its
Mitsuba 3 emitter and how a drag moves and turns it. The shaders branch on its number in
shaders/lights.glsl only (renderer/lights/__init__.py lists the other places that name a type).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from renderer.errors import RequestError
from renderer.fields import Spec
from renderer.maths import look_at, near_far, perspective

Vec3 = tuple[float, float, float]
MAX_COORDINATE = 1.0e6  # metres: beyond this a float32 shader loses the scene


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


class LightType:
    """The interface of a light type (see the module docstring); subclasses are frozen dataclasses."""

    type_name: ClassVar[str]
    kind: ClassVar[int]  # the shaders' number for the type
    fields: ClassVar[dict[str, Spec]]
    view_count: ClassVar[int]
    vectors: ClassVar[tuple[str, ...]]  # the fields checked to be finite and float32-safe
    emission_field: ClassVar[str]  # the RGB field that scales its light: intensity or irradiance
    fields_of_type: ClassVar[tuple[str, ...]]  # the names of `fields`, in order

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.fields_of_type = tuple(cls.fields)

    @property
    def emission(self) -> Vec3:
        """Its RGB intensity (W/sr) or irradiance (W/m^2): what an RSM texel's flux scales with."""
        return getattr(self, self.emission_field)

    @classmethod
    def defaults_from(cls, scene_light: Any) -> dict[str, Any]:
        """What this type takes from the scene's (spot) light for the fields a request leaves out."""
        raise NotImplementedError

    def check(self, name: str = "light") -> None:
        """Raise :class:`RequestError` naming the field for a light that cannot be rendered."""
        check_vectors(name, {key: getattr(self, key) for key in self.vectors})

    def views(self, index: int, bounds: np.ndarray, scale: float | None = None) -> list[LightView]:
        """The light's shadow-map views of the scene box `bounds` (as drawn); `scale`: the scene's own
        size, for the near plane (maths.near_far)."""
        raise NotImplementedError

    def record(self) -> dict[str, Any]:
        """The light's uniform record (lights.glsl): type, position, axis, intensity, cutoff, beam."""
        raise NotImplementedError

    def emitter(self) -> dict[str, Any]:
        """The Mitsuba 3 emitter of the same name and convention (mitsuba imported by the caller)."""
        raise NotImplementedError

    @classmethod
    def moved(cls, fields: dict[str, Any], shift: np.ndarray, drag: tuple[float, float],
              view_forward: np.ndarray | None = None) -> dict[str, Any]:
        """The light's fields after a drag that moves it: `shift` is the drag in the camera's image
        plane as a world vector (metres), `drag` the same drag in fractions of the view height, and
        `view_forward` the camera's (for a light that turns instead, as `aimed`)."""
        raise NotImplementedError

    @classmethod
    def aimed(cls, fields: dict[str, Any], yaw_deg: float, pitch_deg: float,
              view_forward: np.ndarray | None = None) -> dict[str, Any]:
        """The light's fields after a drag that turns it (yaw about world up, pitch about its right, or
        about the right of the view looking along `view_forward`: renderer.maths.turn)."""
        return dict(fields)


def check_vectors(name: str, vectors: dict[str, Vec3]) -> None:
    """Finite, float32-safe components, else an error naming the field."""
    for key, vector in vectors.items():
        for i, value in enumerate(vector):
            if not math.isfinite(value) or abs(value) > MAX_COORDINATE:
                raise RequestError(f"{name}.{key}[{i}]", f"must be finite and within +-{MAX_COORDINATE:g}")


def perspective_view(light: int, position: np.ndarray, forward: np.ndarray, up: np.ndarray, fov_deg: float,
                     bounds: np.ndarray, scale: float | None = None) -> LightView:
    near, far = near_far(position, bounds, scale)
    view_projection = perspective(fov_deg, 1.0, near, far) @ look_at(position, position + forward, up)
    return LightView(light, view_projection, tan_half_fov=math.tan(math.radians(fov_deg) / 2.0),
                     depth_range=(near, far))


def shifted(fields: dict[str, Any], keys: tuple[str, ...], shift: np.ndarray) -> dict[str, Any]:
    """`fields` with each point in `keys` (those present) moved by `shift`."""
    return {**fields, **{key: as_tuple(np.asarray(fields[key], dtype=np.float64) + shift)
                         for key in keys if key in fields}}


def as_tuple(vector: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in vector)

