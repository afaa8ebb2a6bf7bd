"""HDR-FLIP beside the relative RMSE in ``POST /api/compare`` (issue 19, part 5): the FLIP mean per
component equals renderer.metrics.flip_error over the same linear images, ``error=flip`` returns its
map, a black reference gives null and 0 instead of a non-finite number or a dead process; and
flip_error itself on the images flip-evaluator cannot take (it would end the process)."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image

from renderer.metrics import flip_error, main
from renderer.request import parse_request
from server import Settings, create_app
from server.reference_cache import load_cached
from server.reference_jobs import reference_available

SMALL = {"width": 32, "height": 32, "vpl_count": 16, "point_count": 5000, "samples": 2, "reference_spp": 8}
needs_mitsuba = pytest.mark.skipif(not reference_available(), reason="Mitsuba 3 is not installed (extra 'reference')")


@pytest.fixture(scope="module")
def client():
    settings = Settings(stream_width=32, stream_height=32, stream_vpl_count=16, max_pixels=256 * 256,
                        allowed_hosts=["testserver"])
    with TestClient(create_app(settings)) as test_client:
        test_client.settings = settings
        yield test_client


@needs_mitsuba
def test_compare_answers_flip_as_metrics_computes_it(client):
    reply = client.post("/api/compare", json=SMALL)
    assert reply.status_code == 200, reply.text
    data = reply.json()
    ours = np.load(io.BytesIO(client.post("/api/render", json={**SMALL, "format": "npy"}).content))
    references = load_cached(parse_request(SMALL), client.settings.reference_cache)
    assert references is not None  # the compare's reference, from the disk cache
    for view, metrics in data["components"].items():
        assert set(metrics) == {"rel_rmse", "rel_rmse4", "mean_ratio", "flip"}
        assert all(isinstance(v, float) and math.isfinite(v) for v in metrics.values()), (view, metrics)
        assert 0 < metrics["flip"] < 1
    expected = flip_error(ours, references["final"])[0]  # HDR-FLIP over the linear radiance
    assert abs(data["components"]["final"]["flip"] - expected) < 1e-4
    assert data["flip_ms"] >= 0


@needs_mitsuba
def test_the_error_view_shows_the_flip_map_or_the_relative_error(client):
    relative = client.post("/api/compare?image=final", json=SMALL)
    flip = client.post("/api/compare?image=final&error=flip", json=SMALL)
    assert relative.status_code == flip.status_code == 200, flip.text
    assert flip.headers["content-type"] == "image/png"
    relative_image, flip_image = (np.asarray(Image.open(io.BytesIO(reply.content)).convert("RGB"))
                                  for reply in (relative, flip))
    assert flip_image.shape == relative_image.shape == (32, 32, 3)
    assert not np.array_equal(flip_image, relative_image)
    # Magma: from black (no visible difference) through purple to light yellow; never the relative
    # view's white or pure blue.
    assert flip_image.min() < 40 and not (flip_image == 255).all(axis=-1).any()
    assert client.post("/api/compare?image=final&error=rmse", json=SMALL).status_code == 422


@needs_mitsuba
def test_a_black_reference_gives_null_never_a_non_finite_number(client):
    dark = {**SMALL, "light": {"intensity": [0.0, 0.0, 0.0]}}
    reply = client.post("/api/compare", json=dark)
    assert reply.status_code == 200, reply.text
    for metrics in reply.json()["components"].values():
        assert metrics["rel_rmse"] is None and metrics["mean_ratio"] is None and metrics["flip"] == 0.0
    view = client.post("/api/compare?image=indirect&error=flip", json=dark)
    assert view.status_code == 200 and client.get("/api/health").status_code == 200


def test_flip_error_takes_dark_black_and_non_finite_images():
    rng = np.random.default_rng(0)
    reference = rng.random((24, 24, 3)).astype(np.float32)
    image = reference * rng.uniform(0.8, 1.2, reference.shape).astype(np.float32)
    mean = flip_error(image, reference)[0]
    for scale in (1e-12, 1e-30, 1e12):  # flip-evaluator exits on the first two; FLIP is the same at any scale
        assert abs(flip_error(image * scale, reference * scale)[0] - mean) < 1e-4
    black = np.zeros_like(reference)
    assert flip_error(black, black)[0] == 0.0 and not flip_error(black, black, magma=True)[1].any()
    lit_over_black, error_map = flip_error(reference, black)
    assert 0.5 < lit_over_black <= 1 and error_map.shape == (24, 24)
    broken = image.copy()
    broken[0, 0] = [np.nan, np.inf, -np.inf]
    value, error_map = flip_error(broken, reference)
    assert math.isfinite(value) and np.isfinite(error_map).all()


def test_the_flip_process_entry_reads_and_writes_npz(monkeypatch):
    rng = np.random.default_rng(1)
    reference = rng.random((16, 16, 3)).astype(np.float32)
    source, sink = io.BytesIO(), io.BytesIO()
    np.savez(source, **{"image.final": reference * 1.2, "reference.final": reference})
    monkeypatch.setattr("sys.argv", ["renderer.metrics", "--maps"])
    main(io.BytesIO(source.getvalue()), sink)
    with np.load(io.BytesIO(sink.getvalue())) as data:
        assert abs(float(data["flip.final"]) - flip_error(reference * 1.2, reference)[0]) < 1e-6
        assert data["map.final"].shape == (16, 16, 3) and data["map.final"].dtype == np.uint8
