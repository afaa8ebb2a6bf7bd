"""Analytic tests, one or more per pass, on small targets (llvmpipe)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import plane_scene, requires_scene

from renderer.core.records import ISM_EMPTY_WORD, pack_vpls
from renderer.metrics import box_filter
from renderer.request import parse_request


def cone_flux(intensity: float, cutoff_deg: float, beam_deg: float) -> float:
    """Flux of the spot into its cone: I * 2 pi * integral of f(theta) sin(theta) over [0, cutoff]."""
    c, b = math.radians(cutoff_deg), math.radians(beam_deg)
    ramp = ((c - b) * math.cos(b) + math.sin(b) - math.sin(c)) / (c - b)
    return intensity * 2.0 * math.pi * (1.0 - math.cos(b) + ramp)


def duff_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = 1.0 if n[2] >= 0 else -1.0
    a = -1.0 / (s + n[2])
    c = n[0] * n[1] * a
    return (np.array([1 + s * n[0] ** 2 * a, s * c, -s * n[0]]), np.array([c, s + n[1] ** 2 * a, -n[1]]))


def render_plane(renderer, name="plane", **fields):
    data = {"scene": name, "width": 64, "height": 64, "vpl_count": 64, "point_count": 1000, "ism_size": 32}
    data.update(fields)
    return renderer.render(parse_request(data))


def test_rsm_flux_sums_to_the_cone_flux_times_albedo(renderer):
    albedo = (0.5, 0.25, 0.8)
    renderer.add_scene("plane_rsm", plane_scene(albedo=albedo, intensity=(2.0, 2.0, 2.0), cutoff=50, beam=30))
    render_plane(renderer, "plane_rsm", rsm_size=512)
    flux = renderer.read_slot("rsm.flux")[..., :3].astype(np.float64).sum(axis=(0, 1))
    expected = np.array(albedo) * cone_flux(2.0, 50, 30)
    np.testing.assert_allclose(flux, expected, rtol=2e-3)


@pytest.mark.parametrize("sampling", ["flux", "stratified", "importance"])
@pytest.mark.parametrize("vpl_count", [1, 7, 256, 1000])
def test_vpl_flux_sums_to_the_rsm_flux(renderer, sampling, vpl_count):
    renderer.render(parse_request({"width": 32, "height": 32, "vpl_count": vpl_count, "vpl_sampling": sampling,
                                   "visibility": "none"}))
    rsm_flux = renderer.read_slot("rsm.flux")[..., :3].astype(np.float64).sum(axis=(0, 1))
    vpls = renderer.read_vpls()
    np.testing.assert_allclose(vpls["flux"].astype(np.float64).sum(axis=0), rsm_flux, rtol=1e-4)
    # Every VPL that carries flux sits on lit geometry with a unit normal.
    carrying = vpls["flux"].sum(axis=1) > 0
    assert np.all(vpls["valid"][carrying])
    np.testing.assert_allclose(np.linalg.norm(vpls["normal"][carrying], axis=1), 1.0, atol=1e-5)


@pytest.mark.parametrize("vpl_count", [7, 256, 4096])
def test_equal_flux_strata_give_every_vpl_the_same_luminance_flux_on_lit_texels(renderer, vpl_count):
    # The spot lights a disc of the Cornell box: equal-count strata leave about a fifth of the VPLs in
    # the dark; equal-flux strata none, each with 1/N of the RSM's luminance flux.
    renderer.render(parse_request({"width": 32, "height": 32, "vpl_count": vpl_count, "visibility": "none"}))
    luminance = np.array([0.2126, 0.7152, 0.0722])
    rsm_flux = renderer.read_slot("rsm.flux")[..., :3].astype(np.float64)
    vpls = renderer.read_vpls()
    assert np.all(vpls["valid"])
    # Each VPL's flux is a difference of float32 running sums near the total: relative error ~N 2^-24.
    np.testing.assert_allclose(vpls["flux"] @ luminance, (rsm_flux @ luminance).sum() / vpl_count,
                               rtol=max(1e-3, 16 * vpl_count * 2**-24))
    lit = (rsm_flux @ luminance) > 0
    rsm_positions = renderer.read_slot("rsm.position")[..., :3][lit]
    nearest = np.min(np.linalg.norm(vpls["position"][:64, None, :] - rsm_positions[None, :, :], axis=2), axis=1)
    assert nearest.max() < 1e-4  # each VPL is one of the lit texels' positions


def test_vpl_pattern_is_static_from_frame_to_frame(renderer):
    request = parse_request({"width": 32, "height": 32, "vpl_count": 100, "visibility": "none"})
    renderer.render(request)
    first = renderer.read_vpls()["position"].copy()
    renderer.render(request.with_overrides(exposure=1.0))
    np.testing.assert_array_equal(renderer.read_vpls()["position"], first)


def _splat_single_point(renderer, point, vpl_position, vpl_normal, vpl_index, ism_triangles=0):
    """Render once, then re-run splat + pull-push with one VPL record and every cloud point at `point`
    (the plane's two triangles are large: with `ism_triangles` they are drawn and have no points)."""
    renderer.add_scene("plane_small", plane_scene(half_size=0.5))
    render_plane(renderer, "plane_small", vpl_count=4, points_per_ism=1000, ism_size=32, ism_triangles=ism_triangles)
    frame, resources = renderer.last_frame, renderer.pipeline.resources
    position, normal, flux = np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((4, 3))
    position[vpl_index], normal[vpl_index], flux[vpl_index] = vpl_position, vpl_normal, 1.0
    resources.buffer("vpl.lights").write(pack_vpls(position, normal, flux, np.arange(4) == vpl_index))
    points = np.tile(np.asarray([*point, 1.0], dtype=np.float32), (1000, 1))
    resources.buffer("points.position").write(points.tobytes())
    passes = renderer.pipeline.by_name
    passes["ism_splat"].execute(frame, resources)
    passes["pullpush"].execute(frame, resources)
    raw = renderer.read_slot("ism.raw", flip=False)[..., 0]
    filled = renderer.read_slot("ism.filled", flip=False)[..., 0]
    renderer.add_scene("plane_small", plane_scene(half_size=0.5))  # drop the edited point buffer
    renderer.invalidate()  # the slots were written by hand: the next frame must not reuse them
    return raw, filled, frame


def _disk_texels(vpl_position, vpl_normal, point, normal, radius, h, tile):
    """{(x, y): depth} of the texels a disk (centre `point`, `normal`, `radius` m) covers in a VPL's
    paraboloid tile, within h texels of the centre's texel, by an independent ray-plane intersection
    per texel centre (direction from the inverse paraboloid map), plus the centre's own texel."""
    t, b = duff_basis(vpl_normal)
    v = point - vpl_position
    d = np.linalg.norm(v)
    local = np.array([v @ t, v @ b, v @ vpl_normal]) / d
    centre = np.floor((local[:2] / (1 + local[2]) * 0.5 + 0.5) * tile).astype(int)
    covered = {tuple(centre): d}
    for y in range(max(centre[1] - h, 0), min(centre[1] + h, tile - 1) + 1):
        for x in range(max(centre[0] - h, 0), min(centre[0] + h, tile - 1) + 1):
            st = (np.array([x, y]) + 0.5) / tile * 2 - 1
            s2 = st @ st
            if s2 >= 1 or (x, y) == tuple(centre):
                continue
            w = (2 * st[0] * t + 2 * st[1] * b + (1 - s2) * vpl_normal) / (1 + s2)
            along = (normal @ v) / (normal @ w)
            if along > 0 and np.linalg.norm(vpl_position + along * w - point) <= radius:
                covered[(x, y)] = min(covered.get((x, y), np.inf), along)
    return covered


@pytest.mark.parametrize(("point", "least_texels"), [((0.3, 0.5, 0.1), 1), ((0.15, 0.12, -0.15), 20)])
def test_one_splatted_point_covers_its_disk_in_the_expected_texels(renderer, point, least_texels):
    """Every point of the cloud at one place, facing up: the ISM holds the union of the disks the near
    and far points stand for (shaders/ism_splat.comp), each texel at its ray's distance to the disk.
    Far away the disks are under a texel (the centre's texel only); near, an ellipse of texels."""
    from renderer.passes.ism_splat import FAR_SPLAT_RADIUS, NEAR_LEVELS, NEAR_SPLAT_RADIUS
    from renderer.request import FIELDS

    vpl_position = np.array([0.1, 0.0, -0.2])
    vpl_normal = np.array([0.0, 1.0, 0.0])
    point = np.array(point)
    raw, filled, frame = _splat_single_point(renderer, point, vpl_position, vpl_normal, vpl_index=3)
    tile, count, per_ism = 32, 1000, 1000  # render_plane's point count and _splat_single_point's
    area_per_point = 1.0 / count  # the plane is 1 m x 1 m
    near = int(per_ism * FIELDS["ism_near"].default) // NEAR_LEVELS
    disks = [(math.sqrt(area_per_point * count / (per_ism - near * NEAR_LEVELS) / math.pi), FAR_SPLAT_RADIUS)]
    for level in range(NEAR_LEVELS):
        stride = min(4**level, 2 ** int(math.log2(count // near)))
        disks.append((math.sqrt(area_per_point * stride / math.pi), NEAR_SPLAT_RADIUS))
    d = np.linalg.norm(point - vpl_position)
    cos_to_normal = (point - vpl_position) @ vpl_normal / d
    expected: dict = {}
    for radius, cap in disks:
        texels = radius / d * tile * 0.5 / (1 + cos_to_normal)
        h = min(int(texels + 0.5), cap)
        for key, depth in _disk_texels(vpl_position, vpl_normal, point, np.array([0.0, 1.0, 0.0]), radius, h,
                                       tile).items():
            expected[key] = min(expected.get(key, np.inf), depth)
    origin = np.array([1, 1]) * tile  # VPL 3 of 4: tiles_per_row 2 -> tile (1, 1)
    assert len(expected) >= least_texels
    got = {(x - origin[0], y - origin[1]) for y, x in np.argwhere(raw >= 0)}
    assert got == set(expected)
    for (x, y), depth in expected.items():
        assert raw[origin[1] + y, origin[0] + x] == pytest.approx(depth / frame.scene.diagonal, rel=1e-5)
    assert np.all(raw[raw >= 0].view(np.uint32) & 1 == 0)  # a disk's depth is not flagged exact
    # Pull-push spreads those depths over their own tile only, and a fill is never flagged exact.
    assert np.all(filled[tile:, tile:] > 0)
    assert np.all(filled[(raw < 0) & (filled >= 0)].view(np.uint32) & 1 == 0)
    assert np.all(filled[:tile, :] == -1) and np.all(filled[:, :tile] == -1)


def _ray_triangle_texels(vpl_position, vpl_normal, triangles, tile):
    """{(x, y): depth (m)} of the texels of a VPL's paraboloid tile whose centre's ray meets one of
    (T, 3, 3) `triangles`, the nearest; by an independent barycentric solve per texel centre."""
    t, b = duff_basis(vpl_normal)
    covered = {}
    for y in range(tile):
        for x in range(tile):
            st = (np.array([x, y]) + 0.5) / tile * 2 - 1
            s2 = st @ st
            if s2 >= 1:
                continue
            w = (2 * st[0] * t + 2 * st[1] * b + (1 - s2) * vpl_normal) / (1 + s2)
            for a, c, d in triangles:
                # vpl + s w = a + u (c - a) + v (d - a)
                system = np.column_stack([w, a - c, a - d])
                if abs(np.linalg.det(system)) < 1e-12:
                    continue
                along, u, v = np.linalg.solve(system, a - vpl_position)
                if along > 1e-9 and u >= 0 and v >= 0 and u + v <= 1:
                    covered[(x, y)] = min(covered.get((x, y), np.inf), along)
    return covered


@pytest.mark.parametrize(("vpl_position", "vpl_normal", "least_texels"), [
    ((0.1, 0.4, -0.1), (0.0, -1.0, 0.0), 150),  # above the plane, facing it: both triangles in front
    ((0.2, 0.15, 0.1), (0.8, -0.5, 0.3), 100),  # tilted: the plane crosses the VPL's horizon (clipped)
    ((0.1, 0.0, -0.2), (0.0, 1.0, 0.0), 0),  # on the plane: its own surface hides nothing
])
def test_large_triangles_are_splatted_exactly(renderer, vpl_position, vpl_normal, least_texels):
    """The plane's two triangles are large: the splat draws them into the ISM (shaders/
    ism_triangles.comp) at every texel whose centre's ray meets them, at that ray's distance, as an
    independent ray-triangle solve finds. Every cloud point is on them, so no point is splatted (they
    are moved behind the VPL all the same)."""
    vpl_position, vpl_normal = np.array(vpl_position), np.array(vpl_normal) / np.linalg.norm(vpl_normal)
    raw, _, frame = _splat_single_point(renderer, vpl_position - vpl_normal, vpl_position, vpl_normal, vpl_index=3,
                                        ism_triangles=2048)
    tile = 32
    expected = _ray_triangle_texels(vpl_position, vpl_normal, frame.scene.positions.astype(np.float64), tile)
    tile_raw = raw[tile:, tile:]
    got = {(x, y) for y, x in np.argwhere(tile_raw >= 0)}
    assert len(expected) >= least_texels
    # A texel whose centre's ray grazes an edge may fall either way in float32: a few at most.
    assert len(got ^ set(expected)) <= max(2, len(expected) // 100)
    for (x, y) in got & set(expected):
        assert tile_raw[y, x] == pytest.approx(expected[(x, y)] / frame.scene.diagonal, rel=1e-4)
    # Each exact depth is flagged in its lowest bit, for the depth test (common.glsl's ismDepthWord).
    assert np.all(tile_raw[tile_raw >= 0].view(np.uint32) & 1 == 1)
    assert np.all(raw[:tile, :] == -1) and np.all(raw[:, :tile] == -1)  # the other VPLs are empty


def test_each_vpls_place_in_the_morton_order_matches_a_cpu_search(renderer):
    """The splat's first dispatch finds each VPL's place in the cloud's Morton order (shaders/
    ism_splat.comp's mortonRank, its own copy of the bit spreading): the same as numpy's search."""
    from renderer.scenes.points import morton_codes

    # Points only: every point of the box is on one of its large triangles, which the ISMs get exactly.
    renderer.render(parse_request({"width": 32, "height": 32, "vpl_count": 64, "ism_triangles": 0}))
    points = renderer.last_frame.scene_gpu.points
    assert np.all(np.diff(points.morton[:, 0].astype(np.int64)) >= 0)
    assert sorted(points.morton[:, 1].tolist()) == list(range(points.count))
    ranks = np.frombuffer(renderer.pipeline.by_name["ism_splat"].ranks.read(), dtype=np.uint32)[:64]
    vpls = renderer.read_vpls()
    codes = morton_codes(vpls["position"], np.array(points.morton_low), points.morton_scale)
    expected = np.searchsorted(points.morton[:, 0], codes)
    valid = vpls["valid"]
    assert valid.sum() > 32
    np.testing.assert_array_equal(ranks[valid], expected[valid])


def test_points_behind_the_vpl_hemisphere_are_not_splatted(renderer):
    raw, _, _ = _splat_single_point(renderer, np.array([0.0, -0.5, 0.0]), np.zeros(3), np.array([0, 1.0, 0]), 0)
    assert np.all(raw == -1)


def _hand_written_isms(renderer, ism_triangles):
    """Render the small plane with 4 VPLs, then run the pull-push alone on hand-written ISM words:
    (depth with NaN holes, raw, filled, tile size)."""
    renderer.add_scene("plane_small", plane_scene(half_size=0.5))
    render_plane(renderer, "plane_small", vpl_count=4, ism_size=32, ism_triangles=ism_triangles)
    frame, resources = renderer.last_frame, renderer.pipeline.resources
    tile = 32
    depth = np.full((2 * tile, 2 * tile), np.nan, dtype=np.float32)  # NaN = hole
    depth[:tile, :tile] = 0.25  # tile 0: constant with one hole
    depth[10, 20] = np.nan
    yy, xx = np.mgrid[0:tile, 0:tile]
    depth[:tile, tile:] = 0.1 + 0.001 * xx + 0.002 * yy  # tile 1: a ramp with one hole
    depth[16, tile + 16] = np.nan
    # tile 2 stays empty; tile 3 has one valid texel only
    depth[tile + 3, tile + 5] = 0.6
    words = np.where(np.isnan(depth), np.uint32(ISM_EMPTY_WORD), depth.view(np.uint32)).astype(np.uint32)
    resources.buffer("ism.words").write(words.tobytes())
    passes = renderer.pipeline.by_name
    passes["pullpush"].execute(frame, resources)
    raw = renderer.read_slot("ism.raw", flip=False)[..., 0]
    filled = renderer.read_slot("ism.filled", flip=False)[..., 0]
    renderer.invalidate()  # the slots were written by hand: the next frame must not reuse them
    return depth, raw, filled, tile


def test_pull_push_fills_holes_from_their_neighbours_inside_each_tile(renderer):
    depth, raw, filled, tile = _hand_written_isms(renderer, ism_triangles=0)  # points only: ISMs with gaps
    np.testing.assert_array_equal(raw >= 0, ~np.isnan(depth))
    assert filled[10, 20] == pytest.approx(0.25, abs=1e-7)
    neighbours = depth[15:18, tile + 15:tile + 18]
    assert filled[16, tile + 16] == pytest.approx(np.nanmean(neighbours), abs=2e-3)
    assert np.all(filled[tile:, :tile] == -1), "an empty tile must stay empty: no bleeding between tiles"
    np.testing.assert_allclose(filled[tile:, tile:], 0.6, rtol=1e-6)
    valid = ~np.isnan(depth)
    np.testing.assert_array_equal(filled[valid], depth[valid])  # valid texels are kept as they were


def test_isms_without_points_keep_their_holes_and_skip_the_pyramid(renderer):
    """The plane's two triangles are large: drawn exactly, they take every point, so the ISMs have no
    gaps to fill. The words are resolved into both atlases alike; a hole (nothing there) stays one,
    which the depth test takes as unoccluded."""
    depth, raw, filled, _ = _hand_written_isms(renderer, ism_triangles=2048)
    np.testing.assert_array_equal(raw >= 0, ~np.isnan(depth))
    np.testing.assert_array_equal(filled, raw)
    assert renderer.scene_gpu(parse_request({"scene": "plane_small"})).ism_points(2048, 0.0)[0] is None


def test_the_triangle_splat_gives_the_same_words_in_either_dispatch_order(renderer, monkeypatch):
    """The box's 30 large triangles are splatted with the VPLs along x (a SIMD row's lanes share a
    triangle), Sibenik's 2048 the other way round; both orders must make every ISM the same, bit for bit."""
    import renderer.passes.ism_splat as ism_splat

    request = parse_request({"width": 48, "height": 48, "vpl_count": 64, "view": "ism.raw"})
    atlases = []
    for below in (ism_splat.VPLS_ALONG_X_BELOW, 0):
        monkeypatch.setattr(ism_splat, "VPLS_ALONG_X_BELOW", below)
        while renderer.pipelines:  # a new pipeline: every pass runs again
            renderer.pipelines.popitem()[1].release()
        atlases.append(renderer.render(request).linear)
    assert (atlases[0] > 0).mean() > 0.5  # mostly covered: the box's walls
    np.testing.assert_array_equal(atlases[0], atlases[1])


def test_the_device_fill_and_copy_write_every_word_and_texel(renderer):
    from renderer.core.gl_calls import copy_texture, fill_buffer

    ctx = renderer.ctx
    buffer = ctx.buffer(np.arange(3 * 1024, dtype=np.uint32).tobytes())
    source = ctx.texture((96, 40), 1, np.random.default_rng(3).random(96 * 40, dtype=np.float32).tobytes(), dtype="f4")
    target, other = ctx.texture((96, 40), 1, dtype="f4"), ctx.texture((40, 96), 1, dtype="f4")
    try:
        fill_buffer(buffer, 0xFFFFFFF0)
        assert np.all(np.frombuffer(buffer.read(), dtype=np.uint32) == 0xFFFFFFF0)
        copy_texture(source, target)
        assert target.read() == source.read()
        with pytest.raises(ValueError, match="copy_texture"):
            copy_texture(source, other)
    finally:
        for item in (buffer, source, target, other):
            item.release()


@pytest.mark.parametrize("scene", ["cornell_box", "sibenik/sibenik.obj"])
def test_the_pull_push_reads_the_splat_words_without_using_them_up(renderer, scene):
    """The splat empties the words before it splats; the pull-push only reads them, so it can rerun on
    the same words (the box: exact ISMs, resolved once and ism.raw copied; Sibenik: the pyramid)."""
    name = scene if scene == "cornell_box" else str(requires_scene(scene))
    renderer.render(parse_request({"scene": name, "width": 48, "height": 48, "vpl_count": 64, "view": "ism.filled"}))
    pipeline, frame = renderer.pipeline, renderer.last_frame
    first = [pipeline.read_slot(slot, flip=False).copy() for slot in ("ism.raw", "ism.filled")]
    assert (first[1] >= 0).mean() > 0.3
    if scene == "cornell_box":
        np.testing.assert_array_equal(first[0], first[1])  # exact ISMs: nothing to fill
    else:
        assert (first[0] < 0).sum() > (first[1] < 0).sum()  # the pyramid filled holes
    pipeline.by_name["pullpush"].execute(frame, pipeline.resources)
    for slot, before in zip(("ism.raw", "ism.filled"), first, strict=True):
        np.testing.assert_array_equal(pipeline.read_slot(slot, flip=False), before)


def test_zero_intensity_gives_zero_light(renderer):
    for view in ("final", "direct", "indirect"):
        result = renderer.render(parse_request({"width": 32, "height": 32, "vpl_count": 16, "view": view,
                                                "light": {"intensity": [0, 0, 0]}}))
        assert np.all(result.linear == 0.0), view


def test_direct_light_on_a_plane_matches_the_formula(renderer):
    albedo, intensity, height, cutoff, beam = (0.6, 0.4, 0.2), (3.0, 2.0, 1.0), 1.0, 50.0, 30.0
    renderer.add_scene("plane_direct", plane_scene(albedo=albedo, light_height=height, cutoff=cutoff, beam=beam,
                                                   intensity=intensity))
    result = render_plane(renderer, "plane_direct", view="direct", width=96, height=96)
    position = renderer.read_slot("gbuffer.position")
    mask = position[..., 3] > 0
    x = position[..., :3].astype(np.float64)
    to_light = np.array([0.0, height, 0.0]) - x
    r2 = np.sum(to_light**2, axis=-1)
    cos_surface = to_light[..., 1] / np.sqrt(r2)
    # The axis points down (0, -1, 0); the direction from the light to x is -to_light / r.
    theta = np.arccos(np.clip(to_light[..., 1] / np.sqrt(r2), -1, 1))
    c, b = math.radians(cutoff), math.radians(beam)
    falloff = np.clip((c - theta) / (c - b), 0.0, 1.0)
    expected = np.array(albedo) / math.pi * np.array(intensity) * (falloff * cos_surface / r2)[..., None]
    actual = result.linear
    assert mask.mean() > 0.9
    np.testing.assert_allclose(actual[mask], expected[mask], rtol=2e-3, atol=1e-6)
    assert actual[mask].max() > 0.1


def test_indirect_without_visibility_matches_numpy_over_the_same_vpls(renderer):
    request = parse_request({"width": 48, "height": 48, "vpl_count": 64, "interleave": 1, "visibility": "none",
                             "view": "indirect"})
    result = renderer.render(request)
    frame = renderer.last_frame
    vpls = renderer.read_vpls()
    position = renderer.read_slot("gbuffer.position").astype(np.float64)
    normal = renderer.read_slot("gbuffer.normal")[..., :3].astype(np.float64)
    albedo = renderer.read_slot("gbuffer.albedo")[..., :3].astype(np.float64)
    mask = position[..., 3] > 0
    x, n = position[mask][:, :3], normal[mask]
    keep = vpls["valid"]
    xi, ni, phi = (vpls[k][keep].astype(np.float64) for k in ("position", "normal", "flux"))
    d = x[:, None, :] - xi[None, :, :]  # (P, N, 3)
    r2 = np.sum(d**2, axis=-1)
    w = d / np.sqrt(r2)[..., None]
    cos_light = np.clip(np.einsum("pnc,nc->pn", w, ni), 0, None)
    cos_receiver = np.clip(-np.einsum("pnc,pc->pn", w, n), 0, None)
    geometry = cos_light * cos_receiver / np.maximum(r2, frame.r_min**2) / math.pi
    expected = albedo[mask] / math.pi * (geometry @ phi)
    actual = result.linear[mask]
    assert expected.max() > 1e-3
    np.testing.assert_allclose(actual, expected, rtol=1e-3, atol=1e-7)


def test_interleaving_and_blur_keep_the_indirect_energy(renderer):
    base = {"width": 96, "height": 96, "vpl_count": 256, "visibility": "none", "view": "indirect"}
    full = renderer.render(parse_request({**base, "interleave": 1})).linear
    interleaved = renderer.render(parse_request({**base, "interleave": 4})).linear
    assert interleaved.mean() == pytest.approx(full.mean(), rel=0.03)
    assert np.abs(interleaved - full).mean() < 0.15 * full.mean()


@pytest.mark.parametrize(("interleave", "bound"), [(2, 0.01), (4, 0.015)])
def test_the_blur_window_is_centred_so_interleaving_moves_no_light(renderer, interleave, bound):
    """The blur holds every VPL group once in a window centred on the pixel: over flat walls the interleaved
    gather equals the full one block by block. An even k-tap window (k / 2 left, k / 2 - 1 right) moved the
    image by half a pixel, a 2% bias where a foreshortened ceiling changes 3% per pixel: the median 8 x 8
    block then differed by 0.023 (k = 2) and 0.021 (k = 4); centred, 0.0035 and 0.0098."""
    base = {"width": 128, "height": 128, "vpl_count": 256, "method": "rsm", "view": "indirect", "indirect_scale": 1}
    full = box_filter(renderer.render(parse_request({**base, "interleave": 1})).linear, 8).mean(axis=2)
    interleaved = box_filter(renderer.render(parse_request({**base, "interleave": interleave})).linear, 8).mean(axis=2)
    lit = full > 1e-3 * full.mean()
    assert float(np.median(np.abs(interleaved - full)[lit] / full[lit])) < bound


def test_half_resolution_indirect_keeps_the_energy_and_the_edges(renderer):
    base = {"width": 128, "height": 128, "vpl_count": 256, "visibility": "none", "view": "indirect"}
    full = renderer.render(parse_request({**base, "interleave": 1})).linear
    half = renderer.render(parse_request({**base, "interleave": 4, "indirect_scale": 2})).linear
    assert half.mean() == pytest.approx(full.mean(), rel=0.04)
    # The joint bilateral upsampling keeps the colour of each wall: no red spills onto the green wall.
    green_wall = renderer.read_slot("gbuffer.albedo")[..., 1] > 0.4
    assert (half[green_wall, 0] / half[green_wall, 1]).mean() == pytest.approx(
        (full[green_wall, 0] / full[green_wall, 1]).mean(), rel=0.1)


def test_the_reconstruction_figures_are_those_of_the_definition():
    """bench --reconstruction's figures on arrays whose answer is known: a 4 x 4 block off by the mean."""
    from renderer.tools.reconstruction import compare

    full = np.ones((64, 64, 3))
    assert compare(full, full) == {"rmse": 0.0, "p999_block": 0.0, "worst_block": 0.0}
    default = full.copy()
    default[8:12, 16:20] += 1.0
    figures = compare(default, full)
    assert figures["worst_block"] == pytest.approx(1.0)
    assert figures["rmse"] == pytest.approx(np.sqrt(16 / 64**2))


def test_the_reconstruction_bias_floor_recovers_a_known_bias():
    """With RMSEs that follow b^2 + v / n exactly the floor is b; pure noise gives 0; a single count
    above 1 gives no floor. Rows of another VPL count stay apart."""
    from renderer.tools.reconstruction import bias_floors, bias_table

    def row(samples: int, rmse: float, vpl_count: int = 256) -> dict:
        return {"scene": "s", "size": 64, "vpl_count": vpl_count, "samples": samples, "rmse": rmse}

    bias, variance = 0.135, 0.17
    rows = [row(n, float(np.sqrt(bias**2 + variance / n))) for n in (1, 16, 64)]
    rows += [row(n, float(np.sqrt(0.2 / n)), vpl_count=1024) for n in (16, 64)]
    rows += [{**row(16, 0.3), "size": 128}]
    floors = {f["vpl_count"]: f for f in bias_floors(rows)}
    assert set(floors) == {256, 1024}
    assert floors[256]["samples"] == (16, 64)
    assert floors[256]["bias_floor"] == pytest.approx(bias, rel=1e-9)
    assert floors[256]["at_most"] == pytest.approx(np.sqrt(bias**2 + variance / 64))
    assert floors[1024]["bias_floor"] == pytest.approx(0.0, abs=1e-6)
    assert "| s | 64 | 256 | 16, 64 | 0.135 |" in bias_table(list(floors.values()))
    assert bias_table([]) == ""
