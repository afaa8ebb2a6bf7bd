"""Progressive accumulation: jittered pixels and rotated stratified VPL sets, averaged in linear float."""

from __future__ import annotations

import numpy as np
import pytest

from renderer.core.sampling import gather_offset, pixel_jitter, radical_inverse, vpl_rotation
from renderer.layout import indirect_scale_of, requested_interleave
from renderer.metrics import relative_rmse
from renderer.request import parse_request

BASE = {"width": 64, "height": 64, "vpl_count": 64, "point_count": 20_000, "ism_size": 32}


def test_the_jitter_covers_the_pixel_box_uniformly():
    points = np.array([pixel_jitter(s) for s in range(1, 65)])
    assert np.all(points >= -0.5) and np.all(points < 0.5)
    cells = np.floor((points + 0.5) * 4).astype(int)  # 4 x 4 sub-cells of the pixel
    counts = np.bincount(cells[:, 0] * 4 + cells[:, 1], minlength=16)
    assert counts.min() >= 3 and counts.max() <= 5, counts  # 64 points: 4 per cell, Halton's spread
    np.testing.assert_allclose(points.mean(axis=0), 0.0, atol=0.02)
    assert pixel_jitter(0) == (0.0, 0.0)
    assert radical_inverse(6, 2) == pytest.approx(0.375)


def test_the_vpl_rotations_stay_stratified():
    rotations = np.sort([vpl_rotation(s) for s in range(32)])
    gaps = np.diff(np.r_[rotations, rotations[0] + 1.0])
    assert gaps.max() < 2.7 / 32, "the golden-ratio recurrence leaves no gap much larger than the mean"


def test_each_sample_draws_a_fresh_vpl_set_with_the_same_total_flux(renderer):
    renderer.render(parse_request({**BASE, "samples": 1}))
    first = renderer.read_vpls()
    renderer.render(parse_request({**BASE, "samples": 2}))  # the last frame is sample 1
    second = renderer.read_vpls()
    assert np.abs(first["position"] - second["position"]).max() > 1e-3
    np.testing.assert_allclose(second["flux"].sum(axis=0), first["flux"].sum(axis=0), rtol=1e-4)


def test_accumulation_converges_and_keeps_the_mean(renderer):
    """Tolerances: the error against a 64-sample image falls from 1 to 4 to 16 samples; the running
    mean settles: at 16 and 32 samples it is within 1% of the 64-sample mean. (A single frame's mean
    is not: a VPL next to a receiver is a heavy-tailed sample; measured 4% off at 1 sample, 0.3% at
    16, with 256 VPLs.)"""
    request = parse_request({**BASE, "vpl_count": 256})
    images = {n: renderer.render(request.with_overrides(samples=n)).linear for n in (1, 4, 16, 32, 64)}
    reference = images[64].astype(np.float64)
    errors = [relative_rmse(images[n], reference) for n in (1, 4, 16)]
    assert errors[0] > errors[1] > errors[2], errors
    for n in (16, 32):
        assert images[n].mean() == pytest.approx(reference.mean(), rel=0.01)


def test_a_kept_accumulation_continues_and_equals_a_fresh_one(renderer):
    request = parse_request({**BASE, "samples": 2, "view": "indirect"})
    renderer.render(request, accumulation="test-key")
    continued = renderer.render(request.with_overrides(samples=5), accumulation="test-key")
    assert continued.info["samples"] == 5
    fresh = renderer.render(request.with_overrides(samples=5))
    np.testing.assert_allclose(continued.linear, fresh.linear, rtol=1e-5, atol=1e-7)
    brighter = renderer.render(request.with_overrides(samples=3, exposure=1.0), accumulation="test-key")
    assert brighter.info["samples"] == 5, "a display change keeps the linear mean (and its samples)"
    np.testing.assert_array_equal(brighter.linear, continued.linear)
    changed = renderer.render(request.with_overrides(samples=3, vpl_count=16), accumulation="test-key")
    assert changed.info["samples"] == 3  # another request restarts the mean


def test_the_display_of_an_accumulated_image_is_its_tone_mapped_mean(renderer):
    single = renderer.render(parse_request({**BASE, "samples": 1}))
    from renderer.display import to_display

    cpu = to_display(single.linear, True, 0.0, "aces")
    assert np.abs(cpu.astype(int) - single.display.astype(int)).max() <= 1, "CPU and GPU display mappings agree"


