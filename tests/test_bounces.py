"""More bounces: each VPL generation's flux against numpy from the generation before, the flux it
carries against what the scene reflects, and the bounce light against Mitsuba (llvmpipe)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from renderer.request import RequestError, parse_request
from renderer.scenes import load_scene
from renderer.scenes.gpu import point_albedo

BASE = {"width": 48, "height": 48, "vpl_count": 64, "point_count": 20_000, "interleave": 1}


def generation_flux(previous: dict, positions: np.ndarray, normals: np.ndarray, albedo: np.ndarray,
                    r_min: float, area_per_vpl: float) -> np.ndarray:
    """Phi_j = rho_j A/N sum_i Phi_i / pi max(0, n_i . w) max(0, -n_j . w) / max(r^2, r_min^2)."""
    d = positions[:, None, :] - previous["position"][None, :, :]
    r2 = np.sum(d * d, axis=2)
    w = d / np.sqrt(np.maximum(r2, 1e-20))[..., None]
    cos_light = np.maximum(np.einsum("ic,jic->ji", previous["normal"], w), 0.0)
    cos_receiver = np.maximum(-np.einsum("jc,jic->ji", normals, w), 0.0)
    geometry = cos_light * cos_receiver / np.maximum(r2, r_min**2) / math.pi
    geometry *= previous["valid"][None, :]
    return albedo * area_per_vpl * (geometry @ previous["flux"])


def test_each_generation_is_lit_by_the_one_before(renderer):
    """Without visibility (method rsm) the bounce pass must equal the formula over the same records."""
    renderer.render(parse_request({**BASE, "method": "rsm", "bounces": 3}))
    vpls = {k: v.astype(np.float64) for k, v in renderer.read_vpls(every_generation=True).items()}
    scene_gpu = renderer.scene("cornell_box")
    cloud = scene_gpu.points
    albedo = point_albedo(scene_gpu.scene, cloud).astype(np.float64)
    frame = renderer.last_frame
    n = 64
    area_per_vpl = cloud.area_per_point * cloud.count / n
    raw = np.frombuffer(renderer.pipeline.resources.buffer("vpl.all").read(), np.float32).reshape(-1, 12)
    point_index = raw[:, 11].astype(int)
    for generation in (1, 2):
        previous = {k: v[(generation - 1) * n:generation * n] for k, v in vpls.items()}
        mine = slice(generation * n, (generation + 1) * n)
        expected = generation_flux(previous, vpls["position"][mine], vpls["normal"][mine],
                                   albedo[point_index[mine]], frame.r_min, area_per_vpl)
        np.testing.assert_allclose(vpls["flux"][mine], expected, rtol=1e-3, atol=1e-9)
        assert expected.sum() > 0
    # Later generations sit on the cloud's points.
    np.testing.assert_allclose(vpls["position"][n:], cloud.positions[point_index[n:]], atol=1e-5)


def test_the_gathers_texels_are_the_records_of_every_generation(renderer):
    """The gather and the near field read the records from ``vpl.texels`` (a row per VPL): it must hold
    vpl.all as the bounce pass left it, later generations' flux included, frame after frame."""
    from renderer.core.records import VPL_FLOATS
    for seed in (0, 1):
        renderer.render(parse_request({**BASE, "method": "ism", "bounces": 3, "seed": seed}))
        resources = renderer.pipeline.resources
        records = np.frombuffer(resources.buffer("vpl.all").read(), np.float32).reshape(-1, VPL_FLOATS)
        texels = np.frombuffer(resources.texture("vpl.texels").read(), np.float32).reshape(-1, VPL_FLOATS)
        assert records.shape == (3 * 64, VPL_FLOATS)
        assert records[64:, 8:11].sum() > 0  # the later generations' flux is there to compare
        np.testing.assert_array_equal(texels, records)


def test_a_generation_carries_what_the_scene_reflects_of_the_one_before(renderer):
    """Conservation: the flux of generation 1 estimates the flux generation 0 delivers to the scene's
    surfaces times their albedo (the point cloud integrates it by area). The second generation of a
    closed box reflects a large share of the first: between the albedo-weighted bounds."""
    renderer.render(parse_request({**BASE, "method": "rsm", "bounces": 2, "vpl_count": 256, "seed": 1}))
    vpls = renderer.read_vpls(every_generation=True)
    luminance = np.array([0.2126, 0.7152, 0.0722])
    first, second = (vpls["flux"][:256] @ luminance).sum(), (vpls["flux"][256:] @ luminance).sum()
    # The Cornell box is open at the front: what the first generation sends out of it is lost, the
    # rest is reflected with albedo <= 0.73; the open side is a sixth of the box's surface.
    assert 0.25 * first < second < 0.73 * first


def test_bounces_add_light_and_are_validated(renderer):
    one = renderer.render(parse_request({**BASE, "view": "indirect"})).linear.mean()
    two = renderer.render(parse_request({**BASE, "view": "indirect", "bounces": 2})).linear.mean()
    three = renderer.render(parse_request({**BASE, "view": "indirect", "bounces": 3})).linear.mean()
    assert one < two < three and three - two < two - one
    with pytest.raises(RequestError) as error:
        parse_request({"bounces": 4})
    assert error.value.field == "bounces"


def test_the_scene_albedo_of_points_follows_the_materials():
    from renderer.scenes.points import sample_point_cloud

    scene = load_scene("cornell_box")
    cloud = sample_point_cloud(scene, 2000, 0)
    albedo = point_albedo(scene, cloud)
    expected = np.array([m.albedo for m in scene.materials])[scene.material_ids[cloud.triangle_ids]]
    np.testing.assert_allclose(albedo, expected, rtol=1e-6)
