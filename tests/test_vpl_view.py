"""vpl_sampling "view": equal-flux candidates resampled toward what the camera sees (renderer/passes/vpl.py).
Unbiased (the same mean as equal-flux VPLs), far less noise where light enters through openings (the
sunlit Sibenik's first frame was half black), and its VPLs follow the camera."""

from __future__ import annotations

import numpy as np
from conftest import requires_scene

from renderer.metrics import relative_rmse
from renderer.passes.vpl import VIEW_UNIFORM, resample_toward_view
from renderer.request import parse_request

BOX = {"width": 64, "height": 64, "view": "indirect", "vpl_count": 64, "point_count": 20_000, "rsm_size": 64}
SUN = [{"type": "directional", "direction": [0.0, -0.574, 0.819], "irradiance": [80.0, 80.0, 80.0]}]


def candidates(count: int, rng: np.random.Generator) -> np.ndarray:
    records = np.zeros((count, 12), dtype=np.float32)
    records[:, 0:3] = rng.random((count, 3))
    records[:, 3] = 1.0
    records[:, 8:11] = rng.random((count, 3))
    return records


def test_the_resampled_flux_is_the_candidates_in_expectation_and_never_lost():
    rng = np.random.default_rng(3)
    records = candidates(256, rng)
    weights = rng.random(256) ** 8  # a few candidates weigh nearly everything
    weights[:100] = 0.0  # the probes miss these: the uniform share still draws them
    totals = np.array([resample_toward_view(records, weights, 64, seed, 0)[:, 8:11].sum(axis=0)
                       for seed in range(3000)])
    assert np.allclose(totals.mean(axis=0), records[:, 8:11].sum(axis=0), rtol=0.02)
    drawn = np.concatenate([resample_toward_view(records, weights, 64, seed, 0)[:, 0] for seed in range(200)])
    assert np.isin(records[:100, 0], drawn).sum() > 50, "a candidate of weight 0 keeps its uniform chance"
    assert 0 < VIEW_UNIFORM < 1
    # No weight, or none finite: the uniform draw, flux scaled to match.
    for bad in (np.zeros(256), np.full(256, np.nan)):
        out = resample_toward_view(records, bad, 64, 0, 0)
        assert np.isfinite(out).all() and np.isclose(out[:, 8:11].sum(), records[:, 8:11].sum(), rtol=0.3)


def test_view_sampling_converges_to_the_equal_flux_image(renderer):
    flux = renderer.render(parse_request({**BOX, "samples": 32})).linear
    view = renderer.render(parse_request({**BOX, "vpl_sampling": "view", "samples": 32})).linear
    assert abs(view.mean() / flux.mean() - 1) < 0.01  # measured 0.13%
    assert relative_rmse(view, flux, box=4) < 0.15  # the two estimates' noise: measured 0.083


def test_view_sampling_vpls_follow_the_camera_and_equal_flux_ones_do_not(renderer):
    moved = {"camera": {"position": [0.3, 0.27, -0.8]}}
    for sampling, follows in (("flux", False), ("view", True)):
        renderer.render(parse_request({**BOX, "vpl_sampling": sampling}))
        ran = renderer.render(parse_request({**BOX, "vpl_sampling": sampling, **moved})).ran
        assert ("vpl" in ran and "ism_splat" in ran) == follows, (sampling, ran)


def test_a_sunlit_cathedrals_first_frame_is_lit_with_view_sampling(renderer):
    # The sun's equal-flux VPLs land mostly on the roof outside: the nave's first frame was half black.
    scene = str(requires_scene("sibenik/sibenik.obj"))
    base = {"scene": scene, "width": 128, "height": 128, "view": "indirect", "lights": SUN, "seed": 0}
    black = {sampling: float((renderer.render(parse_request({**base, "vpl_sampling": sampling})).linear.max(axis=2)
                              <= 0).mean()) for sampling in ("flux", "view")}
    print(f"\nsunlit Sibenik, one frame of 256 VPLs: black pixels {black['flux']:.1%} (flux), "
          f"{black['view']:.1%} (view)")
    assert black["view"] < 0.05 and black["view"] < black["flux"] / 5, black  # measured 59.8% and 1.9%


def test_view_sampling_pulls_the_g_buffer_into_views_that_need_vpls(renderer):
    # The VPLs read the camera's G-buffer: an ISM atlas view needs it then, not with equal flux.
    for sampling, needs in (("flux", False), ("view", True)):
        ran = renderer.render(parse_request({**BOX, "vpl_sampling": sampling, "view": "ism.raw", "seed": 7})).ran
        assert ("gbuffer" in ran) == needs and "vpl" in ran, (sampling, ran)


def test_a_restarted_still_view_keeps_its_first_sample_with_view_sampling(renderer):
    # The probes are the camera's (jitter included): a restart at the same camera copies the VPLs and
    # their ISMs back instead of drawing and splatting them again.
    view = {**BOX, "vpl_sampling": "view", "seed": 11}
    key = "test-kept-view"
    renderer.render(parse_request({**view, "samples": 3}), accumulation=key)
    ran = renderer.render(parse_request({**view, "near_field": 2.0, "samples": 1}), accumulation=key).ran
    assert "kept:vpl" in ran and "vpl" not in ran and "ism_splat" not in ran, ran


def test_the_persisting_set_is_drawn_again_toward_a_new_view_and_is_of_its_sampling(renderer):
    base = {**BOX, "vpl_sampling": "view", "seed": 13}
    renderer.render(parse_request(base), history="test-view-history")
    records = renderer.coherent_vpls("test-view-history", parse_request(base)).records.copy()
    moved = parse_request({**base, "camera": {"position": [0.35, 0.3, -0.7]}})
    renderer.render(moved, history="test-view-history")
    assert not np.array_equal(renderer.coherent_vpls("test-view-history", moved).records, records)
    flux = parse_request({**base, "vpl_sampling": "flux"})
    assert renderer.coherent_vpls("test-view-history", flux).records is None  # another sampling: a new set


def test_the_cost_bounds_count_the_probes_and_the_candidates():
    from renderer.core.records import VPL_STRIDE_BYTES
    from renderer.core.sampling import VIEW_CANDIDATES, VIEW_PROBES
    from renderer.layout import estimate

    flux, view = (estimate(parse_request({**BOX, "vpl_count": 4096, "samples": 8, "vpl_sampling": s}))
                  for s in ("flux", "view"))
    assert view.gather - flux.gather == VIEW_CANDIDATES * 4096 * VIEW_PROBES**2 * 8
    assert view.memory_bytes - flux.memory_bytes == VIEW_CANDIDATES * 4096 * (VPL_STRIDE_BYTES + 4)
