"""The Mitsuba 3 reference: the conversion against the analytic direct light, and the rasteriser's
direct light against Mitsuba's. Small frames, few samples per pixel; skipped only where Mitsuba 3 is
not installed (CI installs the extra)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import plane_scene

from renderer.metrics import compare, relative_rmse
from renderer.reference import cache_key, cached_components, mitsuba_installed, render_components
from renderer.request import parse_request

pytestmark = pytest.mark.skipif(not mitsuba_installed(), reason="Mitsuba 3 is not installed (extra 'reference')")


def analytic_direct(position: np.ndarray, albedo, intensity, height, cutoff, beam) -> np.ndarray:
    """L0 = rho / pi * I f(theta) cos / r^2 for the plane scene's spot straight above the origin."""
    to_light = np.array([0.0, height, 0.0]) - position
    r2 = np.sum(to_light**2, axis=-1)
    cosine = to_light[..., 1] / np.sqrt(r2)
    theta = np.arccos(np.clip(cosine, -1, 1))
    c, b = math.radians(cutoff), math.radians(beam)
    falloff = np.clip((c - theta) / (c - b), 0.0, 1.0)
    return np.asarray(albedo) / math.pi * np.asarray(intensity) * (falloff * cosine / r2)[..., None]


def test_mitsubas_spot_on_a_plane_matches_the_analytic_direct_light(renderer):
    """The conversion: camera, spot convention and units. Tolerance: the mean within 2% and the 4x-box
    relative RMSE under 0.05 at 64 spp (the reference's own noise at this size is about 0.02)."""
    albedo, intensity, height, cutoff, beam = (0.6, 0.4, 0.2), (3.0, 2.0, 1.0), 1.0, 50.0, 30.0
    scene = plane_scene(albedo=albedo, light_height=height, cutoff=cutoff, beam=beam, intensity=intensity)
    request = parse_request({"width": 64, "height": 64, "reference_spp": 64})
    reference = render_components(request, scene)["direct"]
    renderer.add_scene("plane_reference", scene)
    renderer.render(parse_request({"scene": "plane_reference", "width": 64, "height": 64, "vpl_count": 16,
                                   "point_count": 1000, "view": "gbuffer.position"}))
    position = renderer.read_slot("gbuffer.position")[..., :3].astype(np.float64)
    expected = analytic_direct(position, albedo, intensity, height, cutoff, beam)
    assert expected.max() > 0.1
    assert reference.mean() == pytest.approx(expected.mean(), rel=0.02)
    assert relative_rmse(reference, expected, box=4) < 0.05


def test_mitsubas_point_and_directional_lights_match_ours_on_a_plane(renderer):
    """The point and directional conventions (Mitsuba's `point` intensity, `directional` irradiance)
    against the rasteriser's direct light, itself checked against the formulas (test_lights.py). At
    16 samples and 64 spp: mean within 2%, 4x-box relative RMSE under 0.05."""
    scene = plane_scene(albedo=(0.6, 0.4, 0.2), half_size=1.0)
    lights = [{"type": "point", "position": [0.2, 0.8, 0.0], "intensity": [2.0, 1.0, 1.0]},
              {"type": "directional", "direction": [0.3, -1.0, 0.2], "irradiance": [0.5, 0.5, 1.0]}]
    request = parse_request({"scene": "plane_reference_lights", "width": 64, "height": 64, "lights": lights,
                             "reference_spp": 64, "samples": 16, "view": "direct", "vpl_count": 16,
                             "point_count": 1000})
    reference = render_components(request, scene)["direct"]
    renderer.add_scene("plane_reference_lights", scene)
    metrics = compare(renderer.render(request).linear, reference)
    print(f"\npoint + directional vs Mitsuba (64x64, 16 samples, 64 spp): {metrics}")
    assert metrics["mean_ratio"] == pytest.approx(1.0, abs=0.02)
    assert metrics["rel_rmse4"] < 0.05


