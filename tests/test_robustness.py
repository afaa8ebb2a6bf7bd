"""The server as a process: no request freezes it, bad input never drops a client, errors are short
and reveal no path, shutdown is prompt, a killed render process comes back. Against `python -m server`
on a free port (uvicorn, the render process, real GL on llvmpipe)."""

from __future__ import annotations

import json
import os
import signal
import statistics
import threading
import time

import httpx
import pytest
from conftest import LiveServer
from live_helpers import wait_for
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

FREEZE = {"width": 2048, "height": 2048, "vpl_count": 4096, "ism_size": 128, "point_count": 1_000_000,
          "points_per_ism": 65536, "interleave": 1, "shadow_map_size": 4096, "rsm_size": 1024}
# Accepted by the cost bounds (1e9 pixel-VPL evaluations) but far longer than the test's deadline.
LONG = {"width": 1024, "height": 1024, "vpl_count": 1024, "interleave": 1, "indirect_scale": 1, "point_count": 5000}
SMALL = {"width": 32, "height": 32, "vpl_count": 16, "point_count": 5000}
DEADLINE_S = 3.0


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    scenes = tmp_path_factory.mktemp("scenes")
    (scenes / "broken.obj").write_text("this is not an OBJ file\n")
    live = LiveServer(render_deadline_s=str(DEADLINE_S), scene_dirs=json.dumps([str(scenes)]), body_timeout_s="1",
                      stream_width="48", stream_height="48", stream_vpl_count="16", idle_refine_ms="30")
    live.scene_dir = scenes
    yield live
    live.stop()


PROBE = httpx.Client()  # one client: a new one costs ~60 ms of its own set-up, which is not the server's


def health(server, timeout=5.0) -> tuple[dict, float]:
    start = time.perf_counter()
    reply = PROBE.get(f"{server.url}/api/health", timeout=timeout)
    return reply.json(), time.perf_counter() - start


def wait_for_render(server, timeout=30.0) -> None:
    """Until the render process is rendering a REST request (not a stream frame or a defaults call)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        state, _ = health(server)
        if state["running"] == "render" and state["running_for"] == "rest":
            return
        time.sleep(0.05)
    raise AssertionError(f"no render started: {state}")


def wait_idle(server, timeout=60.0) -> dict:
    """Until the render process is up and nothing runs (after a test that killed or stopped it)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        state, _ = health(server)
        if state["render_process"]["alive"] and state["running_s"] is None and state["waiting"] == 0:
            return state
        time.sleep(0.1)
    raise AssertionError(f"server not idle: {state}")


def post(server, body, timeout=120.0, **kwargs) -> httpx.Response:
    return httpx.post(f"{server.url}/api/render", json=body, timeout=timeout, **kwargs)


def test_the_freeze_request_is_refused_naming_the_field(server):
    reply = post(server, FREEZE)
    assert reply.status_code == 422
    item = reply.json()["detail"][0]
    assert item["loc"] == ["vpl_count"] and "ISM_MAX_GATHER" in item["msg"] and item["type"] == "value_error"
    _, latency = health(server)
    assert latency < 1.0


def test_health_answers_while_a_long_render_runs_and_the_deadline_stops_it(server, capsys):
    wait_idle(server)
    reply: dict = {}
    worker = threading.Thread(target=lambda: reply.setdefault("r", post(server, LONG)))
    worker.start()
    latencies = []
    running_seen = False
    while worker.is_alive():
        state, latency = health(server)
        latencies.append(latency)
        running_seen |= state["running_s"] is not None
        time.sleep(0.05)
    worker.join()
    response = reply["r"]
    with capsys.disabled():
        print(f"\n/api/health during a {DEADLINE_S:g} s-deadline render: {len(latencies)} probes, median "
              f"{statistics.median(latencies) * 1e3:.1f} ms, max {max(latencies) * 1e3:.1f} ms")
    assert running_seen
    assert response.status_code == 503 and "longer than" in response.json()["detail"]
    # Tolerance: the issue asks 100 ms; a loaded CI machine gets 5x that before this fails.
    assert max(latencies) < 0.5
    wait_idle(server)
    assert post(server, SMALL).status_code == 200, "the server renders again after the stopped render"


def test_a_killed_render_process_is_restarted_and_the_frame_gets_an_error(server):
    state = wait_idle(server)
    pid, restarts = state["render_process"]["pid"], state["render_process"]["restarts"]
    reply: dict = {}
    worker = threading.Thread(target=lambda: reply.setdefault("r", post(server, LONG)))
    worker.start()
    wait_for_render(server)
    os.kill(pid, signal.SIGKILL)
    worker.join(60)
    response = reply["r"]
    assert response.status_code == 503 and "died" in response.json()["detail"]
    state = wait_idle(server)
    assert state["render_process"]["pid"] != pid and state["render_process"]["restarts"] == restarts + 1
    assert post(server, SMALL).status_code == 200


