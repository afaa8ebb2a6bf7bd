"""The stream's controls without a server: the motion functions, the controls value and its table, the
wire format."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from renderer.errors import RequestError
from server.stream import motion
from server.stream.controls import CONTROLS, Controls, display_only, moves
from server.stream.protocol import (
    FORMAT_PNG,
    FrameRate,
    hello_message,
    image_format,
    pack_frame,
    parse_message,
    scene_title,
    unpack_frame,
)

CAMERA = {"position": (0.0, 0.0, -2.0), "target": (0.0, 0.0, 0.0), "up": (0.0, 1.0, 0.0), "fov_y": 60.0}
LIGHT = {"position": (0.0, 1.0, 0.0), "target": (0.0, 0.0, 0.0)}


def test_orbit_keeps_the_distance_and_turns_by_the_yaw():
    turned = motion.orbit(CAMERA, 90.0, 0.0)
    assert turned is not CAMERA and CAMERA["position"] == (0.0, 0.0, -2.0), "the input is not changed"
    np.testing.assert_allclose(np.linalg.norm(turned["position"]), 2.0, rtol=1e-12)
    # Yaw 90 degrees moves the eye from -z to the side: (+-2, 0, 0).
    np.testing.assert_allclose(np.abs(turned["position"]), (2.0, 0.0, 0.0), atol=1e-12)


def test_orbit_stops_short_of_the_poles():
    camera = CAMERA
    for _ in range(20):
        camera = motion.orbit(camera, 0.0, 10.0)
    direction = np.array(camera["position"]) / np.linalg.norm(camera["position"])
    assert abs(direction[1]) < motion.POLE_LIMIT


def test_pan_moves_eye_and_target_together_by_the_view_height():
    moved = motion.pan(CAMERA, 0.5, 0.0)
    shift = np.array(moved["target"]) - np.array(CAMERA["target"])
    np.testing.assert_allclose(np.array(moved["position"]) - np.array(CAMERA["position"]), shift, atol=1e-12)
    height = 2.0 * 2.0 * math.tan(math.radians(30.0))
    assert np.linalg.norm(shift) == pytest.approx(0.5 * height)
    assert shift[1] == pytest.approx(0.0) and shift[2] == pytest.approx(0.0)


def test_zoom_scales_the_distance_and_refuses_wild_factors():
    closer = motion.zoom(CAMERA, 0.5)
    assert np.linalg.norm(closer["position"]) == pytest.approx(1.0)
    assert np.linalg.norm(motion.zoom(CAMERA, 1e-2)["position"]) >= motion.MIN_ZOOM_DISTANCE
    with pytest.raises(RequestError, match="zoom"):
        motion.zoom(CAMERA, 0.0)


def test_light_moves_with_the_image_plane_and_aims_about_world_up():
    moved = motion.move_light(LIGHT, CAMERA, 0.0, -0.25)
    np.testing.assert_allclose(np.array(moved["position"]) - np.array(LIGHT["position"]),
                               np.array(moved["target"]) - np.array(LIGHT["target"]), atol=1e-12)
    assert moved["position"][1] > LIGHT["position"][1], "dragging up (dy < 0) raises the light"
    aimed = motion.aim_light({"position": (0, 0, 0), "target": (0, 0, 1)}, 0.0, 0.0)
    np.testing.assert_allclose(aimed["target"], (0, 0, 1), atol=1e-12)
    aimed = motion.aim_light({"position": (0, 0, 0), "target": (0, 0, 1)}, 90.0, 0.0)
    np.testing.assert_allclose(np.abs(aimed["target"]), (1, 0, 0), atol=1e-12)


def test_a_view_dragged_out_and_back_comes_back_to_the_same_numbers():
    # The page's URL holds the settings that differ from the scene's: float noise of 1e-9 m after a key
    # and its opposite made a long URL of a view that had not moved.
    camera = {"position": (0.278, 0.273, -0.8), "target": (0.278, 0.273, 0.2796), "up": (0, 1, 0), "fov_y": 39.3}
    for yaw, pitch in ((5.0, 0.0), (0.0, 3.0), (7.0, -4.0)):
        back = motion.orbit(motion.orbit(camera, yaw, pitch), -yaw, -pitch)
        assert back["position"] == camera["position"], back
    assert motion.pan(motion.pan(camera, 0.1, 0.05), -0.1, -0.05)["position"] == camera["position"]
    light = {"type": "spot", "position": (0.3, 0.5, 0.2), "target": (0.3, 0.0, 0.25)}
    moved = motion.move_light(motion.move_light(light, camera, 0.07, 0.0), camera, -0.07, 0.0)
    assert moved["position"] == light["position"] and all(len(repr(v)) <= 9 for v in moved["target"]), moved


def test_a_dragged_light_follows_the_mouse_at_its_own_depth():
    # Its image moves by the drag, in fractions of the view height, whether it lies before or behind the
    # target (the shift at the target's depth moved a light 1.4x as deep by 73% of the mouse).
    eye, forward = np.array(CAMERA["position"]), np.array([0.0, 0.0, 1.0])  # CAMERA looks along +z
    height_at = 2.0 * math.tan(math.radians(CAMERA["fov_y"]) / 2)

    def on_screen(point):  # (right, up) in view heights; the camera's right is -x
        d = np.asarray(point) - eye
        return np.array([-d[0], d[1]]) / (d @ forward * height_at)

    for position in ((0.3, 0.2, 1.0), (-0.1, 0.1, -1.2)):
        light = {"type": "point", "position": position}
        moved = motion.move_light(light, CAMERA, 0.1, -0.05)["position"]
        np.testing.assert_allclose(on_screen(moved) - on_screen(position), (0.1, 0.05), atol=2e-6)  # DECIMALS
    beside = motion.move_light({"type": "point", "position": (0.5, 0.0, -2.0)}, CAMERA, 0.25, 0.0)["position"]
    assert abs(beside[0] - 0.5) > 0.05, "a light at the eye's depth still moves (as one at a tenth of the target's)"


def test_aiming_follows_the_drag_on_screen_whichever_way_the_beam_points():
    """The camera looks along +z, so its right is -x: a drag right moves the beam's spot right on
    screen, a drag up moves it up (away across the floor for a spot aimed down)."""
    down = {"type": "spot", "position": (0.0, 1.0, 0.0), "target": (0.0, 0.0, 0.0)}
    right = motion.aim_light(down, 10.0, 0.0, CAMERA)["target"]
    assert right[0] < -0.1 and abs(right[2]) < 1e-9, right
    up = motion.aim_light(down, 0.0, 10.0, CAMERA)["target"]
    assert up[2] > 0.1 and abs(up[0]) < 1e-9, up
    ahead = {"type": "spot", "position": (0.0, 0.0, -1.0), "target": (0.0, 0.0, 0.0)}
    turned = motion.aim_light(ahead, 10.0, 10.0, CAMERA)["target"]
    assert turned[0] < -0.1 and turned[1] > 0.1, turned
    sun = {"type": "directional", "direction": (0.0, -1.0, 0.0), "irradiance": (1.0, 1.0, 1.0)}
    assert motion.aim_light(sun, 10.0, 0.0, CAMERA)["direction"][0] < -0.1


@pytest.mark.parametrize("bad", [[1], [1, "a"], [1, float("nan")], [True, 1], "12", None])
def test_control_vectors_are_checked(bad):
    with pytest.raises(RequestError, match="orbit"):
        motion.parse_vector(bad, "orbit")


def test_frames_round_trip_and_the_rate_counts_deliveries():
    data = pack_frame(7, 320, 200, True, 12.5, b"\xff\xd8jpeg")
    header, payload = unpack_frame(data)
    assert header == {"frame_id": 7, "width": 320, "height": 200, "format": 1, "preview": True, "render_ms": 12.5}
    assert payload == b"\xff\xd8jpeg"
    rate = FrameRate(window=5)
    assert rate.tick(0.0) == 0.0
    assert FrameRate().tick(0.0, busy_s=0.25) == pytest.approx(4.0)  # a first frame: its own rate
    for i in range(1, 5):
        fps = rate.tick(i * 0.1)
    assert fps == pytest.approx(10.0)
    # A rest of 30 s between two frames is not a slow frame: the rate stays that of the busy frames.
    assert rate.tick(30.4) == pytest.approx(10.0)
    assert rate.tick(30.5) == pytest.approx(10.0)
    # A slow frame (4 s of rendering) counts: its interval is busy time.
    assert rate.tick(34.5, busy_s=4.0) < 5.0
    # A drag after slow samples: within a second its previews' own rate, not theirs averaged with the samples.
    rate, now = FrameRate(), 0.0
    for busy in (4.0, 10.0) + (0.05,) * 20:
        now += busy
        fps = rate.tick(now, busy_s=busy)
    assert fps == pytest.approx(20.0, rel=0.01)


def test_lights_move_and_turn_as_their_type_does():
    sun = {"type": "directional", "direction": (0.0, -1.0, 1.0), "irradiance": (1.0, 1.0, 1.0)}
    moved = motion.move_light(sun, CAMERA, 0.25, 0.0)
    assert "position" not in moved and moved["direction"] != sun["direction"], "a sun turns instead"
    np.testing.assert_allclose(moved["direction"], motion.aim_light(sun, 22.5, 0.0, CAMERA)["direction"], atol=1e-12)
    down = {**sun, "direction": (0.0, -1.0, 0.0)}  # turned about the view's right: it has no own right axis
    assert motion.move_light(down, CAMERA, 0.0, -0.25)["direction"][2] > 0.3, "a drag up tips it away"
    point = {"type": "point", "position": (0.0, 1.0, 0.0)}
    assert motion.aim_light(point, 30.0, 10.0) == point, "a point light shines everywhere"
    assert motion.move_light({"type": "laser"}, CAMERA, 0.1, 0.0) == {"type": "laser"}, "left to the request"


# -- the controls value and its table ---------------------------------------------------------------
DEFAULTS = {"camera": CAMERA, "light": {"type": "spot", **LIGHT, "intensity": (1.0, 1.0, 1.0)}, "exposure": 0.5,
            "objects": ["tall_block"]}
START = Controls("cornell_box", {"width": 64, "height": 48}).for_scene("cornell_box", DEFAULTS)


def test_the_table_gives_the_known_motion_and_display_only_controls():
    assert {"orbit", "pan", "zoom", "light_aim", "light_move", "object_move", "object_rotate"} == {
        key for key, control in CONTROLS.items() if control.motion}
    assert {"exposure", "tone_map", "quality", "reference", "object"} == {
        key for key, control in CONTROLS.items() if control.display_only}
    assert "vpl_count" in CONTROLS and "samples" not in CONTROLS, "the stream owns samples"
    assert moves({"orbit": [1, 0]}) and not moves({"interactive": True})
    assert display_only({"exposure": 1.0, "quality": 50}) and not display_only({"exposure": 1.0, "vpl_count": 8})


def test_a_message_gives_a_new_value_and_leaves_the_old_one():
    moved = START.apply({"orbit": [90, 0], "vpl_count": 8, "quality": 60}, DEFAULTS)
    assert START.camera == CAMERA and START.fields == {"width": 64, "height": 48, "exposure": 0.5}
    np.testing.assert_allclose(np.abs(moved.camera["position"]), (2.0, 0.0, 0.0), atol=1e-12)
    settings = moved.settings()
    assert settings["vpl_count"] == 8 and settings["quality"] == 60 and settings["light"] == moved.lights[0]
    again = moved.apply({"scene": "cornell_box", "exposure": 2.0}, DEFAULTS)
    assert again.camera == CAMERA and again.fields["exposure"] == 2.0, "a new scene, then the message's fields"


def test_light_controls_select_edit_and_retype_a_light():
    two = START.apply({"lights": [{"type": "spot"}, {"type": "point", "position": [0, 1, 0]}], "light_index": 1,
                       "light": {"intensity": [2, 2, 2]}}, DEFAULTS)
    assert two.light_index == 1 and two.light == {"type": "point", "position": [0, 1, 0], "intensity": [2, 2, 2]}
    retyped = START.apply({"light": {"type": "point"}}, DEFAULTS)
    assert set(retyped.light) == {"type", "position", "intensity"}, "only the fields a point light has"


def test_a_light_retyped_and_moved_in_one_message_moves_as_its_new_type():
    # A light retyped by `lights` has only its type until a frame resolves it: the motion completes it
    # from the scene's light first, as two messages would (a sun had no direction to turn: KeyError).
    from dataclasses import asdict

    from renderer.lights import make_light
    from server.requests import default_light

    for kind, drag in (("directional", "light_move"), ("directional", "light_aim"), ("point", "light_move")):
        whole = asdict(make_light({"type": kind}, default_light(DEFAULTS), "light"))
        once = START.apply({"lights": [{"type": kind}], drag: [0.25, 0.1]}, DEFAULTS)
        twice = START.apply({"lights": [whole]}, DEFAULTS).apply({drag: [0.25, 0.1]}, DEFAULTS)
        assert once.light == twice.light and once.light != whole, (kind, drag)
    for light, field in (({"type": "laser"}, "light.type"), ({"position": "up"}, "light.position")):
        with pytest.raises(RequestError, match=field):  # refused as a frame would refuse it, not a KeyError
            START.apply({"light": light, "light_move": [0.1, 0.0]}, DEFAULTS)


@pytest.mark.parametrize(("message", "field"), [
    ({"quality": 0}, "quality"), ({"max_samples": True}, "max_samples"), ({"camera": [1]}, "camera"),
    ({"lights": []}, "lights"), ({"light_index": 1}, "light_index"), ({"light": None}, "light"),
    ({"objects": []}, "objects"), ({"interactive": "yes"}, "interactive"), ({"scene": 5}, "scene"),
    ({"object_move": [1]}, "object"), ({"object": "tall_block", "object_move": [1]}, "object_move"),
    ({"zoom": 0}, "zoom"), ({"reset_view": "no"}, "reset_view"), ({"reset_view": 1}, "reset_view"),
    ({"cancel": "x"}, "cancel"), ({"reset_view": False}, "reset_view"), ({"resume": False}, "resume"),
])
def test_a_bad_control_is_an_error_naming_it(message, field):
    with pytest.raises(RequestError) as error:
        START.apply(message, DEFAULTS)
    assert error.value.field == field


def test_scalar_controls_say_what_they_take_and_whole_floats_are_integers():
    with pytest.raises(RequestError, match="zoom: must be a finite number$"):
        START.apply({"zoom": "x"}, DEFAULTS)
    assert START.apply({"quality": 50.0, "max_samples": 8.0}, DEFAULTS).quality == 50
    with pytest.raises(RequestError, match="quality: must be an integer"):
        START.apply({"quality": 50.5}, DEFAULTS)


def test_a_pick_is_a_point_of_the_frame():
    assert CONTROLS["pick"].parse("pick", [0.25, 1]) == (0.25, 1.0)
    with pytest.raises(RequestError, match="pick"):
        CONTROLS["pick"].parse("pick", [2, 0])


def test_the_hello_carries_the_catalogues_the_page_builds_from():
    from server.settings import Settings

    hello = json.loads(hello_message([{"name": "sibenik/sibenik.obj", "builtin": False, "credits": ""}], {},
                                     Settings(max_reference_paths=2**26), START.settings(), []))
    assert hello["limits"]["max_reference_paths"] == 2**26 and hello["limits"]["fit_max_side"] == 640
    assert hello["scenes"][0]["title"] == "Sibenik (OBJ)"
    assert "gbuffer.normal" in hello["camera_views"] and "ism.filled" not in hello["camera_views"]
    assert "virtual point lights" in hello["fields"]["vpl_count"]["doc"] and hello["fields"]["vpl_count"]["hi"] == 4096
    assert {m["name"]: m["kind"] for m in hello["methods"]}["reference"] == "path_traced"
    assert hello["method_views"]["reference"] == ["final", "indirect", "direct"]
    assert "final" in hello["legends"] and {"spot", "point", "directional"} <= set(hello["light_types"])
    with pytest.raises(RequestError, match="unknown control"):
        parse_message('{"warp": 1}', CONTROLS)


def test_a_buffer_view_goes_as_png_and_scenes_have_titles():
    png = pack_frame(3, 16, 16, False, 1.0, b"\x89PNG\r\n", image_format(b"\x89PNG\r\n"))
    assert unpack_frame(png)[0]["format"] == FORMAT_PNG and image_format(b"\xff\xd8") == 1
    assert scene_title({"name": "cornell_box", "builtin": True}) == "Cornell box"
    assert scene_title({"name": "sponza/sponza.glb", "builtin": False}) == "Sponza (glTF)"


# -- the selected object, the orbit's pivot, the path budget -----------------------------------------
def test_an_object_is_selected_then_moved_and_a_bad_one_is_refused():
    selected = START.apply({"object": "tall_block"}, DEFAULTS)
    assert selected.object == "tall_block" and selected.settings()["object"] == "tall_block"
    moved = selected.apply({"object_move": [0.1, 0.0]}, DEFAULTS)
    assert moved.objects["tall_block"]["translate"][0] != 0, "the selected object moves"
    assert START.apply({"object": None}, DEFAULTS).object is None
    with pytest.raises(RequestError) as error:
        START.apply({"object": "teapot"}, DEFAULTS)
    assert error.value.field == "object"
    assert moved.for_scene("cornell_box", DEFAULTS).object is None, "a new scene selects nothing"


def test_the_orbit_turns_about_the_scene_centre_seen_from_outside():
    camera = {"position": (0.0, 0.0, -2.0), "target": (0.0, 0.0, -1.0), "up": (0.0, 1.0, 0.0), "fov_y": 60.0}
    bounds = [[-0.5, -0.5, -0.5], [0.5, 0.5, 0.5]]
    pivoted = motion.pivot_on_axis(camera, bounds)
    np.testing.assert_allclose(pivoted["target"], (0.0, 0.0, 0.0), atol=1e-12)  # the same view, deeper
    turned = START.apply({"camera": camera, "orbit": [90, 0]}, {**DEFAULTS, "bounds": bounds})
    np.testing.assert_allclose(np.abs(turned.camera["position"]), (2.0, 0.0, 0.0), atol=1e-9)
    inside = {**camera, "position": (0.0, 0.0, 0.2)}
    assert motion.pivot_on_axis(inside, bounds) == inside, "inside the scene: about the target"
    assert motion.pivot_on_axis(camera, None) == camera


def test_a_path_traced_view_is_made_to_fit_the_path_budget():
    from server.stream.reference import fit_paths

    fields = {"width": 640, "height": 640, "method": "reference"}
    fit_paths(fields, 2**26)  # 256 spp by default: 512 x 512 fits
    assert (fields["width"], fields["height"]) == (512, 512)
    small = {"width": 256, "height": 128, "reference_spp": 64}
    fit_paths(small, 2**26)
    assert (small["width"], small["height"]) == (256, 128), "within the budget: as asked"


def test_a_measurement_keeps_the_views_size_and_takes_the_samples_the_path_budget_allows():
    from renderer.request import parse_request
    from server.stream.protocol import MIN_FITTED_SPP
    from server.stream.reference import fit_reference_spp

    fit = fit_reference_spp(parse_request({"width": 640, "height": 640}), 2**26)  # Fit's size on a laptop
    assert (fit.width, fit.height, fit.reference_spp) == (640, 640, 163)  # 2^26 / 640^2 = 163.8
    asked = parse_request({"width": 256, "height": 256, "reference_spp": 64})
    assert fit_reference_spp(asked, 2**26) == asked, "within the budget: as asked"
    huge = parse_request({"width": 4096, "height": 4096})  # 4 spp would fit: too few to measure with
    assert fit_reference_spp(huge, 2**26).reference_spp == 256 and MIN_FITTED_SPP > 2**26 // 4096**2


def test_the_stream_picks_as_the_renderer_does_and_outlines_moved_objects():
    from dataclasses import asdict

    from renderer.maths import look_at, perspective
    from renderer.scenes import load_scene
    from renderer.scenes.objects import pick_object
    from server.stream.geometry import _load

    scene, geometry = load_scene("cornell_box"), _load("cornell_box")
    camera = asdict(scene.default_camera)
    view_projection = perspective(camera["fov_y"], 1.0, 0.01, 10.0) @ look_at(
        np.array(camera["position"]), np.array(camera["target"]), np.array(camera["up"]))
    for x, y in np.random.default_rng(1).random((60, 2)):
        assert geometry.pick(camera, 1.0, x, y, {})[0] == pick_object(scene, scene.positions, view_projection, x, y)
    assert geometry.pick(camera, 1.0, 0.01, 0.01, {}) == (None, None)
    name, point = geometry.pick(camera, 1.0, 0.5, 0.5, {})
    assert name == "tall_block" and 0.0 < point[2] < 0.56
    # The tall block moved aside: the ray through the middle now hits what was behind it, and its
    # outline moved with it.
    moved = {"tall_block": {"translate": (0.3, 0.0, 0.0)}}
    assert geometry.pick(camera, 1.0, 0.5, 0.5, moved)[0] != "tall_block"
    before, after = np.array(geometry.outline("tall_block", {})), np.array(geometry.outline("tall_block", moved))
    np.testing.assert_allclose(after - before, [[0.3, 0.0, 0.0]] * 8, atol=1e-5)


def test_the_streams_scene_box_is_the_renderers_and_is_computed_once_per_load():
    """Every control message asks for the orbit's pivot (the scene's box); computed again each time it
    took 10 ms of the event loop in Sibenik, which every control then waited for."""
    from renderer.scenes import load_scene
    from server.stream.geometry import _load

    geometry = _load("cornell_box")
    assert "bounds" in vars(geometry), "the loader computes the box, in its own thread"
    np.testing.assert_allclose(geometry.bounds, load_scene("cornell_box").bounds, atol=1e-6)
    assert geometry.bounds is geometry.bounds


def test_a_message_never_carries_a_bare_nan_or_infinity():
    from server.stream.protocol import encode_message

    text = encode_message("stats", value=float("nan"), nested={"a": [1.0, float("inf")]}, fine=2.5)
    assert json.loads(text) == {"type": "stats", "value": None, "nested": {"a": [1.0, None]}, "fine": 2.5}


def test_the_stream_says_what_it_takes_instead_of_samples():
    from server.stream.protocol import parse_message

    with pytest.raises(RequestError, match="samples: the stream accumulates .* send max_samples"):
        parse_message('{"samples": 4}', CONTROLS)
