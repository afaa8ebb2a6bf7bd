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
from server.stream.protocol import FrameRate, hello_message, pack_frame, parse_message, unpack_frame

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


def test_lights_move_and_turn_as_their_type_does():
    sun = {"type": "directional", "direction": (0.0, -1.0, 1.0), "irradiance": (1.0, 1.0, 1.0)}
    moved = motion.move_light(sun, CAMERA, 0.25, 0.0)
    assert "position" not in moved and moved["direction"] != sun["direction"], "a sun turns instead"
    np.testing.assert_allclose(moved["direction"], motion.aim_light(sun, 22.5, 0.0)["direction"], atol=1e-12)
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
    assert {"exposure", "tone_map", "quality", "reference"} == {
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


@pytest.mark.parametrize(("message", "field"), [
    ({"quality": 0}, "quality"), ({"max_samples": True}, "max_samples"), ({"camera": [1]}, "camera"),
    ({"lights": []}, "lights"), ({"light_index": 1}, "light_index"), ({"light": None}, "light"),
    ({"objects": []}, "objects"), ({"interactive": "yes"}, "interactive"), ({"scene": 5}, "scene"),
    ({"object_move": [1]}, "object"), ({"object": "tall_block", "object_move": [1]}, "object_move"),
    ({"zoom": 0}, "zoom"),
])
def test_a_bad_control_is_an_error_naming_it(message, field):
    with pytest.raises(RequestError) as error:
        START.apply(message, DEFAULTS)
    assert error.value.field == field


def test_a_pick_is_a_point_of_the_frame():
    assert CONTROLS["pick"].parse("pick", [0.25, 1]) == (0.25, 1.0)
    with pytest.raises(RequestError, match="pick"):
        CONTROLS["pick"].parse("pick", [2, 0])


def test_the_hello_carries_the_catalogues_the_page_builds_from():
    hello = json.loads(hello_message([], {}, 640, START.settings(), []))
    assert {m["name"]: m["kind"] for m in hello["methods"]}["reference"] == "path_traced"
    assert hello["method_views"]["reference"] == ["final", "indirect", "direct"]
    assert "final" in hello["legends"] and {"spot", "point", "directional"} <= set(hello["light_types"])
    with pytest.raises(RequestError, match="unknown control"):
        parse_message('{"warp": 1}', CONTROLS)
