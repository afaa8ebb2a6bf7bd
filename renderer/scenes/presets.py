"""Hand-set default views of the real scenes (the Cornell box OBJs, Sibenik, Sponza) by file stem, with
their credits: a scene file without a preset gets a camera and light placed from its bounding box."""

from __future__ import annotations

from dataclasses import dataclass

from renderer.camera import Camera
from renderer.lights import SpotLight


@dataclass(frozen=True)
class ScenePreset:
    camera: Camera
    light: SpotLight
    credits: str
    exposure: float = 0.0


SCENE_PRESETS = {
    "cornellbox-original": ScenePreset(
        Camera((0.0, 1.0, 3.4), (0.0, 1.0, 0.0), fov_y=39.3),
        SpotLight((0.0, 1.9, 0.0), (-0.05, 0.0, 0.1), (3.0, 3.0, 3.0), 60.0, 40.0),
        "Cornell box OBJ by Guedis Cardenas and Morgan McGuire (Williams College, 2011), public domain",
    ),
    "cornellbox-sphere": ScenePreset(
        Camera((0.0, 1.0, 3.4), (0.0, 1.0, 0.0), fov_y=39.3),
        SpotLight((0.0, 1.9, 0.0), (-0.05, 0.0, 0.1), (3.0, 3.0, 3.0), 60.0, 40.0),
        "Cornell box OBJ by Guedis Cardenas and Morgan McGuire (Williams College, 2011), public domain",
    ),
    "sibenik": ScenePreset(
        Camera((-17.5, -11.0, 0.0), (0.0, -9.0, 0.0), fov_y=60.0),
        # A wide spot over the nave floor near the crossing: the apse and the vaults above are lit only by
        # the floor's bounce. Indirect is 31% of the final image's mean in Mitsuba (32% here; the spot
        # aimed down the nave before: 21%). Sunlight from outside through the windows would show more
        # (76%) but leaks through the one-sided roof in the ISMs (3.4x Mitsuba's indirect), so not that.
        SpotLight((8.0, -6.0, 0.0), (8.0, -13.5, 0.0), (200.0, 200.0, 200.0), 80.0, 60.0),
        "Sibenik cathedral by Marko Dabrovic (RNA.HR), holes corrected by Kenzie Lamar, textures by "
        "Morgan McGuire (non-commercial use)",
        exposure=1.5,
    ),
    "sponza": ScenePreset(
        Camera((-13.0, 2.0, 0.0), (0.0, 3.5, 0.0), fov_y=60.0),
        SpotLight((8.0, 12.0, 0.5), (-2.0, 0.0, 0.0), (300.0, 300.0, 300.0), 45.0, 30.0),
        "Sponza atrium by Marko Dabrovic",
    ),
}