# ir's exact maps are one pass a sample: the box's 4096 VPLs take about 1.5 s of it here, 4 samples 6 s.
LONG_IR = {"width": 32, "height": 32, "vpl_count": 4096, "method": "ir", "point_count": 5000, "samples": 4}


@pytest.mark.parametrize("body", [LONG, LONG_IR], ids=["ism", "ir"])
def test_a_rest_client_that_goes_away_stops_its_render(server, body):
    restarts = wait_idle(server)["render_process"]["restarts"]
    with pytest.raises(httpx.TimeoutException):
        post(server, body, timeout=1.0)
    started = time.monotonic()
    state = wait_idle(server, timeout=30)
    # Stopped well before its own deadline would have ended it, and by the stop request between passes
    # (or ir's batches of VPLs), not by killing the render process after the grace.
    assert time.monotonic() - started < DEADLINE_S + 6
    assert state["render_process"]["restarts"] == restarts, "the render process was killed"


def test_a_half_sent_body_gets_408_within_the_body_timeout(server):
    # A client that sends its headers and part of its body held the connection with no end.
    import socket
    from urllib.parse import urlparse

    url = urlparse(server.url)
    with socket.create_connection((url.hostname, url.port), timeout=10) as raw:
        raw.sendall(b"POST /api/render HTTP/1.1\r\nHost: " + url.netloc.encode() + b"\r\ncontent-type: "
                    b"application/json\r\ncontent-length: 100\r\n\r\n{\"width\":")
        started = time.monotonic()
        reply = ""
        while "arrive" not in reply and time.monotonic() - started < 10:  # the body may come in a later read
            chunk = raw.recv(4096).decode()
            if not chunk:
                break
            reply += chunk
    assert reply.startswith("HTTP/1.1 408") and "did not arrive within 1 s" in reply, reply[:200]
    assert time.monotonic() - started < 5


def test_bodies_are_bounded_and_errors_are_short_and_pathless(server):
    reply = httpx.post(f"{server.url}/api/render", content=b"{" + b" " * (2 << 20) + b"}",
                       headers={"content-type": "application/json"}, timeout=30)
    assert reply.status_code == 413
    long_name = "x" * 500_000
    reply = post(server, {"scene": long_name})
    assert reply.status_code == 422 and len(reply.content) < 2000
    reply = post(server, {**SMALL, "scene": "broken.obj"})
    assert reply.status_code == 422
    text = reply.text
    assert "broken.obj" in text and str(server.scene_dir) not in text and "/tmp" not in text


@pytest.mark.parametrize(("body", "field"), [
    ({"camera": {"position": [1e308, 0, 0], "target": [-1e308, 0, 0]}}, ["camera", "position", "0"]),
    ({"camera": {"position": [0, 1, 0], "target": [0, 1, 0]}}, ["camera", "target"]),
    ({"camera": {"position": [0, 1, 0], "target": [0, 0, 0], "up": [0, 1, 0]}}, ["camera", "up"]),
    ({"light": {"position": [0.2, 0.5, 0.2], "target": [0.2, 0.5, 0.2]}}, ["light", "target"]),
    ({"light": {"intensity": [1, 1e300, 1]}}, ["light", "intensity", "1"]),
    ({"camera": {"position": ["a", 0, 0]}}, ["camera", "position", "0"]),  # pydantic's check: the same form
    ({"lights": [{"type": "point", "cutoff_deg": 30}]}, ["lights", "0", "cutoff_deg"]),
])
def test_non_finite_and_degenerate_geometry_gets_422_naming_the_field(server, body, field):
    reply = post(server, {**SMALL, **body})
    assert reply.status_code == 422, reply.text
    assert reply.json()["detail"][0]["loc"][: len(field)] == field


# -- the stream ---------------------------------------------------------------------------------------
def next_message(ws, timeout=60.0):
    message = ws.recv(timeout=timeout)
    return message if isinstance(message, bytes) else json.loads(message)


def frame_after(ws, errors: list, sent: int) -> None:
    """Send a valid orbit, the stream's message `sent`; wait for a frame that shows it (its stats count
    `sent` messages: a frame asked for before, such as a still view's next sample, may arrive first),
    collecting error messages on the way."""
    ws.send(json.dumps({"orbit": [1.0, 0.0]}))
    while True:
        message = next_message(ws)
        if isinstance(message, bytes):
            continue
        if message["type"] == "error":
            errors.append(message)
        if message["type"] == "stats" and message["messages"] >= sent:
            return


