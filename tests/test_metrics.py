"""The error metrics (renderer/metrics.py) against independent expectations: HDR-FLIP and the RMSEs on
images whose differences are known, and the convergence tables' time-to-equal-error per metric."""

from __future__ import annotations

import numpy as np

from renderer.metrics import compare, flip_error, flip_view, relative_rmse
from renderer.tools.convergence import ratios, time_to_error


def textured(size: int = 96, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size] / size
    base = 0.5 + 0.4 * np.sin(8 * x)[..., None] * np.cos(5 * y)[..., None]
    return (base * np.array([1.0, 0.8, 0.6]) + 0.05 * rng.random((size, size, 3))).astype(np.float32)


def test_flip_is_zero_for_equal_images_and_grows_with_the_difference():
    reference = textured()
    assert flip_error(reference, reference)[0] == 0.0
    means = [flip_error(reference * (1 + d), reference)[0] for d in (0.02, 0.1, 0.5)]
    assert 0 < means[0] < means[1] < means[2] <= 1
    mean, error_map = flip_error(reference * 1.1, reference)
    assert error_map.shape == reference.shape[:2] and abs(float(error_map.mean()) - mean) < 1e-4


def test_flip_sees_noise_that_the_box_filter_forgives():
    """Per-pixel noise of zero mean: the 4x box RMSE drops by about the block's sqrt(16), FLIP stays."""
    reference = textured()
    noisy = reference * (1 + 0.3 * np.random.default_rng(1).standard_normal(reference.shape[:2]))[..., None]
    full, boxed = relative_rmse(noisy, reference), relative_rmse(noisy, reference, box=4)
    assert 2.5 < full / boxed < 5.5
    assert flip_error(noisy.clip(0), reference)[0] > 0.1


def test_compare_reports_flip_when_asked_and_the_flip_view_is_an_image():
    reference = textured()
    assert "flip" not in compare(reference * 1.1, reference)
    assert 0 < compare(reference * 1.1, reference, with_flip=True)["flip"] < 0.5
    view = flip_view(reference * 1.3, reference)
    assert view.shape == (*reference.shape[:2], 3) and view.dtype == np.uint8 and view.max() > 0


def test_time_to_equal_error_is_given_for_every_metric():
    def curve(method, times, errors, **extra):
        counts = {"samples": [1, 2, 4]} if method == "ism" else {"spp": [4, 16, 64]}
        return [{"method": method, "elapsed_ms": t, "rel_rmse4": e, "rel_rmse": 2 * e, "flip": e / 2, **extra,
                 **{k: v[i] for k, v in counts.items()}} for i, (t, e) in enumerate(zip(times, errors, strict=True))]
    rows = curve("ism", [100, 200, 400], [0.1, 0.07, 0.05], vpl_count=256)
    rows += curve("mitsuba", [1000, 4000, 16000], [0.2, 0.1, 0.05])
    assert abs(time_to_error(rows[3:], 0.1) - 4000) < 1e-6
    table = ratios(rows)
    assert {r["metric"] for r in table} == {"rel_rmse4", "rel_rmse", "flip"}
    one_sample = next(r for r in table if r["metric"] == "flip" and r["error_level"] == "ism 1-sample error")
    assert one_sample["error"] == 0.05 and abs(one_sample["mitsuba_over_ism"] - 40.0) < 0.01
