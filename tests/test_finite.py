"""Never a non-finite value. The root cause of the NaN a sun gave (issue 19): the flux table of the
equal-flux VPL strata rose at texels without flux where its chunks met (offsets summed in another
order than the chunks' own running sums), so a VPL could land on a texel without geometry, whose
zero normal normalized to NaN. The table is now flat on every texel without flux (tested on the
texels themselves); every light type, seeds 0-31 and 1-8 accumulated samples on the built-in box, the
box open at the top and (seeds 0-7) Sibenik give finite images with no sample left out; a non-finite
sample is left out of a still view's mean, and a non-finite frame is refused."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import requires_scene

from renderer.errors import NonFiniteImage
from renderer.methods import method
from renderer.renderer import non_finite_fraction
from renderer.request import parse_request

LIGHTS = {
    "spot": {},
    "point": {"type": "point"},
    "directional": {"type": "directional", "direction": [0.35, -1.0, 0.25]},
}
SEEDS = range(32)
SAMPLES = 8  # the running mean after 1, 2, ... 8 samples: one sample's NaN stays in every later mean
# Small maps keep the sweep short; a 64^2 RSM has 4 texels per chunk of the flux table: many joins.
SMALL = {"width": 64, "height": 64, "vpl_count": 1024, "rsm_size": 64, "shadow_map_size": 256,
         "point_count": 20_000, "points_per_ism": 256, "ism_size": 32}
OPEN_BOX = {"objects": {"ceiling": {"translate": [0.0, 5.0, 0.0]}}}


def morton_texels(size: int) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) of Morton index m over a size x size tile (morton.glsl's mortonTexel), independently."""
    m = np.arange(size * size)
    x = sum(((m >> (2 * b)) & 1) << b for b in range(16))
    y = sum(((m >> (2 * b + 1)) & 1) << b for b in range(16))
    return x, y


@pytest.mark.parametrize("rsm_size", [64, 256])
def test_the_flux_table_is_flat_on_every_texel_without_flux(renderer, rsm_size):
    request = parse_request({**SMALL, "rsm_size": rsm_size, "light": LIGHTS["directional"], **OPEN_BOX,
                             "view": "indirect"})
    renderer.render(request)
    table = renderer.pipeline.read_slot("vpl.cdf").reshape(-1, 4)
    flux = renderer.pipeline.read_slot("rsm.flux", flip=False)
    x, y = morton_texels(rsm_size)
    dark = flux[y, x, :3].sum(axis=1) == 0
    rises = np.diff(np.r_[np.zeros((1, 4), np.float32), table], axis=0)
    assert dark.sum() > rsm_size**2 // 4  # the open box: the sun's map sees past the walls
    assert not np.any(rises[dark] != 0), f"{int(np.any(rises[dark] != 0, axis=1).sum())} dark texels read as lit"
    vpls = renderer.pipeline.read_slot("vpl.lights").reshape(-1, 12)
    assert np.isfinite(vpls).all() and np.allclose(np.linalg.norm(vpls[:, 4:7], axis=1), 1.0, atol=1e-4)


def scenes() -> dict[str, tuple[dict, range]]:
    return {"box": ({}, SEEDS), "open box": (OPEN_BOX, SEEDS),
            "sibenik": ({"scene": str(requires_scene("sibenik/sibenik.obj"))}, range(8))}


@pytest.mark.parametrize("light", list(LIGHTS))
def test_every_light_seed_and_sample_count_gives_finite_images(renderer, light):
    failures = []
    cases = [(name, scene, seed) for name, (scene, seeds) in scenes().items() for seed in seeds]
    for name, scene, seed in cases:
        request = parse_request({**SMALL, "seed": seed, "samples": SAMPLES, "light": LIGHTS[light], **scene})
        result = renderer.render(request, accumulation=f"finite-{light}-{name}-{seed}")
        if result.info["refused_samples"] or non_finite_fraction(result.linear):
            failures.append((name, seed, result.info["refused_samples"]))
    assert not failures, f"{light}: non-finite samples (scene, seed, samples left out): {failures}"


def test_every_view_of_every_method_is_finite(renderer):
    request = {"width": 64, "height": 64, "vpl_count": 1024, "seed": 2, "light": LIGHTS["directional"],
               "objects": {"ceiling": {"translate": [0.0, 5.0, 0.0]}}}
    for name in ("ism", "ir", "rsm"):
        for view in method(name).views:
            image = renderer.render(parse_request({**request, "method": name, "view": view})).linear
            assert np.isfinite(image).all(), f"{name} {view}"


def test_a_non_finite_sample_is_left_out_and_a_non_finite_frame_refused(renderer, monkeypatch):
    import renderer.renderer as module

    real = module.non_finite_fraction
    calls = {"n": 0}

    def second_sample_poisoned(image):  # the renderer's own check, told that sample 1 was NaN
        calls["n"] += 1
        return 0.5 if calls["n"] == 2 else real(image)

    monkeypatch.setattr(module, "non_finite_fraction", second_sample_poisoned)
    request = parse_request({"width": 32, "height": 32, "vpl_count": 16, "samples": 4})
    result = renderer.render(request, accumulation="poisoned")
    assert result.info["samples"] == 4 and result.info["refused_samples"] == 1 and np.isfinite(result.linear).all()
    monkeypatch.setattr(module, "non_finite_fraction", lambda image: 0.25)
    with pytest.raises(NonFiniteImage, match="non-finite values in 25.0%"):
        renderer.render(parse_request({"width": 32, "height": 32, "vpl_count": 16, "seed": 5}))


def test_every_light_type_is_swept():
    # A new light type must join LIGHTS (with the settings that make it light the box) to be swept here.
    from renderer.lights import LIGHT_TYPES

    assert set(LIGHTS) == set(LIGHT_TYPES)
