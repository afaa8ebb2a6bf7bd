"""Temporally coherent VPLs (renderer/core/coherence.py): a stream's persisting set conserves the RSM's
flux every frame, keeps its ISM tiles bit-identical to fresh splats, flickers far less than fresh
sets along a light path, is deterministic, and leaves a still view's convergence as it was."""

from __future__ import annotations

import numpy as np
import pytest

from renderer.core import coherence, nearest
from renderer.metrics import relative_rmse
from renderer.request import parse_request
from renderer.tools.temporal import largest_jump, light_path, run_path

SMALL = {"width": 64, "height": 64, "vpl_count": 64, "rsm_size": 64, "point_count": 20_000, "ism_size": 32}
LIGHTS = {
    "spot": None,
    "point": [{"type": "point"}],
    "directional": [{"type": "directional", "direction": [0.35, -1.0, 0.25]}],
    "spot and point": [{}, {"type": "point", "position": [0.1, 0.4, 0.2], "intensity": [0.5, 0.5, 0.5]}],
}


def first_generation(renderer, count: int) -> np.ndarray:
    return renderer.pipeline.read_slot("vpl.lights").reshape(-1, 12)[:count]


@pytest.mark.parametrize("name", list(LIGHTS))
def test_the_persisting_vpls_carry_the_rsms_flux_every_frame(renderer, name):
    base = {**SMALL, "view": "indirect"}
    if LIGHTS[name] is not None:
        base["lights"] = LIGHTS[name]
    history = f"flux-{name}"
    for t, light in enumerate(light_path(renderer, SMALL, 5)):
        request = dict(base)
        if "lights" in request:  # slide the first light where it has a position, else turn it a little
            first = dict(request["lights"][0])
            if first.get("type") == "directional":
                first["direction"] = [0.35 + 0.01 * t, -1.0, 0.25]
            elif first.get("type") == "point":
                first["position"] = light["position"]
            else:
                first.update(light)
            request["lights"] = [first, *request["lights"][1:]]
        else:
            request["light"] = light
        renderer.render(parse_request(request), history=history)
        vpls = first_generation(renderer, SMALL["vpl_count"])
        rsm = renderer.pipeline.read_slot("rsm.flux", flip=False)[..., :3].astype(np.float64).sum(axis=(0, 1))
        np.testing.assert_allclose(vpls[:, 8:11].astype(np.float64).sum(axis=0), rsm, rtol=2e-5)
        assert (vpls[:, 3] == 1.0).sum() == SMALL["vpl_count"]  # every slot holds a VPL


def test_a_kept_vpls_ism_tile_is_bit_identical_to_a_fresh_splat(renderer):
    history = "tiles"
    for light in light_path(renderer, SMALL, 4):
        renderer.render(parse_request({**SMALL, "light": light, "view": "indirect"}), history=history)
    vpls = renderer.coherent_vpls(history, parse_request(SMALL))
    assert vpls.splatted is not None and len(vpls.splatted) < SMALL["vpl_count"] // 4, vpls.splatted
    pipeline, frame = renderer.pipeline, renderer.last_frame
    kept = pipeline.read_slot("ism.filled", flip=False).copy()
    splat, pullpush = pipeline.by_name["ism_splat"], pipeline.by_name["pullpush"]
    splat.atlas_owner = None  # as if the atlas held another stream's tiles: every tile is splatted
    splat.execute(frame, pipeline.resources)
    pullpush.execute(frame, pipeline.resources)
    assert vpls.splatted is None
    assert np.array_equal(pipeline.read_slot("ism.filled", flip=False), kept)


def test_the_same_controls_give_the_same_frames_bit_for_bit(renderer):
    frames = {}
    for history in ("replay-a", "replay-b"):
        frames[history] = [renderer.render(parse_request({**SMALL, "light": light, "view": "indirect"}),
                                           history=history).linear for light in light_path(renderer, SMALL, 4)]
    for a, b in zip(frames["replay-a"], frames["replay-b"], strict=True):
        assert np.array_equal(a, b)


