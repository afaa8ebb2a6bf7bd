"""Whole-pipeline tests on the built-in Cornell box: ISM visibility against exact ray casts, colour
bleeding, indirect light in shadow, and a reference image."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import exact_visibility, facing_pairs, save_diff

from renderer.request import parse_request
from renderer.tools.diagnostics import query_ism_visibility

REFERENCE = Path(__file__).parent / "references" / "cornell_final_96.npy"


@pytest.mark.parametrize(("method", "points_per_ism", "floor"), [("ism", 2048, 0.91), ("ism", 8192, 0.935),
                                                                 ("ir", 2048, 0.98)])
def test_paraboloid_visibility_agrees_with_exact_ray_casts(renderer, capsys, method, points_per_ism, floor):
    """Measured on llvmpipe: ISMs 0.930 agreement at the default 2048 points per ISM, 0.952 at 8192
    (random points as square splats: 0.913, 0.940); the exact shadow maps of method ir 0.987."""
    request = parse_request({"width": 96, "height": 96, "vpl_count": 256, "point_count": 100_000,
                             "points_per_ism": points_per_ism, "method": method})
    renderer.render(request)
    pairs = facing_pairs(renderer, 6000)
    x, n, xi, chosen_vpls = pairs["x"], pairs["n"], pairs["xi"], pairs["ids"]
    ism = query_ism_visibility(renderer, chosen_vpls, x.astype(np.float32), n.astype(np.float32))
    exact = exact_visibility(renderer.last_frame.scene, xi, x, epsilon=1e-4)
    agreement = float(np.mean(ism == exact))
    with capsys.disabled():
        print(f"\n{method} vs ray casts, {points_per_ism} points per ISM: {agreement:.3f} agreement over "
              f"{len(x)} pairs ({exact.mean():.3f} exactly visible, {ism.mean():.3f} ISM-visible)")
    assert len(x) > 1500
    assert 0.05 < exact.mean() < 0.95, "the sample must hold both visible and occluded pairs"
    assert agreement >= floor


def _floor_indirect(renderer, request):
    result = renderer.render(request)
    position = renderer.read_slot("gbuffer.position")
    normal = renderer.read_slot("gbuffer.normal")[..., :3]
    floor = (position[..., 3] > 0) & (np.abs(position[..., 1]) < 1e-3) & (normal[..., 1] > 0.99)
    return result.linear, position, floor


def test_colour_bleeding_from_the_red_and_green_walls(renderer):
    request = parse_request({"width": 128, "height": 128, "vpl_count": 256, "view": "indirect"})
    indirect, position, floor = _floor_indirect(renderer, request)
    x = position[..., 0]
    near_red = floor & (x > 0.45)
    near_green = floor & (x < 0.10)
    assert near_red.sum() > 100 and near_green.sum() > 100

    def chroma(mask):
        mean = indirect[mask].astype(np.float64).mean(axis=0)
        return mean[0] / mean.sum(), mean[1] / mean.sum()

    red_by_red, green_by_red = chroma(near_red)
    red_by_green, green_by_green = chroma(near_green)
    # Tolerance: the red share must be at least 10% larger near the red wall, and likewise for green.
    assert red_by_red > 1.10 * red_by_green
    assert green_by_green > 1.10 * green_by_red


def test_indirect_light_reaches_regions_the_spot_does_not(renderer):
    base = {"width": 96, "height": 96, "vpl_count": 256}
    direct = renderer.render(parse_request({**base, "view": "direct"})).linear
    final = renderer.render(parse_request({**base, "view": "final"})).linear
    geometry = renderer.read_slot("gbuffer.position")[..., 3] > 0
    dark = geometry & (direct.sum(axis=2) == 0)  # shadows, and the ceiling outside the cone
    assert dark.mean() > 0.1
    lit_by_bounce = final[dark].sum(axis=1) > 1e-4
    # Tolerance: at least 95% of the pixels the spot misses get some one-bounce light.
    assert lit_by_bounce.mean() > 0.95
    assert final[dark].mean() > 0.01 * final[geometry].mean()


def test_cornell_box_matches_the_reference_image(renderer):
    """96x96, 256 VPLs, seed 0, defaults otherwise; reference made on llvmpipe by
    scripts/make_references.py. Tolerance: mean absolute error under 2% of the mean radiance and
    99% of the pixels within 10% (+ 0.002 absolute)."""
    if not REFERENCE.is_file():
        pytest.skip("no reference image (run scripts/make_references.py)")
    expected = np.load(REFERENCE)
    actual = renderer.render(parse_request({"width": 96, "height": 96, "vpl_count": 256})).linear
    error = np.abs(actual - expected)
    mean_ok = error.mean() < 0.02 * expected.mean()
    within = np.mean(np.all(error <= 0.1 * expected + 0.002, axis=2))
    if not (mean_ok and within >= 0.99):
        path = save_diff("cornell_final_96", actual, expected)
        pytest.fail(f"image differs from the reference: mean error {error.mean():.5f}, {within:.3f} of the "
                    f"pixels within tolerance; diff image {path}")


def test_exact_maps_split_long_triangles_per_vpl_and_keep_their_edges_shared_with_short_ones(renderer):
    """Method ir's maps: a light inside a closed block lights the room only through the depth test's
    bias at the block's foot (as the ISMs do). With the scene split once to edges of a tenth of its
    diagonal, the walls next to a VPL were drawn as chords: the room's mean indirect light (the path
    tracer's: 0) was 5.7% of what the same light gives from the room's centre inside the tall block,
    10.1% inside the short one; now 1.3% and 3.3%."""
    from renderer.scenes.gpu import exact_split, kept_edges

    def mean(position: list[float]) -> float:
        light = {"type": "point", "position": position, "intensity": [1, 1, 1]}
        fields = {"width": 64, "height": 64, "method": "ir", "view": "indirect", "lights": [light]}
        return float(renderer.render(parse_request(fields), read_linear=True).linear.mean())

    lit = mean([0.278, 0.27, 0.28])
    for inside, bound in (([0.37, 0.15, 0.35], 0.025), ([0.15, 0.15, 0.15], 0.06)):  # the tall, the short block
        assert mean(inside) < bound * lit, (inside, mean(inside), lit)
    # A long triangle's (short) edge shared with a short triangle stays one chord (no crack between
    # them), and only that edge: one shared by two long triangles is split alike by both.
    long_a = [[0, 0, 0], [10, 0, 0], [10, 0.5, 0]]
    short = [[10, 0.5, 0], [10, 0, 0], [10.4, 0.2, 0]]  # long_a's edge opposite its corner 0, reversed
    long_b = [[0, 0, 0], [10, 0, 0], [5, -3, 0]]  # long_a's edge opposite its corner 2
    triangles = np.array([long_a, short, long_b], dtype=np.float32)
    patches = exact_split(triangles.astype(np.float64), diagonal=20.0)
    assert list(patches) == [True, False, True]
    np.testing.assert_array_equal(kept_edges(triangles, patches), [[1, 0, 0], [0, 0, 0], [0, 0, 0]])
