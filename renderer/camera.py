"""The camera: its request fields and the checks that make a view renderable."""

from __future__ import annotations

import math
from dataclasses import dataclass

from renderer.errors import RequestError
from renderer.fields import Spec
from renderer.lights import check_vectors

Vec3 = tuple[float, float, float]

CAMERA_FIELDS: dict[str, Spec] = {
    "position": Spec("vec3", None, "eye position in metres (default: the scene's camera)"),
    "target": Spec("vec3", None, "point looked at, metres"),
    "up": Spec("vec3", None, "up direction (need not be unit length)"),
    "fov_y": Spec("float", None, "vertical field of view, degrees", 1.0, 170.0),
}


@dataclass(frozen=True)
class Camera:
    position: Vec3
    target: Vec3
    up: Vec3 = (0.0, 1.0, 0.0)
    fov_y: float = 45.0

    def check(self, name: str = "camera") -> None:
        """Finite coordinates, a target apart from the eye and an up not along the view."""
        check_vectors(name, {"position": self.position, "target": self.target, "up": self.up})
        check_frame(name, self.position, self.target, self.up)


def check_frame(name: str, position: Vec3, target: Vec3, up: Vec3 | None) -> None:
    forward = [t - p for t, p in zip(target, position, strict=True)]
    if math.hypot(*forward) < 1e-9:
        raise RequestError(f"{name}.target", "must differ from the position")
    if up is not None:
        cross = (
            forward[1] * up[2] - forward[2] * up[1],
            forward[2] * up[0] - forward[0] * up[2],
            forward[0] * up[1] - forward[1] * up[0],
        )
        if math.hypot(*up) < 1e-9:
            raise RequestError(f"{name}.up", "must not be zero")
        if math.hypot(*cross) < 1e-9 * math.hypot(*up):
            raise RequestError(f"{name}.up", "must not be parallel to the view direction")