def test_persisting_vpls_flicker_far_less_than_fresh_sets_along_a_light_path(renderer, capsys):
    """The benchmark's measurement on a small frame (python -m renderer.tools.bench --temporal prints
    the full one): a regression to per-frame resampling fails here."""
    base = {"width": 128, "height": 128, "vpl_count": 256}
    fresh = run_path(renderer, base, 8, coherent=False)
    coherent = run_path(renderer, base, 8, coherent=True)
    with capsys.disabled():  # the benchmark's figure in CI's log
        print(f"\ntemporal 128x128, 256 VPLs, 8 frames: indirect flicker fresh {fresh['indirect']['flicker']:.3f}, "
              f"coherent {coherent['indirect']['flicker']:.3f} (direct {coherent['direct']['flicker']:.3f}); "
              f"re-splatted per frame {coherent['resplatted'][1:]}; the RSM flux's largest jump "
              f"{coherent['flux_jump']:.2%}, the indirect mean's {coherent['indirect']['largest_mean_jump']:.2%}")
    assert fresh["flux_jump"] is None and 0.0 <= coherent["flux_jump"] < 0.05
    assert coherent["indirect"]["flicker"] < 0.4 * fresh["indirect"]["flicker"]
    assert coherent["indirect"]["flicker"] < 0.05
    assert max(coherent["resplatted"][1:]) < base["vpl_count"] // 4


def test_the_largest_jump_is_the_largest_second_difference_over_the_mean():
    t = np.arange(6, dtype=np.float64)
    assert largest_jump(10.0 + 0.5 * t) < 1e-12  # a steady slope is no jump
    quadratic = 10.0 + t * t  # second difference 2 everywhere
    assert largest_jump(quadratic) == pytest.approx(2.0 / quadratic.mean())
    kinked = 10.0 + np.abs(t - 2.0)  # one kink of 2 at t = 2
    assert largest_jump(kinked) == pytest.approx(2.0 / kinked.mean())
    assert largest_jump([1.0, 2.0]) == 0.0 and largest_jump([0.0, 0.0, 0.0]) == 0.0


def test_a_still_view_after_a_light_drag_converges_like_fresh_sampling(renderer):
    """Sample 0 of a still view after a drag is the stream's set, later samples fresh rotated sets: the
    16-sample mean is as close to a 64-sample fresh mean as a fresh 16-sample mean is."""
    path = light_path(renderer, SMALL, 4)
    for light in path:  # the drag: the stream's set follows the light
        renderer.render(parse_request({**SMALL, "light": light, "view": "indirect"}), history="still")
    still = {**SMALL, "light": path[-1], "view": "indirect"}
    after_drag = renderer.render(parse_request({**still, "samples": 16}), accumulation="still", history="still").linear
    fresh = renderer.render(parse_request({**still, "samples": 16}), accumulation="fresh").linear
    converged = renderer.render(parse_request({**still, "samples": 64}), accumulation="converged").linear
    errors = [relative_rmse(image, converged, box=4) for image in (after_drag, fresh)]
    print(f"\n16 samples against 64: {errors[0]:.4f} after a drag, {errors[1]:.4f} fresh (rel RMSE, 4x box)")
    assert errors[0] < 1.25 * errors[1] + 0.005


def test_later_bounce_generations_persist_with_their_tiles(renderer):
    """Generations after the first sit on cloud points fixed by the seed: a light move re-splats only
    first-generation VPLs that changed, and every generation's flux stays finite and non-negative."""
    request = {**SMALL, "bounces": 2, "view": "indirect"}
    for light in light_path(renderer, SMALL, 4):
        result = renderer.render(parse_request({**request, "light": light}), history="bounces")
    vpls = renderer.coherent_vpls("bounces", parse_request(request))
    assert vpls.splatted is not None and all(tile < SMALL["vpl_count"] for tile in vpls.splatted)
    every = renderer.pipeline.read_slot("vpl.all").reshape(-1, 12)
    assert np.isfinite(every).all() and (every[:, 8:11] >= 0).all() and every[SMALL["vpl_count"]:, 8:11].sum() > 0
    assert np.isfinite(result.linear).all()


