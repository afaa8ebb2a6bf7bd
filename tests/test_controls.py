"""The stream's camera and light controls as pure functions (no GL, no server)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from renderer.errors import RequestError
from server.stream import motion
from server.stream.protocol import FrameRate, pack_frame, unpack_frame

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
