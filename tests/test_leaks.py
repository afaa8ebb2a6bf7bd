"""Light leaks through thin shells (issue 19, part 2): the sunlit Sibenik, whose roof and walls are one
layer of triangles, against exact ray casts and against Mitsuba 3; Sponza's sun must not come out dark
in exchange (over-occlusion). The sun is Sibenik's preset (renderer/scenes/presets.py)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import exact_visibility, facing_pairs, requires_scene

from renderer.reference import cached_components
from renderer.request import parse_request
from renderer.scenes.presets import SCENE_PRESETS
from renderer.tools.diagnostics import query_ism_visibility

SIBENIK_SUN = SCENE_PRESETS["sibenik"].light_presets["sun"]
SPONZA_SUN = {"type": "directional", "direction": [0.25, -1.0, 0.15], "irradiance": [4.0, 4.0, 4.0]}


def visibility_weights(renderer, fields: dict, pairs: int = 300_000) -> dict[str, float]:
    """Render `fields`, then for random (VPL, pixel) pairs that face each other compare the ISM's
    visibility with an exact ray cast, each pair weighted by what it would carry (flux, both cosines,
    1 / max(d, 0.5 m)^2): the weight fractions exactly visible, ISM-visible, falsely visible (a leak)
    and falsely occluded."""
    renderer.render(parse_request(fields))
    found = facing_pairs(renderer, pairs)
    weight = found["flux"].mean(axis=1) * found["cos_vpl"] * found["cos_receiver"] \
        / np.maximum(found["distance"], 0.5) ** 2
    ism = query_ism_visibility(renderer, found["ids"], found["x"].astype(np.float32), found["n"].astype(np.float32))
    scene = renderer.last_frame.scene
    exact = exact_visibility(scene, found["xi"], found["x"], epsilon=1e-3 * scene.diagonal)
    total = weight.sum()
    return {"pairs": len(weight), "exact": weight[exact].sum() / total, "ism": weight[ism].sum() / total,
            "leak": weight[ism & ~exact].sum() / total, "over": weight[~ism & exact].sum() / total}


def test_the_sunlit_cathedrals_shell_is_closed_in_its_isms(renderer, capsys):
    """The weight fractions, averaged over seeds 0-3: one VPL set's figures hang on a few heavy close
    pairs, and a small change of the RSM's flux (llvmpipe's albedo filter) re-places every VPL. Measured
    on llvmpipe: the defaults (the 2048 largest triangles drawn exactly, near points among the rest)
    leak 0.044 of the weight (0.040-0.051 by seed), points only (ism_triangles 0) 0.106 (0.083-0.129);
    falsely occluded 0.041 (0.027-0.054) and 0.048. Random points only (ism_near 0 too, the method's
    original) leaked 0.46 on one seed."""
    requires_scene("sibenik/sibenik.obj")
    base = {"scene": "scenes/sibenik/sibenik.obj", "width": 128, "height": 128, "vpl_count": 1024,
            "lights": [SIBENIK_SUN]}
    seeds = range(4)

    def averaged(fields: dict) -> dict[str, float]:
        runs = [visibility_weights(renderer, {**fields, "seed": seed}) for seed in seeds]
        return {key: float(np.mean([run[key] for run in runs])) for key in runs[0]} | {
            "pairs": min(run["pairs"] for run in runs)}
    ours = averaged(base)
    points = averaged({**base, "ism_triangles": 0})
    with capsys.disabled():
        print(f"\nsunlit Sibenik, seeds 0-{len(seeds) - 1}, {ours['pairs']}+ pairs each: exactly visible "
              f"{ours['exact']:.3f}; falsely visible {ours['leak']:.3f} (points only: {points['leak']:.3f}), "
              f"falsely occluded {ours['over']:.3f} ({points['over']:.3f})")
    assert ours["pairs"] > 3000
    assert ours["leak"] < 0.07
    assert ours["leak"] < 0.45 * points["leak"]
    assert ours["over"] < 0.05


@pytest.mark.parametrize(("scene", "light", "bounces", "low", "high"), [
    # Measured on llvmpipe against these 64-spp references: Sibenik 0.967 and 0.970 (points only, i.e.
    # ism_triangles 0: 1.115 and 1.197; method ir 0.981 and 1.038); Sponza 0.957 and 0.933 (0.936 and
    # 0.924; ir 0.962 and 0.922). Against 1024 spp Sibenik is 1.009 and 0.981.
    ("sibenik/sibenik.obj", SIBENIK_SUN, 1, 0.9, 1.1),
    ("sibenik/sibenik.obj", SIBENIK_SUN, 2, 0.9, 1.1),
    ("sponza/sponza.glb", SPONZA_SUN, 1, 0.9, 1.1),
    ("sponza/sponza.glb", SPONZA_SUN, 2, 0.9, 1.1),
])
def test_sunlit_indirect_light_is_near_mitsubas(renderer, capsys, scene, light, bounces, low, high):
    """The issue's measure: the indirect view's mean over Mitsuba 3's (64 spp) at 128x128, 1024 VPLs,
    8 samples, with one and two bounces: within 10%."""
    requires_scene(scene)
    base = {"scene": f"scenes/{scene}", "width": 128, "height": 128, "vpl_count": 1024, "lights": [light],
            "bounces": bounces}
    reference = cached_components(parse_request({**base, "method": "reference", "reference_spp": 64}))["indirect"]
    ours = renderer.render(parse_request({**base, "view": "indirect", "samples": 8})).linear
    ratio = float(ours.mean() / reference.mean())
    with capsys.disabled():
        print(f"\n{scene} in the sun, {bounces} bounce(s): ISM indirect {ratio:.3f}x Mitsuba's")
    assert low < ratio < high