def test_a_request_without_history_ignores_the_persisting_sets(renderer):
    request = parse_request({**SMALL, "view": "indirect"})
    before = renderer.render(request).linear
    renderer.render(request, history="other")
    assert np.array_equal(renderer.render(request).linear, before)


def test_a_historys_first_frame_is_the_frame_without_history(renderer):
    """A fresh stream or a shared URL renders exactly as a request without history (from its seed),
    and stays so while its lights do not move (a camera move, a setting)."""
    request = parse_request({**SMALL, "seed": 3, "view": "indirect"})
    plain = renderer.render(request).linear
    assert np.array_equal(renderer.render(request, history="first").linear, plain)
    renderer.render(request.with_overrides(samples=4), accumulation="first-mean", history="first")
    assert np.array_equal(renderer.render(request, history="first").linear, plain)


def test_kept_nearest_vpls_are_the_k_d_trees_answer(monkeypatch):
    """A texel keeps its last nearest VPLs only while they provably still are (renderer/core/nearest.py):
    along surface points that slide, jump in places, texels that go dark and come back lit, and VPLs
    that move, leave and come back, every frame's cells equal those of the tree asked afresh, and most
    texels are not asked again."""
    rng = np.random.default_rng(7)
    size, count = 48, 40
    grid = np.stack(np.meshgrid(np.linspace(0, 2, size), np.linspace(0, 2, size)), axis=-1)

    def rsm(t: int) -> coherence.RsmTiles:
        position = np.zeros((1, size, size, 3))
        position[0, ..., :2] = grid + 0.004 * t  # the light slides: every texel's point moves a little
        position[0, ..., 2] = np.where(grid[..., 0] > 1.0 + 0.05 * t, 0.5, 0.0)  # a step: points that jump
        normal = np.zeros_like(position)
        normal[..., 2] = 1.0
        flux = np.ones_like(position) * rng.uniform(0.5, 1.0, (1, size, size, 1))
        flux[0, 2 * t % 12:2 * t % 12 + 3] = 0.0  # a dark band that moves: texels go dark and come back
        return coherence.RsmTiles(position, normal, flux, views=[])

    kept, fresh = (coherence.CoherentVpls(count, seed=0) for _ in range(2))
    start = np.c_[rng.uniform(0, 2, (count, 2)), np.zeros(count)]
    for vpls in (kept, fresh):
        vpls.alive[:] = True
        vpls.positions = start.copy()
        vpls.normals = np.tile([0.0, 0.0, 1.0], (count, 1))
        vpls.age[:] = coherence.FADE_FRAMES
    moved, left = rng.choice(count, 3, replace=False), rng.choice(count, 1)
    asked = []
    for t in range(10):
        texels = coherence._lit_texels(rsm(t), 0.1, count)
        if t in (3, 6):  # VPLs move, one leaves (t = 3) and comes back elsewhere (t = 6), as replacements do
            for vpls in (kept, fresh):
                vpls.positions[moved, :2] += 0.3 if t == 3 else -0.5
                vpls.alive[left] = t == 6
                vpls.positions[left] = [1.0, 1.0, 0.1 * t]
                vpls.changed[np.r_[moved, left]] = True
        kept.asked = 0
        monkeypatch.setattr(nearest, "REUSE", True)
        ours = kept._cells(texels)
        monkeypatch.setattr(nearest, "REUSE", False)
        tree = fresh._cells(texels)
        np.testing.assert_array_equal(ours.slots, tree.slots)
        np.testing.assert_allclose(ours.weights, tree.weights, rtol=1e-12, atol=1e-15)
        asked.append(kept.asked / len(texels.flux))
    assert asked[0] == 1.0 and max(asked[1:3]) < 0.5, asked  # the first frame asks every texel


