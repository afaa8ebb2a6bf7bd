"""Hand-set default views of the real scenes (the Cornell box OBJs, Sibenik, Sponza) by file stem, with
their credits: a scene file without a preset gets a camera, a light and an exposure derived from its
bounding box (:func:`derived_view`), within the request's bounds for any scale and shape."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from renderer.camera import Camera
from renderer.lights import SpotLight

FLAT = 0.05  # an axis whose extent is under this fraction of the diagonal is the normal of a flat scene
MAX_INTENSITY = SpotLight.fields["intensity"].hi or 1.0e6
MAX_EXPOSURE = 20.0


@dataclass(frozen=True)
class ScenePreset:
    camera: Camera
    light: SpotLight
    credits: str
    exposure: float = 0.0
    # Named lights the page offers beside the scene's spot: a request's ``lights`` entry each.
    light_presets: dict[str, dict[str, Any]] = field(default_factory=dict)
    # Request fields that go with a named light: the page sends them with it, and with another preset
    # what they were before (web/js/presets.js).
    preset_settings: dict[str, dict[str, Any]] = field(default_factory=dict)


SCENE_PRESETS = {
    "cornellbox-original": ScenePreset(
        Camera((0.0, 1.0, 3.4), (0.0, 1.0, 0.0), fov_y=39.3),
        SpotLight((0.0, 1.9, 0.0), (-0.05, 0.0, 0.1), (3.0, 3.0, 3.0), 60.0, 40.0),
        "Cornell box OBJ by Guedis Cardenas and Morgan McGuire (Williams College, 2011), public domain",
    ),
    # A lower box than the Original's (its ceiling at 1.59, not 1.99): the light under it, framed the same.
    "cornellbox-sphere": ScenePreset(
        Camera((0.0, 0.795, 3.4), (0.0, 0.795, 0.0), fov_y=39.3),
        SpotLight((0.0, 1.5, 0.0), (-0.05, 0.0, 0.1), (3.0, 3.0, 3.0), 60.0, 40.0),
        "Cornell box OBJ by Guedis Cardenas and Morgan McGuire (Williams College, 2011), public domain",
    ),
    "sibenik": ScenePreset(
        Camera((-17.5, -11.0, 0.0), (0.0, -9.0, 0.0), fov_y=60.0),
        # A wide spot over the nave floor near the crossing: the apse and the vaults above are lit only by
        # the floor's bounce. Indirect is 31% of the final image's mean in Mitsuba (32% here; the spot
        # aimed down the nave before: 21%).
        SpotLight((8.0, -6.0, 0.0), (8.0, -13.5, 0.0), (200.0, 200.0, 200.0), 80.0, 60.0),
        "Sibenik cathedral by Marko Dabrovic (RNA.HR), holes corrected by Kenzie Lamar, textures by "
        "Morgan McGuire (non-commercial use)",
        exposure=1.5,
        # The sun 35 degrees up in the south: through the clerestory windows onto the north wall and the
        # floor, the rest of the nave lit by their bounce (ISM indirect 1.11x Mitsuba's at 128x128, 1024
        # VPLs; its ISMs leaked 1.57x before each took its near points from the Morton order). At the
        # scene's exposure, 80 W/m^2 shows the nave in the bounce light (at 20, 65% of a 320x320 frame's
        # pixels were under 20 of 255, the sunlit patches 0.7% white; at 80, 37% and 1.6%).
        light_presets={"sun": {"type": "directional", "direction": [0.0, -0.574, 0.819],
                               "irradiance": [80.0, 80.0, 80.0]}},
        # The sun's equal-flux VPLs land mostly on the sunlit roof, outside: one frame of 256 left 54% of
        # the nave black (seed 0), drawn toward the view 1.9% (renderer/passes/vpl.py).
        preset_settings={"sun": {"vpl_sampling": "view"}},
    ),
    "sponza": ScenePreset(
        Camera((-13.0, 2.0, 0.0), (0.0, 3.5, 0.0), fov_y=60.0),
        SpotLight((8.0, 12.0, 0.5), (-2.0, 0.0, 0.0), (300.0, 300.0, 300.0), 45.0, 30.0),
        "Sponza atrium by Marko Dabrovic",
    ),
}


def scene_presets(scene_name: str, default_light: SpotLight) -> dict[str, Any]:
    """What a scene (by its file stem) offers, as its defaults and frames carry it: ``light_presets``,
    its default light as "default" then the preset's named ones (a sun in Sibenik), each a request's
    ``lights`` entry, and ``light_preset_settings``, the request fields some of them go with."""
    preset = SCENE_PRESETS.get(scene_name.lower())
    lights, settings = (preset.light_presets, preset.preset_settings) if preset else ({}, {})
    return {"light_presets": {"default": asdict(default_light), **lights},
            "light_preset_settings": {name: dict(fields) for name, fields in settings.items()}}


def derived_view(positions: np.ndarray) -> tuple[Camera, SpotLight, float]:
    """A camera, spot light and exposure (stops) for triangles (T, 3, 3) of any scale and shape.

    A scene with depth on every axis: the view from the +z side of its box, the spot above its centre
    aimed down (as in a room). A flat scene (a floor, a wall, a quad): both face it along its normal
    from the side its triangles face, so neither lies in its plane. The intensity grows with the
    diagonal squared (the same irradiance at any scale) up to the field's bound; the exposure makes up
    what the bound cut.
    """
    corners = positions.reshape(-1, 3).astype(np.float64)
    low, high = corners.min(axis=0), corners.max(axis=0)
    centre, size = (low + high) / 2, high - low
    diagonal = max(float(np.linalg.norm(size)), 1e-6)
    thin = int(np.argmin(size))
    if size[thin] >= FLAT * diagonal:
        eye = centre + np.array([0.0, 0.1 * size[1], 0.5 * size[2] + 1.2 * max(size[0], size[1])])
        camera = Camera(_point(eye), _point(centre), fov_y=50.0)
        light_position, light_target = centre + [0.0, 0.45 * size[1], 0.0], centre - [0.0, size[1], 0.0]
    else:
        normal = np.zeros(3)
        normal[thin] = 1.0 if _facing(positions, thin) >= 0 else -1.0
        up = np.array([0.0, 0.0, -normal[thin]]) if thin == 1 else np.array([0.0, 1.0, 0.0])
        distance = 0.55 * float(size.max()) / math.tan(math.radians(25.0)) + size[thin]
        camera = Camera(_point(centre + normal * distance), _point(centre), _point(up), fov_y=50.0)
        light_position, light_target = centre + normal * 0.5 * diagonal, centre
    power = diagonal**2
    intensity = min(power, MAX_INTENSITY)
    exposure = min(math.log2(power / intensity), MAX_EXPOSURE)
    light = SpotLight(_point(light_position), _point(light_target), (intensity,) * 3, 60.0, 45.0)
    return camera, light, round(exposure, 3)


def _facing(positions: np.ndarray, axis: int) -> float:
    """The area-weighted normal of the triangles along `axis` (which side of a flat scene they face)."""
    p = positions.astype(np.float64)
    return float(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])[:, axis].sum())


def _point(vector: np.ndarray) -> tuple[float, float, float]:
    return (float(vector[0]), float(vector[1]), float(vector[2]))
