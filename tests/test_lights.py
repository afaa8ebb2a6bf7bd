"""Point, directional and several lights: direct light and RSM flux against formulas, the VPL budget
shared by flux, and linearity over lights (llvmpipe)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import plane_scene

from renderer.request import RequestError, parse_request
from renderer.scenes import load_scene

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def render(renderer, lights, **fields):
    data = {"scene": "plane_lights", "width": 64, "height": 64, "vpl_count": 64, "point_count": 1000,
            "ism_size": 32, "lights": lights, **fields}
    return renderer.render(parse_request(data))


@pytest.fixture()
def plane(renderer):
    # 2 x 2 m floor under the camera at 3 m; lights above it.
    renderer.add_scene("plane_lights", plane_scene(albedo=(0.6, 0.4, 0.2), half_size=1.0))
    return renderer


def floor_solid_angle(x: float, height: float, z: float, half_size: float = 1.0) -> float:
    """Solid angle of the floor square [-s, s]^2 seen from (x, height, z): the sum over the four
    rectangles with a corner under the point, each arcsin(ab / sqrt((a^2 + h^2)(b^2 + h^2)))."""
    total = 0.0
    for a in (half_size - x, half_size + x):
        for b in (half_size - z, half_size + z):
            total += math.asin(a * b / math.sqrt((a * a + height**2) * (b * b + height**2)))
    return total


def test_point_light_direct_matches_the_formula_and_its_rsm_covers_every_direction(plane):
    intensity, height = (3.0, 2.0, 1.0), 0.7
    result = render(plane, [{"type": "point", "position": [0.1, height, -0.05], "intensity": list(intensity)}],
                    view="direct", shadow_map_size=512)
    position = plane.read_slot("gbuffer.position")
    mask = position[..., 3] > 0
    to_light = np.array([0.1, height, -0.05]) - position[..., :3].astype(np.float64)
    r2 = np.sum(to_light**2, axis=-1)
    expected = np.array((0.6, 0.4, 0.2)) / math.pi * np.array(intensity) * (to_light[..., 1] / r2**1.5)[..., None]
    np.testing.assert_allclose(result.linear[mask], expected[mask], rtol=3e-3, atol=1e-6)
    # Six cube-face tiles: the floor's texels, over whichever faces see it, hold I times its solid angle.
    render(plane, [{"type": "point", "position": [0.1, height, -0.05], "intensity": list(intensity)}])
    assert plane.pipeline.layout.light_views == 6
    flux = plane.read_slot("rsm.flux")[..., :3].astype(np.float64).sum(axis=(0, 1))
    expected_flux = np.array((0.6, 0.4, 0.2)) * np.array(intensity) * floor_solid_angle(0.1, height, -0.05)
    np.testing.assert_allclose(flux, expected_flux, rtol=3e-3)


def test_directional_light_direct_and_rsm_flux(plane):
    irradiance, direction = (2.0, 1.0, 0.5), np.array([0.3, -1.0, 0.2])
    result = render(plane, [{"type": "directional", "direction": direction.tolist(),
                             "irradiance": list(irradiance)}], view="direct")
    render(plane, [{"type": "directional", "direction": direction.tolist(), "irradiance": list(irradiance)}])
    cos = -direction[1] / np.linalg.norm(direction)
    position = plane.read_slot("gbuffer.position")
    mask = position[..., 3] > 0
    expected = np.array((0.6, 0.4, 0.2)) / math.pi * np.array(irradiance) * cos
    np.testing.assert_allclose(result.linear[mask], np.broadcast_to(expected, result.linear[mask].shape), rtol=2e-3)
    # The floor intercepts E times its area projected across the light.
    flux = plane.read_slot("rsm.flux")[..., :3].astype(np.float64).sum(axis=(0, 1))
    np.testing.assert_allclose(flux, np.array((0.6, 0.4, 0.2)) * np.array(irradiance) * 4.0 * cos, rtol=3e-3)


def test_several_lights_add_up_and_share_the_vpl_budget_by_flux(plane):
    spot = {"type": "spot", "position": [0.0, 1.0, 0.0], "target": [0.0, 0.0, 0.0], "intensity": [2.0, 2.0, 2.0],
            "cutoff_deg": 40.0, "beam_deg": 30.0}
    point = {"type": "point", "position": [0.5, 0.6, 0.3], "intensity": [1.0, 0.5, 0.5]}
    sun = {"type": "directional", "direction": [-0.2, -1.0, 0.1], "irradiance": [0.5, 0.5, 1.0]}
    lights = [spot, point, sun]
    alone = [render(plane, [light], view="final", vpl_count=128).linear for light in lights]
    together = render(plane, lights, view="direct", vpl_count=128).linear
    alone_direct = [render(plane, [light], view="direct").linear for light in lights]
    np.testing.assert_allclose(together, sum(alone_direct), rtol=1e-4, atol=1e-7)
    combined = render(plane, lights, view="final", vpl_count=128)
    assert combined.linear.mean() == pytest.approx(sum(a.mean() for a in alone), rel=0.02)
    # The composition shades direct light itself (shaders/direct.glsl), a point light's cube faces
    # included: final - indirect is the direct pass's image.
    indirect = render(plane, lights, view="indirect", vpl_count=128).linear
    direct_128 = render(plane, lights, view="direct", vpl_count=128).linear
    np.testing.assert_allclose(combined.linear - indirect, direct_128, rtol=1e-5, atol=1e-6)
    # Each VPL carries 1 / N of the RSM's luminance flux, so each light gets VPLs in proportion to
    # its share of the reflected flux; every VPL's flux is that of one light's tile.
    rsm = plane.read_slot("rsm.flux")[..., :3].astype(np.float64)
    vpls = plane.read_vpls()
    np.testing.assert_allclose(vpls["flux"].astype(np.float64).sum(axis=0), rsm.sum(axis=(0, 1)), rtol=1e-4)
    tiles = plane.pipeline.layout.light_tiles_per_row
    size = plane.pipeline.layout.rsm_size
    views_of_light = [[0], list(range(1, 7)), [7]]
    shares = []
    for views in views_of_light:
        flux = sum((rsm[::-1][(v // tiles) * size:(v // tiles + 1) * size, (v % tiles) * size:(v % tiles + 1) * size]
                    @ LUMINANCE).sum() for v in views)
        shares.append(flux / (rsm @ LUMINANCE).sum())
    assert sum(shares) == pytest.approx(1.0, rel=1e-6)
    assert min(shares) > 0.05


def test_lights_requests_are_validated_naming_the_field():
    scene = load_scene("cornell_box")
    cases = [
        ({"lights": [{"type": "point", "cutoff_deg": 30}]}, "lights[0].cutoff_deg"),
        ({"lights": [{"type": "directional", "direction": [0, 0, 0]}]}, "lights[0].direction"),
        ({"lights": [{}] * 9}, "lights"),
        ({"lights": []}, "lights"),
        ({"lights": {"type": "spot"}}, "lights"),
        ({"light": {"intensity": [1, 1, 1]}, "lights": [{}]}, "lights"),
        ({"lights": [{}, {"type": "laser"}]}, "lights[1].type"),
        ({"lights": [{"type": "point"}] * 8, "shadow_map_size": 4096}, "shadow_map_size"),
    ]
    for body, field in cases:
        with pytest.raises(RequestError) as error:
            parse_request(body).resolve_lights(scene.default_light)
        assert error.value.field == field, (body, str(error.value))


def test_a_light_takes_missing_fields_from_the_scene_light():
    scene = load_scene("cornell_box")
    spot = scene.default_light
    point, sun = parse_request({"lights": [{"type": "point"}, {"type": "directional"}]}).resolve_lights(spot)
    assert point.position == spot.position and point.intensity == spot.intensity
    distance = math.dist(spot.position, spot.target)
    assert np.allclose(sun.irradiance, np.array(spot.intensity) / distance**2)
    assert np.allclose(sun.unit_direction, spot.axis)