@pytest.mark.parametrize("vpl_count, size, views", [(40, 48, 1), (64, 32, 7), (16, 128, 2), (3, 32, 2)])
def test_updates_with_kept_nearest_vpls_give_the_records_of_the_tree(monkeypatch, vpl_count, size, views):
    """The persisting set's update (no GL: a synthetic RSM of sliding, stepped surfaces under a spot
    cone that slides, so texels come and go and VPLs go dark and are replaced) gives the same records
    bit for bit whether texels keep their nearest VPLs or ask the tree every time; per-texel cells and
    blocks (16 VPLs on 2 x 128²), several views, fewer VPLs than a cell's neighbours."""
    grid = np.stack(np.meshgrid(np.linspace(0, 2, size), np.linspace(0, 2, size)), axis=-1)
    albedo = np.random.default_rng(1).uniform(0.5, 1.0, (views, size, size, 1))

    def rsm(t: int) -> coherence.RsmTiles:
        position, normal = np.zeros((views, size, size, 3)), np.zeros((views, size, size, 3))
        for v in range(views):
            position[v, ..., :2] = grid + 0.003 * t * (v + 1)
            position[v, ..., 2] = np.where(grid[..., 0] > 1.0 + 0.03 * t, 0.5, 0.0) + v
            normal[v, ..., 2] = 1.0
            normal[v, ..., 0] = np.where(grid[..., 1] > 1.2 - 0.02 * t, 0.6, 0.0)
        normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
        r = np.linalg.norm(grid - [1.0 + 0.04 * t, 1.0], axis=-1)  # the cone slides: texels come and go
        flux = np.where(r < 0.8, 1.5 - r, 0.0)[None, ..., None] * albedo * np.ones(3)
        return coherence.RsmTiles(position, normal, flux, views=[None] * views)

    first = rsm(0)
    lit = np.argwhere(first.luminance > 0)
    pick = tuple(lit[np.random.default_rng(2).choice(len(lit), vpl_count, replace=False)].T)
    start = np.zeros((vpl_count, 12), np.float32)
    start[:, 0:3], start[:, 3], start[:, 4:7], start[:, 8:11] = first.position[pick], 1.0, first.normal[pick], 0.01
    records, replaced, partly = {}, 0, False
    for reuse in (True, False):
        monkeypatch.setattr(nearest, "REUSE", reuse)
        vpls = coherence.CoherentVpls(vpl_count, seed=3)
        vpls.adopt(start, first, 3.0)
        records[reuse] = []
        for t in range(1, 20):
            frame = rsm(t)
            out = vpls.update(frame, 3.0)
            if out is None:  # too many went dark: a fresh start, as the VPL pass does
                vpls.adopt(start, frame, 3.0)
            records[reuse].append(None if out is None else out.copy())
            if reuse and out is not None:
                replaced += vpls.last["changed"]
                partly |= 0 < vpls.last["asked"] < vpls.last["texels"]
    if vpl_count > coherence.CELL_NEIGHBOURS:  # else every VPL is every texel's neighbour: nothing to ask
        assert replaced > 0 and partly  # VPLs moved, and some texels kept their answers
    for ours, tree in zip(records[True], records[False], strict=True):
        assert (ours is None) == (tree is None) and (ours is None or np.array_equal(ours, tree))


def test_keeping_nearest_vpls_changes_no_frame(renderer, monkeypatch):
    """The persisting set's records along a light path, with the kept answers and with the tree asked
    for every texel, are the same bit for bit (several lights, so texels of several views)."""
    base = {**SMALL, "view": "indirect", "lights": LIGHTS["spot and point"]}
    records = {}
    for reuse in (True, False):
        monkeypatch.setattr(nearest, "REUSE", reuse)
        records[reuse] = []
        for t, light in enumerate(light_path(renderer, SMALL, 6)):
            lights = [{**base["lights"][0], **light}, {**base["lights"][1], "position": [0.1 + 0.01 * t, 0.4, 0.2]}]
            request = parse_request({**base, "lights": lights})
            renderer.render(request, history=f"reuse-{reuse}")
            records[reuse].append(renderer.coherent_vpls(f"reuse-{reuse}", request).records.copy())
    for ours, tree in zip(records[True], records[False], strict=True):
        assert np.array_equal(ours, tree)


def test_every_light_type_has_persisting_vpls_tested():
    # A new light type must join LIGHTS to have its persisting set's flux and images tested here.
    from renderer.lights import LIGHT_TYPES

    assert set(LIGHT_TYPES) <= set(LIGHTS)