@pytest.mark.parametrize("fields", [{}, {"exposure": 1.3, "tone_map": "reinhard"}, {"view": "gbuffer.normal"}])
def test_an_accumulated_mean_is_shown_by_the_present_shader_as_a_frame_is(renderer, fields):
    # The mean goes back to the GPU for its display image (renderer.passes.present.MeanPresenter): a
    # frame's own linear image comes out as that frame's display image, bit for bit.
    request = parse_request({**BASE, **fields})
    single = renderer.render(request)
    radiance = request.view == "final"
    shown = renderer._mean_display(single.linear, radiance, request.exposure, request.tone_map)
    np.testing.assert_array_equal(shown, single.display)
    mean = renderer.render(request.with_overrides(samples=3), accumulation=f"shown-{request.view}")
    np.testing.assert_array_equal(mean.display, renderer._mean_display(mean.linear, radiance, request.exposure,
                                                                       request.tone_map))


def test_the_half_resolution_gather_visits_every_pixel_of_its_block():
    assert gather_offset(2, 0) == (1, 1), "a single frame gathers the block's centre pixel, as before"
    assert {gather_offset(2, s) for s in range(4)} == {(0, 0), (1, 0), (0, 1), (1, 1)}
    assert {gather_offset(2, s) for s in range(4, 8)} == {(0, 0), (1, 0), (0, 1), (1, 1)}
    assert all(gather_offset(1, s) == (0, 0) for s in range(8))


def test_the_defaults_gather_at_half_resolution_and_widen_the_interleave_where_measured():
    small, large = parse_request({"width": 256, "height": 256}), parse_request({"width": 512, "height": 512})
    assert (indirect_scale_of(small), indirect_scale_of(large)) == (1, 2)
    assert indirect_scale_of(parse_request({"width": 800, "height": 800, "indirect_scale": 1})) == 1
    wide = {"width": 800, "height": 800}
    assert requested_interleave(parse_request({**wide, "vpl_count": 512})) == 4
    assert requested_interleave(parse_request({**wide, "vpl_count": 1024})) == 8
    assert requested_interleave(parse_request({**wide, "vpl_count": 1024, "interleave": 4})) == 4
    assert requested_interleave(parse_request({"width": 512, "height": 512, "vpl_count": 1024})) == 4


def test_the_half_resolution_gather_shades_its_offset_pixel_exactly(renderer):
    """Without interleaving or visibility (k = 1, rsm), the pixel of each 2x2 block that the gather
    shaded is not interpolated: the upsampling returns its value, equal to the full-resolution gather's
    (same VPLs); the block's other pixels are interpolated."""
    base = {**BASE, "width": 96, "height": 96, "view": "indirect", "method": "rsm", "interleave": 1}
    full = renderer.render(parse_request({**base, "indirect_scale": 1})).linear
    half = renderer.render(parse_request({**base, "indirect_scale": 2})).linear
    x, y = gather_offset(2, 0)
    # linear is top row first; the offset counts GL rows from the bottom (96 is even: same parity).
    shaded = (slice(1 - y, None, 2), slice(x, None, 2))
    np.testing.assert_allclose(half[shaded], full[shaded], rtol=1e-4, atol=1e-6)
    others = (slice(y, None, 2), slice(1 - x, None, 2))
    assert np.abs(half[others] - full[others]).max() > 1e-4, "the other pixels are interpolated"


def test_a_visibility_map_view_shows_one_samples_maps_not_a_mean_over_samples(renderer):
    """Each sample draws other VPLs, so a mean of ism.filled over samples is no VPL's map: the view is
    one sample's, however many are asked (the stream's bar says 1 of 1)."""
    from renderer.methods import VISIBILITY_MAP_VIEWS, accumulates

    assert set(VISIBILITY_MAP_VIEWS) == {"ism.raw", "ism.filled", "ir.depth"} and accumulates("gbuffer.normal")
    base = {"width": 48, "height": 48, "vpl_count": 16, "view": "ism.filled"}
    one = renderer.render(parse_request({**base, "samples": 1}))
    four = renderer.render(parse_request({**base, "samples": 4}))
    assert four.info["samples"] == 1 and np.array_equal(four.linear, one.linear)
    normals = renderer.render(parse_request({**base, "view": "gbuffer.normal", "samples": 4}))
    assert normals.info["samples"] == 4  # a buffer that a mean over jittered samples anti-aliases
    dots = renderer.render(parse_request({**base, "view": "vpl.positions", "samples": 4}))  # one set of VPLs
    assert dots.info["samples"] == 1 and not accumulates("vpl.positions")