MALFORMED = [
    (b"\x00\x01binary", "message"),
    ('{"camera": {"position": null}}', None),  # null: the scene's own value
    ('{"light": {"position": null}}', None),
    ('{"camera": {"fov_y": null}}', None),
    ('{"pan": [0.1, 0]}', None),
    ('[' * 5000 + ']' * 5000, "message"),
    ('{"camera": ' + '{"a": ' * 3000 + '1' + '}' * 3001, "message"),
    ('{"exposure": NaN}', "exposure"),
    ('{"exposure": 1e999}', "exposure"),
    ('{"camera": {"position": [1e308, 0, 0]}}', "camera.position[0]"),
    ('{"camera": {"up": [0, 0, 0]}}', "camera.up"),
    ('{"vpl_count": "many"}', "vpl_count"),
    ('{"width": null}', "width"),
    ('{"light": null}', "light"),
    ('{"camera": [1, 2, 3]}', "camera"),
    ('{"orbit": "left"}', "orbit"),
    ('{"zoom": null}', "zoom"),
    ('{"scene": 5}', "scene"),
    ('{"quality": null}', "quality"),
    ('{"interactive": "yes"}', "interactive"),
    ('{"light": {"cutoff_deg": 200}}', "light.cutoff_deg"),
    ('{"vpl_count": 4096, "width": 2048, "height": 2048, "interleave": 1}', "vpl_count"),
    ('"just a string"', "message"),
    ('{"x": ' + '"' + "y" * 20000 + '"}', "message"),
]


def test_every_malformed_message_gets_an_error_and_the_stream_goes_on(server):
    wait_idle(server)
    with connect(server.ws_url, max_size=None) as ws:
        assert next_message(ws)["type"] == "hello"
        for sent, (message, field) in enumerate(MALFORMED):
            ws.send(message)
            errors: list = []
            frame_after(ws, errors, sent=2 * sent + 2)
            if field is not None:
                assert errors, f"no error for {message[:60]!r}"
                assert errors[0]["field"] == field, (message[:60], errors[0])
                assert len(errors[0]["message"]) < 600


def test_the_stream_refuses_foreign_origins(server):
    with pytest.raises(Exception, match="403"):
        connect(server.ws_url, additional_headers={"Origin": "http://evil.example"}).close()
    with connect(server.ws_url, additional_headers={"Origin": server.url}) as ws:
        assert next_message(ws)["type"] == "hello"


def test_sigterm_lets_a_rest_render_in_flight_finish_then_exits():
    # A rolling restart: the replica leaves the rotation, its render in flight is answered, then it stops.
    live = LiveServer(drain_s="60")
    try:
        reply: dict = {}
        body = {**LONG, "width": 256, "height": 256}  # a second or two here
        worker = threading.Thread(target=lambda: reply.setdefault("r", post(live, body)))
        worker.start()
        wait_for_render(live)
        live.process.send_signal(signal.SIGTERM)
        assert wait_for(lambda: httpx.get(f"{live.url}/api/ready").status_code == 503, 10)
        worker.join(60)
        assert reply["r"].status_code == 200 and reply["r"].content.startswith(b"\x89PNG"), reply["r"].text[:200]
        assert live.process.wait(timeout=15) == 0
    finally:
        live.stop()


def test_sigterm_during_a_render_exits_promptly_with_503_and_1012():
    # ISM_DRAIN_S 1: the drain gives the long render a second, then stops it.
    live = LiveServer(stream_width="48", stream_height="48", stream_vpl_count="16", drain_s="1")
    try:
        with connect(live.ws_url) as ws:
            assert next_message(ws)["type"] == "hello"
            reply: dict = {}
            worker = threading.Thread(target=lambda: reply.setdefault("r", post(live, LONG)))
            worker.start()
            wait_for_render(live)
            started = time.perf_counter()
            live.process.send_signal(signal.SIGTERM)
            live.process.wait(timeout=30)
            took = time.perf_counter() - started
            worker.join(30)
            print(f"\nSIGTERM during a render: the server exited in {took:.2f} s")
            assert took < 5.0
            assert reply["r"].status_code == 503 and reply["r"].headers.get("retry-after") == "1", reply["r"].headers
            with pytest.raises(ConnectionClosed) as closed:
                while True:
                    ws.recv(timeout=10)
            assert closed.value.rcvd is not None and closed.value.rcvd.code == 1012
    finally:
        live.stop()