def test_two_bounces_match_mitsubas_max_depth_4(renderer):
    """The second VPL generation against the path tracer's second bounce: the indirect light (both
    bounces) of the Cornell box at 16 samples, mean within 5% (measured at 128x128, 256 spp: 0.974 for
    two bounces, 0.965 for three) and 4x-box relative RMSE under 0.2 (the reference is noisy here)."""
    request = parse_request({"width": 64, "height": 64, "vpl_count": 256, "point_count": 20_000, "samples": 16,
                             "bounces": 2, "reference_spp": 128, "view": "indirect"})
    reference = cached_components(request, cache_dir=None)["indirect"]
    metrics = compare(renderer.render(request).linear, reference)
    print(f"\ntwo bounces vs Mitsuba max_depth 4 (64x64, 16 samples, 128 spp): {metrics}")
    assert metrics["mean_ratio"] == pytest.approx(1.0, abs=0.05)
    assert metrics["rel_rmse4"] < 0.2


def test_the_direct_light_at_16_samples_matches_mitsubas_direct(renderer):
    """Tolerance (the issue's): mean within 2%, relative RMSE after a 4x box filter under 0.03."""
    request = parse_request({"width": 64, "height": 64, "vpl_count": 64, "point_count": 20_000,
                             "reference_spp": 1024, "samples": 16, "view": "direct"})
    reference = cached_components(request, cache_dir=None)["direct"]
    ours = renderer.render(request).linear
    metrics = compare(ours, reference)
    print(f"\ndirect vs Mitsuba (64x64, 16 samples, 1024 spp): {metrics}")
    assert metrics["mean_ratio"] == pytest.approx(1.0, abs=0.02)
    assert metrics["rel_rmse4"] < 0.03


def test_the_cache_key_follows_what_the_image_depends_on():
    base = parse_request({"width": 32, "height": 32})
    assert cache_key(base) == cache_key(base.with_overrides(vpl_count=1024, method="ir"))
    assert cache_key(base) != cache_key(base.with_overrides(reference_spp=512))
    assert cache_key(base) != cache_key(base.with_overrides(light={"intensity": [2, 2, 2]}))
    assert cache_key(base) != cache_key(base.with_overrides(width=48))


def test_the_disk_cache_returns_what_was_rendered(tmp_path):
    request = parse_request({"width": 16, "height": 16, "reference_spp": 4})
    first = cached_components(request, cache_dir=tmp_path)
    assert len(list(tmp_path.glob("*.npz"))) == 1
    again = cached_components(request, cache_dir=tmp_path)
    for name in ("final", "direct", "indirect"):
        np.testing.assert_array_equal(first[name], again[name])
    np.testing.assert_allclose(first["final"], first["direct"] + first["indirect"], atol=1e-6)


def test_chunks_of_one_view_share_the_loaded_scene_and_a_new_view_loads_its_own():
    """The stream's reference adds a chunk a frame: the scene is converted and loaded once per view,
    not per chunk (reference_scene.py), and each chunk still draws its own samples."""
    from renderer import reference_scene

    request = parse_request({"width": 16, "height": 16, "reference_spp": 2, "seed": 0})
    first = render_components(request)["final"]
    loaded = reference_scene._last.scene
    second = render_components(request.with_overrides(seed=4, reference_spp=1))["final"]
    assert reference_scene._last.scene is loaded and not np.array_equal(first, second)
    # Whatever the loaded scene depends on loads a new one: the camera, the lights, a moved object.
    for changes in ({"camera": {"position": [0.3, 0.27, 0.9], "target": [0.27, 0.27, 0.27]}},
                    {"light": {"type": "point", "position": [0.27, 0.5, 0.27], "intensity": [1, 1, 1]}},
                    {"objects": {"tall_block": {"translate": [0.02, 0, 0]}}}):
        render_components(parse_request({"width": 16, "height": 16, "reference_spp": 1, **changes}))
        assert reference_scene._last.scene is not loaded
        loaded = reference_scene._last.scene
