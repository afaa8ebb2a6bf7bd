"""Moving objects: the transform's definition, the moved scene against the same geometry built by
hand (the point cloud follows through the GPU points pass), pass reuse, and validation (llvmpipe)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from renderer.request import RequestError, parse_request
from renderer.scenes import load_scene, make_scene
from renderer.scenes.objects import ObjectTransform, moved_geometry, object_centres, object_matrix, resolve_objects

MOVE = {"tall_block": {"translate": [-0.08, 0.0, -0.05], "rotate_deg": [0.0, 25.0, 0.0], "scale": 0.8}}


def test_a_vertex_moves_to_r_s_v_minus_c_plus_c_plus_t():
    centre = np.array([1.0, 2.0, 3.0])
    transform = ObjectTransform(translate=(0.5, 0.0, -1.0), rotate_deg=(90.0, 90.0, 0.0), scale=2.0)
    v = np.array([2.0, 2.0, 3.0])  # one metre along +x from the centre
    moved = object_matrix(transform, centre) @ np.r_[v, 1.0]
    # X first: (1, 0, 0) stays; then 90 about Y: (1, 0, 0) -> (0, 0, -1); scaled by 2.
    np.testing.assert_allclose(moved[:3], centre + np.array([0.0, 0.0, -2.0]) + [0.5, 0.0, -1.0], atol=1e-12)
    # Order matters: a point on +y goes X first to +z, then Y turns +z to +x.
    moved_y = object_matrix(transform, centre) @ np.r_[centre + [0.0, 1.0, 0.0], 1.0]
    np.testing.assert_allclose(moved_y[:3], centre + np.array([2.0, 0.0, 0.0]) + [0.5, 0.0, -1.0], atol=1e-12)


def test_a_moved_block_renders_like_a_scene_built_with_the_block_moved(renderer):
    scene = load_scene("cornell_box")
    transforms = resolve_objects(scene, parse_request({"objects": MOVE}).object_transforms())
    positions, normals = moved_geometry(scene, transforms, object_centres(scene))
    by_hand = make_scene("moved_by_hand", positions, normals, None, scene.material_ids, scene.materials,
                          scene.default_camera, scene.default_light, "")
    renderer.add_scene("moved_by_hand", by_hand)
    base = {"width": 64, "height": 64, "vpl_count": 64, "point_count": 5000}
    moved = renderer.render(parse_request({**base, "objects": MOVE, "view": "direct"})).linear
    expected = renderer.render(parse_request({**base, "scene": "moved_by_hand", "view": "direct"})).linear
    np.testing.assert_allclose(moved, expected, rtol=1e-4, atol=1e-6)  # the same triangles, drawn alike
    still = renderer.render(parse_request(base)).linear
    moved = renderer.render(parse_request({**base, "objects": MOVE})).linear
    expected = renderer.render(parse_request({**base, "scene": "moved_by_hand"})).linear
    assert np.abs(moved - still).mean() > 0.01 * still.mean()  # the block did move
    # With GI the clouds differ (the scaled block's area changes what the by-hand scene samples), so
    # the ISMs differ in their points, not in their geometry: the images agree within that noise.
    assert np.abs(moved - expected).mean() < 0.02 * expected.mean()


@pytest.mark.parametrize("light", [None, {"type": "point", "position": [0.278, 0.5, 0.28]}])
def test_a_block_moved_to_the_edge_of_the_range_leaves_the_rest_of_the_frame_as_with_it_just_out_of_view(
        renderer, light):
    # The near planes came from the box of the scene as drawn: a block 1000 m away made the camera's 2 m,
    # with the camera 0.8 m from the box, and the frame came back black (found scripting the REST API).
    # Now they come from the scene's own size (renderer/maths.py: near_far).
    base = {"width": 48, "height": 48, "vpl_count": 64, **({"light": light} if light else {})}
    frames = {}
    for x in (400, 10000, -10000):
        request = parse_request({**base, "objects": {"tall_block": {"translate": [x, 0, 0]}}})
        frames[x] = renderer.render(request).linear
        direct = renderer.render(request.with_overrides(view="direct")).linear
        assert direct.mean() > 0.1, (x, direct.mean())
    assert frames[400].mean() > 0.15
    for x in (10000, -10000):
        np.testing.assert_allclose(frames[x], frames[400], rtol=1e-3, atol=1e-4)


def test_points_follow_the_moved_triangles(renderer):
    scene = load_scene("cornell_box")
    base = {"width": 32, "height": 32, "vpl_count": 16, "point_count": 2000, "seed": 3}
    renderer.render(parse_request({**base, "objects": MOVE}))
    points = np.frombuffer(renderer.pipeline.resources.buffer("points.position").read(), np.float32).reshape(-1, 4)
    cloud = renderer.scene("cornell_box").points
    transforms = resolve_objects(scene, parse_request({"objects": MOVE}).object_transforms())
    positions, _ = moved_geometry(scene, transforms, object_centres(scene))
    expected = np.einsum("mk,mkc->mc", cloud.barycentrics.astype(np.float64),
                         positions[cloud.triangle_ids].astype(np.float64))
    np.testing.assert_allclose(points[:, :3], expected, atol=2e-6)
    on_block = scene.object_ids[cloud.triangle_ids] == scene.object_names.index("tall_block")
    assert on_block.sum() > 50
    assert np.all(np.linalg.norm(points[on_block, :3] - cloud.positions[on_block], axis=1) > 1e-3)
    assert np.allclose(points[~on_block, :3], cloud.positions[~on_block], atol=1e-6)


def test_the_drawn_indexed_vertices_are_the_soup_and_move_with_their_objects(renderer):
    # The rasterising passes draw Scene.shared_vertices: every triangle must get its own three
    # vertices back, bit for bit, and a vertex may stand for uses in one object only.
    scene = load_scene("cornell_box")
    first, indices = scene.shared_vertices
    soup = np.concatenate([scene.positions, scene.normals, scene.uvs], axis=2).reshape(-1, 8)
    assert len(first) < len(soup) and indices.dtype == np.uint32 and len(indices) == len(soup)
    np.testing.assert_array_equal(soup[first][indices], soup)
    owners = np.repeat(scene.object_ids, 3)
    np.testing.assert_array_equal(owners[first][indices], owners)
    assert np.all(np.diff(first) > 0)  # in order of first use
    renderer.render(parse_request({"width": 16, "height": 16, "vpl_count": 4, "objects": MOVE}))
    gpu = renderer.scene("cornell_box")
    drawn = np.frombuffer(gpu.draw_vertices.read(), np.float32).reshape(-1, 8)
    transforms = resolve_objects(scene, parse_request({"objects": MOVE}).object_transforms())
    positions, normals = moved_geometry(scene, transforms, object_centres(scene))
    moved = np.concatenate([positions, normals, scene.uvs], axis=2).reshape(-1, 8)
    np.testing.assert_array_equal(drawn[indices], moved)
    assert not np.array_equal(moved, soup)


def test_moving_an_object_reruns_the_scene_passes_and_a_camera_move_does_not_redo_the_points(renderer):
    base = parse_request({"width": 32, "height": 32, "vpl_count": 16, "point_count": 2000})
    renderer.render(base)
    moved = renderer.render(base.with_overrides(objects=MOVE))
    assert {"gbuffer", "shadow", "rsm", "vpl", "points", "ism_splat", "indirect"} <= set(moved.ran)
    camera = renderer.render(base.with_overrides(objects=MOVE, camera={"position": [0.3, 0.28, -0.79]}))
    assert "points" not in camera.ran and "shadow" not in camera.ran and "gbuffer" in camera.ran


def test_object_requests_are_validated_naming_the_field(renderer):
    cases = [
        ({"objects": {"teapot": {"scale": 2}}}, "objects.teapot"),
        ({"objects": {"tall_block": {"scale": 0}}}, "objects.tall_block.scale"),
        ({"objects": {"tall_block": {"spin": 1}}}, "objects.tall_block.spin"),
        ({"objects": [1, 2]}, "objects"),
        ({"objects": {"tall_block": {"translate": [0, math.inf, 0]}}}, "objects.tall_block.translate[1]"),
    ]
    for body, field in cases:
        with pytest.raises(RequestError) as error:
            renderer.render(parse_request({"width": 16, "height": 16, "vpl_count": 4, **body}))
        assert error.value.field == field, (body, str(error.value))


def test_the_cornell_box_names_its_blocks_and_walls():
    names = load_scene("cornell_box").object_names
    assert {"short_block", "tall_block", "floor", "ceiling", "back_wall", "left_wall", "right_wall"} == set(names)


def test_picking_finds_the_object_under_a_point_of_the_frame(renderer):
    request = parse_request({"width": 64, "height": 64, "vpl_count": 4, "point_count": 1000, "objects": MOVE})
    renderer.render(request)
    frame = renderer.last_frame
    scene_gpu = renderer.scene("cornell_box")
    block = scene_gpu.positions[scene_gpu.scene.object_ids == scene_gpu.scene.object_names.index("tall_block")]
    # The centre of the moved block's front-facing top, projected into the frame.
    top = block.reshape(-1, 3).astype(np.float64)
    point = np.r_[top.mean(axis=0) + [0.0, 0.5 * (top[:, 1].max() - top.mean(axis=0)[1]), 0.0], 1.0]
    clip = frame.view_projection @ point
    x, y = (clip[0] / clip[3] + 1) / 2, (1 - clip[1] / clip[3]) / 2
    assert renderer.pick(request, x, y) == "tall_block"
    assert renderer.pick(request, 0.5, 0.02) == "ceiling"
    assert renderer.pick(request.with_overrides(camera={"target": [0.278, 2.0, -0.8001],
                                                       "position": [0.278, 0.273, -0.8]}), 0.5, 0.5) is None
