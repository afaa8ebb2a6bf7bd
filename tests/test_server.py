"""REST and WebSocket through FastAPI's TestClient against the real renderer on small frames."""

from __future__ import annotations

import concurrent.futures
import io
import json
import re
import time

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image

from renderer.request import parse_request
from server import Settings, create_app
from server.reference_jobs import reference_available
from server.render_process import Output
from server.stream.protocol import FRAME_HEADER, FRAME_MAGIC
from server.worker import QueueFull, RenderWorker

SMALL = {"width": 48, "height": 48, "vpl_count": 16, "point_count": 5000}


@pytest.fixture(scope="module")
def client():
    settings = Settings(stream_width=64, stream_height=64, stream_vpl_count=16, max_clients=6,
                        max_pixels=512 * 512, idle_refine_ms=50, allowed_hosts=["testserver"])
    with TestClient(create_app(settings)) as test_client:
        yield test_client


def test_health_scenes_and_docs(client):
    health = client.get("/api/health").json()
    assert health["status"] == "ok" and "renderer" in health["device"]
    scenes = client.get("/api/scenes").json()
    names = [s["name"] for s in scenes["scenes"]]
    assert scenes["default"] == "cornell_box" and "cornell_box" in names
    schema = client.get("/openapi.json").json()
    assert "/api/render" in schema["paths"]


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_the_api_pages_load_nothing_from_outside_the_server(client, page):
    # A lab without internet access: every script, style sheet and icon of the page comes from here.
    html = client.get(page)
    assert html.status_code == 200
    assets = re.findall(r'(?:src|href)="([^"]+)"', html.text) + re.findall(r"url: '([^']+)'", html.text)
    assert assets and not [a for a in assets if "//" in a], assets
    for asset in assets:
        assert client.get(asset).status_code == 200, asset


def test_render_returns_png_jpeg_and_npy(client):
    png = client.post("/api/render", json=SMALL)
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    assert Image.open(io.BytesIO(png.content)).size == (48, 48)
    jpeg = client.post("/api/render", json=SMALL, headers={"Accept": "image/jpeg"})
    assert jpeg.headers["content-type"] == "image/jpeg"
    assert Image.open(io.BytesIO(jpeg.content)).format == "JPEG"
    npy = client.post("/api/render", json={**SMALL, "format": "npy", "view": "indirect"})
    assert npy.headers["content-type"] == "application/x-npy"
    radiance = np.load(io.BytesIO(npy.content))
    assert radiance.shape == (48, 48, 3) and radiance.dtype == np.float32 and radiance.max() > 0


def test_the_accept_header_is_read_with_its_q_values_and_nothing_of_the_encoding_is_ignored(client):
    from server.routes.render import choose_format

    assert choose_format(None, "application/x-npy;q=0.1, image/jpeg;q=0.9") == "jpeg"
    assert choose_format(None, "image/jpeg;q=0, image/png") == "png"  # q=0: not this one
    assert choose_format(None, "image/jpeg, application/x-npy") == "jpeg"  # a tie: the header's order
    assert choose_format(None, "text/html, */*;q=0.8") == "png" and choose_format("npy", "image/jpeg") == "npy"
    assert choose_format(None, "application/x-npy;q=0.5, */*") == "png"  # the wildcard's default, preferred
    reply = client.post("/api/render", json=SMALL, headers={"Accept": "application/x-npy;q=0.1, image/jpeg;q=0.9"})
    assert reply.headers["content-type"] == "image/jpeg"
    # Every format refused: 406, not a PNG; a weight that is no number in [0, 1]: 400, not a guess.
    for accept, status in (("image/png;q=0, image/jpeg;q=0, application/x-npy;q=0", 406), ("*/*;q=0", 406),
                           ("application/x-npy; q=1.5", 400), ("image/png;q=abc", 400)):
        reply = client.post("/api/render", json=SMALL, headers={"Accept": accept})
        assert reply.status_code == status and "Accept" in reply.json()["detail"], (accept, reply.text)
    for body, params, field in (({**SMALL, "quality": 50}, None, "quality"),
                                ({**SMALL, "format": "npy", "quality": 50}, None, "quality"),
                                (SMALL, {"format": "jpeg"}, "format")):
        refused = client.post("/api/render", json=body, params=params)
        assert refused.status_code == 422 and refused.json()["detail"][0]["loc"] == [field], refused.text
    assert client.post("/api/render", json={**SMALL, "format": "jpeg", "quality": 50}).status_code == 200
    # The document lists the three image types for a 200, and no JSON it never sends.
    content = client.get("/openapi.json").json()["paths"]["/api/render"]["post"]["responses"]["200"]["content"]
    assert set(content) == {"image/png", "image/jpeg", "application/x-npy"}, content


def test_rest_npy_equals_a_direct_render(client, renderer):
    body = {**SMALL, "view": "final", "format": "npy", "light": {"intensity": [2, 1, 1]}}
    served = np.load(io.BytesIO(client.post("/api/render", json=body).content))
    fields = {k: v for k, v in body.items() if k != "format"}
    local = renderer.render(parse_request(fields)).linear
    np.testing.assert_allclose(served, local, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(("body", "location"), [
    ({"colour": 1}, ["colour"]),
    ({"width": 5}, ["width"]),
    ({"vpl_count": 10_000}, ["vpl_count"]),
    ({"light": {"cutoff_deg": 120}}, ["light", "cutoff_deg"]),
    ({"camera": {"fov": 30}}, ["camera", "fov"]),
    ({"view": "nonsense"}, ["view"]),
    ({"scene": "/etc/passwd"}, ["scene"]),
    ({"point_count": 2000, "points_per_ism": 4000}, ["points_per_ism"]),
    ({"width": 2048, "height": 2048}, ["width"]),
    ({"format": "gif"}, ["format"]),
])
def test_bad_render_requests_get_422_naming_the_field(client, body, location):
    response = client.post("/api/render", json={**SMALL, **body})
    assert response.status_code == 422, response.text
    assert response.json()["detail"][0]["loc"][: len(location)] == location


def receive_frame(ws):
    """Next binary frame and the stats that follow it (skipping other text messages)."""
    while True:
        message = ws.receive()
        if message.get("bytes") is not None:
            data = message["bytes"]
            magic, frame_id, width, height, fmt, flags, _, render_ms = FRAME_HEADER.unpack_from(data)
            assert magic == FRAME_MAGIC and fmt == 1
            image = Image.open(io.BytesIO(data[FRAME_HEADER.size:]))
            assert image.size == (width, height)
            while True:
                stats = json.loads(ws.receive_text())
                if stats["type"] == "stats":
                    assert stats["frame_id"] == frame_id
                    return image, stats
        text = json.loads(message["text"])
        assert text["type"] in ("hello", "error")


def send_and_expect(ws, text, kind):
    """Send `text` and return the next JSON message of type `kind` (past frames and stats)."""
    ws.send_text(text)
    while True:
        raw = ws.receive()
        message = json.loads(raw["text"]) if raw.get("text") else None
        if message is not None and message["type"] == kind:
            return message


def expect_error(ws, text, field):
    """Send `text` and wait for the error message naming `field`."""
    message = send_and_expect(ws, text, "error")
    assert message["field"] == field, message


def receive_until(ws, predicate, limit=20):
    for _ in range(limit):
        image, stats = receive_frame(ws)
        if predicate(stats):
            return image, stats
    raise AssertionError("no frame matched")


def test_stream_sends_frames_and_stats_and_applies_controls(client):
    with client.websocket_connect("/api/stream") as ws:
        hello = ws.receive_json()
        assert hello["type"] == "hello" and "final" in hello["views"]
        image, stats = receive_frame(ws)
        assert stats["passes"] and stats["settings"]["vpl_count"] == 16
        # Back-to-back frames of a 64x64 stream: an exposure change reruns only the present pass, so
        # the rate over them is far above 1 fps on any machine; a broken rate (0, idle-averaged) is not.
        for step in range(1, 7):
            ws.send_text(json.dumps({"exposure": 0.1 * step}))
            _, stats = receive_until(ws, lambda s, e=0.1 * step: abs(s["settings"].get("exposure", 0) - e) < 1e-9)
        # The kept running mean is shown again with the new exposure: no pass reruns.
        assert stats["ran"] == [] and stats["samples"] >= 1
        assert stats["fps"] > 1.0, stats
        ws.send_text(json.dumps({"vpl_count": 8, "view": "direct", "width": 40, "height": 32}))
        image, stats = receive_until(ws, lambda s: s["settings"]["vpl_count"] == 8 and not s["preview"])
        assert image.size == (40, 32) and stats["settings"]["view"] == "direct"
        position = stats["settings"]["camera"]["position"]
        ws.send_text(json.dumps({"orbit": [20, 5], "interactive": True}))
        _, preview = receive_until(ws, lambda s: s["settings"]["camera"]["position"] != position)
        assert preview["preview"] and preview["width"] == 20  # reduced while dragging
        _, refined = receive_until(ws, lambda s: not s["preview"])
        assert refined["width"] == 40 and refined["settings"]["camera"]["position"] != position
        light = refined["settings"]["light"]
        ws.send_text(json.dumps({"light_move": [0.1, 0], "light_aim": [10, 0], "interactive": False}))
        _, moved = receive_until(ws, lambda s: s["settings"]["light"]["position"] != light["position"])
        assert moved["settings"]["light"]["target"] != light["target"]


def test_a_still_view_accumulates_1_2_4_8_samples_and_a_control_restarts_it(client):
    with client.websocket_connect("/api/stream") as ws:
        assert ws.receive_json()["type"] == "hello"
        ws.send_text(json.dumps({"max_samples": 8, "vpl_count": 4}))
        _, stats = receive_until(ws, lambda s: s["settings"]["max_samples"] == 8 and s["samples"] == 1)
        counts = [stats["samples"]]
        while counts[-1] < 8:
            counts.append(receive_frame(ws)[1]["samples"])
        assert counts == [1, 2, 4, 8]
        ws.send_text(json.dumps({"light": {"intensity": [2, 2, 2]}}))
        _, restarted = receive_until(ws, lambda s: s["settings"]["light"]["intensity"] == [2, 2, 2])
        assert restarted["samples"] == 1 and not restarted["preview"]


def test_a_stopped_accumulation_holds_its_samples_and_resume_goes_on_from_them(client):
    with client.websocket_connect("/api/stream") as ws:
        assert ws.receive_json()["type"] == "hello"
        ws.send_text(json.dumps({"max_samples": 64, "vpl_count": 4, "seed": 3}))
        _, stats = receive_until(ws, lambda s: s["settings"].get("seed") == 3 and s["samples"] >= 4)
        ws.send_text(json.dumps({"cancel": True}))
        held = stats["samples"]
        while True:  # frames delivered before the cancel, then its answer
            message = ws.receive()
            if message.get("bytes") is None and json.loads(message["text"])["type"] == "stats":
                held = json.loads(message["text"])["samples"]
            if message.get("text") and json.loads(message["text"])["type"] == "cancelled":
                break
        ws.send_text(json.dumps({"resume": True}))
        assert ws.receive_json()["type"] == "resumed"  # answered at once (a finished view sends no frame)
        _, resumed = receive_frame(ws)  # the next sample count of the same view, not a restart at 1
        assert resumed["samples"] > held and resumed["settings"].get("seed") == 3, resumed
        expect_error(ws, '{"resume": 1}', "resume")


@pytest.mark.parametrize("settle_ms", [0.0, 10_000.0])
def test_a_still_view_waits_settle_ms_after_its_first_frame_before_accumulating(settle_ms):
    """A client that answers each frame with new controls (a scripted camera path) must not wait behind
    a sample started in between: the second sample waits settle_ms after the first frame."""
    settings = Settings(stream_width=48, stream_height=48, stream_vpl_count=16, settle_ms=settle_ms,
                        allowed_hosts=["testserver"])
    with TestClient(create_app(settings)) as settled, settled.websocket_connect("/api/stream") as ws:
        assert ws.receive_json()["type"] == "hello"
        _, first = receive_frame(ws)
        assert first["samples"] == 1
        time.sleep(1.5)  # ample for several samples of a 48x48 frame
        camera = first["settings"]["camera"]
        position = [camera["position"][0] + 0.01, *camera["position"][1:]]
        ws.send_text(json.dumps({"camera": {**camera, "position": position}}))
        _, moved = receive_until(ws, lambda s: s["settings"]["camera"]["position"] == position)
        between = moved["frame_id"] - first["frame_id"] - 1
        assert moved["samples"] == 1 and (between == 0 if settle_ms else between > 0), between


def test_a_drag_stays_in_preview_when_frames_outlast_the_idle_window():
    """Where a frame takes longer than idle_refine_ms (Sibenik, Sponza: 200+ ms full frames), a control
    that arrived during the last frame still means a drag: its frame is a preview (it used to go full
    quality, 4 fps). Here the idle window is 0 ms, so only the pending control can say so."""
    settings = Settings(stream_width=64, stream_height=64, stream_vpl_count=16, idle_refine_ms=0,
                        allowed_hosts=["testserver"])
    with TestClient(create_app(settings)) as slow, slow.websocket_connect("/api/stream") as ws:
        assert ws.receive_json()["type"] == "hello"
        _, first = receive_frame(ws)
        start = first["settings"]["camera"]["position"]
        ws.send_text(json.dumps({"orbit": [5, 0], "interactive": True}))
        _, stats = receive_until(ws, lambda s: s["settings"]["camera"]["position"] != start)
        assert stats["preview"] and stats["width"] == 32


def test_stream_edits_several_lights_of_any_type(client):
    with client.websocket_connect("/api/stream") as ws:
        assert ws.receive_json()["type"] == "hello"
        receive_frame(ws)
        lights = [{"type": "spot"}, {"type": "point", "position": [0.2, 0.4, 0.2], "intensity": [0.5, 0.5, 0.5]}]
        ws.send_text(json.dumps({"lights": lights, "light_index": 1, "interactive": False}))
        _, stats = receive_until(ws, lambda s: len(s["settings"]["lights"]) == 2)
        assert [light["type"] for light in stats["settings"]["lights"]] == ["spot", "point"]
        assert stats["settings"]["light"]["type"] == "point"  # the selected light
        ws.send_text(json.dumps({"light_move": [0.1, 0.0]}))
        _, moved = receive_until(ws, lambda s: s["settings"]["lights"][1]["position"][0] != 0.2)
        assert moved["settings"]["lights"][0] == stats["settings"]["lights"][0]  # only the selected one moved
        ws.send_text(json.dumps({"light": {"type": "directional"}, "interactive": False}))
        _, turned = receive_until(ws, lambda s: s["settings"]["lights"][1]["type"] == "directional")
        sun = turned["settings"]["lights"][1]
        assert set(sun) == {"type", "direction", "irradiance"} and not turned["preview"]
        ws.send_text(json.dumps({"light_aim": [30, 0]}))
        _, aimed = receive_until(ws, lambda s: s["settings"]["lights"][1]["direction"] != sun["direction"])
        assert aimed["settings"]["lights"][1]["type"] == "directional"
        for bad, field in (('{"light_index": 2}', "light_index"), ('{"lights": []}', "lights"),
                           ('{"light": {"cutoff_deg": 30}}', "lights[1].cutoff_deg")):
            expect_error(ws, bad, field)


def listed_scenes(client, until_ready: str, timeout: float = 30.0) -> dict:
    """GET /api/scenes by name, again until the scene `until_ready` has loaded (it never waits on a load)."""
    deadline = time.monotonic() + timeout
    while True:
        scenes = {s["name"]: s for s in client.get("/api/scenes").json()["scenes"]}
        if scenes[until_ready]["status"] == "ready" or time.monotonic() > deadline:
            return scenes
        time.sleep(0.1)


def test_scenes_list_their_objects_and_the_stream_moves_one(client):
    scenes = listed_scenes(client, "cornell_box")
    assert {"short_block", "tall_block", "floor"} <= set(scenes["cornell_box"]["objects"])
    with client.websocket_connect("/api/stream") as ws:
        assert ws.receive_json()["type"] == "hello"
        receive_frame(ws)
        ws.send_text(json.dumps({"objects": {"tall_block": {"translate": [0.05, 0, 0]}}, "interactive": False}))
        _, moved = receive_until(ws, lambda s: "tall_block" in s["settings"]["objects"])
        assert "points" in moved["ran"] and "gbuffer" in moved["ran"]
        # The corner of the default view is the background: null (it used to wait out the 60 s deadline,
        # None being the render pipe's "an earlier job's answer").
        for point, expected in (([0.5, 0.1], "ceiling"), ([0.01, 0.01], None)):
            assert send_and_expect(ws, json.dumps({"pick": point}), "picked")["object"] == expected
        expect_error(ws, json.dumps({"objects": {"teapot": {"scale": 2}}}), "objects.teapot")
    bad = client.post("/api/render", json={**SMALL, "objects": {"teapot": {"scale": 2}}})
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["objects", "teapot"]
    good = client.post("/api/render", json={**SMALL, "format": "npy", "objects": {"short_block": {"scale": 0.5}}})
    assert good.status_code == 200


def test_rest_renders_several_lights(client):
    # A sun shining in through the open front of the box, along the camera.
    lights = [{"type": "spot"}, {"type": "directional", "direction": [0.0, -0.3, 1.0], "irradiance": [1, 1, 1]}]
    both = np.load(io.BytesIO(client.post("/api/render", json={**SMALL, "format": "npy", "lights": lights}).content))
    one = np.load(io.BytesIO(client.post("/api/render", json={**SMALL, "format": "npy"}).content))
    assert both.mean() > one.mean() * 1.05
    error = client.post("/api/render", json={**SMALL, "lights": lights, "light": {"type": "spot"}})
    assert error.status_code == 422 and "lights" in json.dumps(error.json())


def test_a_frame_with_nothing_lit_says_why_over_rest_and_the_stream(client):
    # A sun over the closed box lights its outside only: the frame inside is black but for two seams.
    closed = {**SMALL, "scene": "cornell/CornellBox-Original.obj"}
    sun = [{"type": "directional", "direction": [0.35, -1.0, 0.25]}]
    for view in ("final", "direct"):
        black = client.post("/api/render", json={**closed, "view": view, "lights": sun})
        assert black.status_code == 200 and "sun lights what is open to the sky" in black.headers["x-ism-unlit"]
    assert "x-ism-unlit" not in client.post("/api/render", json=closed).headers  # its own light, inside
    assert "x-ism-unlit" not in client.post("/api/render", json={**SMALL, "lights": sun}).headers  # open front
    dark = client.post("/api/render", json={**closed, "lights": [{"type": "point", "intensity": [0, 0, 0]}]})
    assert "no light reaches what the camera sees" in dark.headers["x-ism-unlit"]
    low = client.post("/api/render", json={**closed, "lights": sun, "exposure": -6})  # maybe lit, but dark
    assert "too dark to see at this exposure (-6 EV" in low.headers["x-ism-unlit"]
    # A faint light: every pixel holds some light, none enough to see; the exposure that shows it is no "why".
    faint = {**SMALL, "light": {"intensity": [0.005] * 3}}
    assert re.search(r"too dark to see at this exposure \(0 EV; \d+% of its pixels", client.post(
        "/api/render", json=faint).headers["x-ism-unlit"])
    assert "x-ism-unlit" not in client.post("/api/render", json={**faint, "exposure": 8}).headers
    with client.websocket_connect("/api/stream") as ws:
        ws.receive_json()
        _, lit = receive_frame(ws)
        assert lit["unlit"] is None
        ws.send_text(json.dumps({"scene": closed["scene"], "lights": sun}))
        _, black = receive_until(ws, lambda s: s["settings"].get("scene") == closed["scene"] and not s["preview"])
        assert "sun lights what is open to the sky" in black["unlit"]


def test_stream_reports_bad_messages_and_goes_on(client):
    with client.websocket_connect("/api/stream") as ws:
        assert ws.receive_json()["type"] == "hello"
        receive_frame(ws)
        for bad, field in (("not json", "message"), ('{"vpl_count": 0}', "vpl_count"), ('{"warp": 9}', "warp"),
                           ('{"vpl_count": -5}', "vpl_count"), ('{"bounces": -1}', "bounces"),
                           ('{"vpl_count": -5, "orbit": [0.1, 0], "interactive": true}', "vpl_count"),
                           ('{"light": {"cutoff_deg": 200}}', "light.cutoff_deg"), ('{"scene": "../x.obj"}', "scene"),
                           ('{"orbit": [1]}', "orbit"), ('{"quality": 0}', "quality"),
                           ('{"cancel": "x"}', "cancel"), ('{"reset_view": "no"}', "reset_view"),
                           ('{"view": "ism.raw", "ism_tile": 99999}', "ism_tile"),
                           # checked where no atlas is shown too: it is kept for the atlas (and echoed)
                           ('{"ism_tile": NaN}', "ism_tile"), ('{"ism_tile": "abc"}', "ism_tile"),
                           ('{"vpl_count": NaN}', "vpl_count"), ('{"seed": Infinity}', "seed"),
                           ('{"width": 1e400}', "width"), ('{"method": "reference", "width": NaN}', "width"),
                           ('{"resume": false}', "resume"), ('{"cancel": false}', "cancel"),
                           ('{"reset_view": false}', "reset_view"),
                           ('{"light": {"type": "laser"}, "light_move": [0.1, 0]}', "light.type")):
            expect_error(ws, bad, field)
        ws.send_text(json.dumps({"vpl_count": 4}))
        _, stats = receive_until(ws, lambda s: s["settings"]["vpl_count"] == 4)
        assert stats["settings"]["vpl_count"] == 4


def test_a_held_stream_whose_first_message_is_refused_still_shows_the_settings_in_force(client):
    # The page opens its stream with hold=1 and sends its view (a shared URL's) first: a bad value in it
    # is refused, and the stream must not wait for another message before its first frame.
    with client.websocket_connect("/api/stream?hold=1") as ws:
        assert ws.receive_json()["type"] == "hello"
        expect_error(ws, json.dumps({"vpl_count": 8, "light": {"cutoff_deg": -50}}), "light.cutoff_deg")
        pool = concurrent.futures.ThreadPoolExecutor(1)  # bounded: a held stream would wait forever
        try:
            _, stats = pool.submit(receive_frame, ws).result(timeout=60)
        except concurrent.futures.TimeoutError:
            raise AssertionError("no frame after the refused first message: the stream stayed held") from None
        finally:
            pool.shutdown(wait=False)
        assert stats["settings"]["vpl_count"] != 8  # all or nothing: the refused message changed nothing


def test_four_clients_all_get_frames_and_a_dropped_one_stops_no_one(client):
    sockets = [client.websocket_connect("/api/stream") for _ in range(4)]
    entered = [s.__enter__() for s in sockets]
    try:
        for ws in entered:
            assert ws.receive_json()["type"] == "hello"
        for ws in entered:
            ws.send_text(json.dumps({"vpl_count": 4}))
        for ws in entered:
            receive_until(ws, lambda s: s["settings"]["vpl_count"] == 4)
        # Drop one mid-stream, with a frame requested.
        entered[0].send_text(json.dumps({"orbit": [10, 0]}))
        sockets[0].__exit__(None, None, None)
        for index, ws in enumerate(entered[1:], start=1):
            ws.send_text(json.dumps({"vpl_count": 2 + index}))
            receive_until(ws, lambda s, v=2 + index: s["settings"]["vpl_count"] == v)
    finally:
        for s in sockets[1:]:
            s.__exit__(None, None, None)
    assert client.get("/api/health").json()["streams"] == 0


@pytest.mark.parametrize("body", [b'{"scene": "\xff"}', b"[" * 50_000, b'{"width": 1' + b"0" * 5000 + b"}",
                                  b'{"width": 64,', b"nope"], ids=["latin1", "deep", "digits", "truncated", "word"])
def test_a_body_that_is_not_json_is_refused_alike_in_words(client, body):
    # FastAPI answered some with a bare 400 "There was an error parsing the body", the truncated one
    # with a character offset as the field's name (loc ["13"]).
    reply = client.post("/api/render", content=body, headers={"content-type": "application/json"})
    assert reply.status_code == 422, reply.text
    [item] = reply.json()["detail"]
    assert item["loc"] == [] and item["type"] == "json_invalid" and "not valid JSON" in item["msg"], item


def test_a_full_rest_queue_answers_503_with_retry_after_and_is_counted():
    settings = Settings(stream_width=64, stream_height=64, rest_queue=1, allowed_hosts=["testserver"])
    with TestClient(create_app(settings)) as busy:
        blocker = busy.app.state.ism.worker.call("block", "sleep", 3.0, False)  # the render process is busy
        time.sleep(0.2)
        with concurrent.futures.ThreadPoolExecutor(1) as pool:
            waiting = pool.submit(busy.post, "/api/render", json=SMALL)
            deadline = time.monotonic() + 10
            worker = busy.app.state.ism.worker
            while time.monotonic() < deadline and not any(key.startswith("rest:") for key in list(worker._pending)):
                time.sleep(0.05)  # the first render waits in line behind the blocker (a scene load may too)
            full = busy.post("/api/render", json=SMALL)
            assert full.status_code == 503, full.text
            assert full.headers["retry-after"] == "1" and "waiting" in full.json()["detail"]
            assert re.search(r'ism_refusals_total\{field="queue"\} 1\.0', busy.get("/metrics").text)
            assert waiting.result(60).status_code == 200  # the one in line still renders
        assert blocker.result(30) == 3.0


def test_worker_latest_wins_round_robin_and_error_isolation():
    worker = RenderWorker(timing="finish", rest_limit=1)
    worker.start()
    try:
        small = parse_request(SMALL)
        png = Output("png")
        blocker = worker.call("a", "sleep", 1.0, False)  # the process is busy: everything below waits in line
        time.sleep(0.2)
        replaced = worker.submit("b", small, png)
        newest = worker.submit("b", small.with_overrides(vpl_count=4), png)
        other = worker.submit("c", small, png)
        failing = worker.submit("d", small.with_overrides(scene="no_such_scene.obj"), png)
        rest = worker.submit("rest:1", small, png, rest=True)
        with pytest.raises(QueueFull):
            worker.submit("rest:2", small, png, rest=True)
        assert worker.waiting() == 4
        assert blocker.result(30) == 1.0
        assert replaced.cancelled()
        assert newest.result(30).info["interleave"] == 2  # 4 VPLs -> interleave 2
        assert other.result(30).data.startswith(b"\x89PNG") and rest.result(30).width == 48
        with pytest.raises(Exception, match="no_such_scene"):
            failing.result(30)
        assert worker.submit("e", small, png).result(30).data.startswith(b"\x89PNG")  # still serving
    finally:
        worker.stop()


needs_mitsuba = pytest.mark.skipif(not reference_available(), reason="Mitsuba 3 is not installed (extra 'reference')")


@needs_mitsuba
def test_compare_gives_metrics_per_component_and_an_error_view(client):
    body = {**SMALL, "vpl_count": 64, "samples": 2, "reference_spp": 16}
    reply = client.post("/api/compare", json=body)
    assert reply.status_code == 200, reply.text
    data = reply.json()
    assert set(data["components"]) == {"final", "direct", "indirect"}
    for metrics in data["components"].values():
        assert metrics["rel_rmse4"] < metrics["rel_rmse"] and 0.7 < metrics["mean_ratio"] < 1.3
    view = client.post("/api/compare?image=indirect", json=body)
    assert view.headers["content-type"] == "image/png"
    assert Image.open(io.BytesIO(view.content)).size == (48, 48)
    assert client.post("/api/compare", json={**body, "method": "reference"}).status_code == 422
    # The references count in /metrics (the second from the disk cache), and a refused format as itself.
    assert client.post("/api/render", json={**SMALL, "format": "gif"}).status_code == 422
    text = client.get("/metrics").text
    assert 'ism_renders_total{kind="reference_cached",method="reference"}' in text
    assert 'ism_render_seconds_count{method="reference"}' in text and 'ism_refusals_total{field="format"}' in text


def test_a_body_that_is_no_json_object_is_told_what_it_must_be(client):
    for reply in (client.post("/api/render"), client.post("/api/render", content=b'{"width": 32}'),
                  client.post("/api/render", json=[1, 2])):
        assert reply.status_code == 422, reply.text
        assert "must be a JSON object" in reply.json()["detail"][0]["msg"], reply.text
    # JSON sent with another content type (curl -d's form type): the type is what is wrong.
    for sent in ("text/plain", "application/x-www-form-urlencoded"):
        reply = client.post("/api/render", content=b'{"width": 16}', headers={"content-type": sent})
        assert reply.status_code == 422 and reply.json()["detail"][0]["msg"] == (
            f"the body must be sent as Content-Type: application/json, not {sent}"), reply.text
    reply = client.post("/api/render", content=b"[1]", headers={"content-type": "Application/LD+JSON"})
    assert "must be a JSON object" in reply.json()["detail"][0]["msg"], reply.text  # a JSON type: the body is wrong


def test_compare_refuses_what_it_cannot_honour_naming_it(client):
    # It measures the three radiance views and answers JSON (or a PNG error view): found scripting the
    # API as a new user, these were accepted and silently ignored.
    for body, query, field in (({"view": "gbuffer.normal"}, "", "view"), ({"format": "npy"}, "", "format"),
                               ({"quality": 50}, "", "quality"), ({}, "?error=flip", "query.error"),
                               ({}, "?imgae=indirect", "query.imgae"), ({}, "?image=gbuffer.albedo", "query.image")):
        reply = client.post(f"/api/compare{query}", json={**SMALL, **body})
        assert reply.status_code == 422 and reply.json()["detail"][0]["loc"] == field.split("."), reply.text


@needs_mitsuba
def test_rest_renders_the_reference_method(client):
    reply = client.post("/api/render", json={**SMALL, "method": "reference", "reference_spp": 8, "format": "npy"})
    assert reply.status_code == 200
    image = np.load(io.BytesIO(reply.content))
    assert image.shape == (48, 48, 3) and image.max() > 0
    assert client.post("/api/render", json={**SMALL, "method": "reference", "view": "ism.raw"}).status_code == 422


@needs_mitsuba
def test_a_reference_fitted_to_the_path_budget_still_gives_the_frames_metrics():
    """A view too big for the path budget at its reference_spp gets a reference with fewer samples per
    pixel (as Fit's 640x640 does: 163 of 256); the frames must find that one and say its spp."""
    settings = Settings(stream_width=64, stream_height=64, stream_vpl_count=16, max_clients=2,
                        idle_refine_ms=50, allowed_hosts=["testserver"], max_reference_paths=64 * 64 * 32)
    with TestClient(create_app(settings)) as fitted, fitted.websocket_connect("/api/stream") as ws:
        assert ws.receive_json()["type"] == "hello"
        ws.send_text(json.dumps({"max_samples": 2, "reference_spp": 64, "reference": True}))
        replies = {}
        while "reference" not in replies:  # frames, then the reference's two messages
            message = ws.receive()
            if message.get("text") and (reply := json.loads(message["text"]))["type"] in ("started", "reference"):
                replies[reply["type"]] = reply
        assert replies["started"]["reference_spp"] == 32 and replies["reference"]["status"] == "ready"
        ws.send_text(json.dumps({"exposure": 0.5}))  # a frame surely after the reference (never a wait)
        _, stats = receive_until(ws, lambda s: s["settings"].get("exposure") == 0.5, limit=4)
        assert stats["metrics"] is not None, "the frames did not find the fitted reference"
        assert stats["reference_spp"] == 32 and stats["settings"]["reference_spp"] == 64
        assert 0 < stats["metrics"]["rel_rmse"] < 2


@needs_mitsuba
def test_the_stream_carries_metrics_once_a_reference_exists_and_streams_the_reference(client):
    with client.websocket_connect("/api/stream") as ws:
        assert ws.receive_json()["type"] == "hello"
        ws.send_text(json.dumps({"max_samples": 2, "reference_spp": 16, "reference": True}))
        while True:  # frames, then the reference's message
            message = ws.receive()
            if message.get("text") and json.loads(message["text"])["type"] == "reference":
                break
        _, stats = receive_until(ws, lambda s: s["metrics"] is not None)
        assert set(stats["metrics"]) == {"rel_rmse", "rel_rmse4", "mean_ratio", "flip", "flip_samples"}
        assert 0 < stats["metrics"]["flip"] < 1 and stats["reference_spp"] == 16
        ws.send_text(json.dumps({"method": "reference", "reference_spp": 32}))
        _, first = receive_until(ws, lambda s: s["settings"].get("method") == "reference" and not s["preview"])
        counts = [first["samples"]]
        while counts[-1] < 32:  # its chunks double from 1 spp, as the raster samples do, then 16 each
            _, stats_now = receive_until(ws, lambda s: not s["preview"])
            counts.append(stats_now["samples"])
        assert counts == [1, 2, 4, 8, 16, 32] and stats_now["ran"] == ["reference"]
        # A path-traced frame says what the scene offers, as a raster frame does (the page's light presets).
        presets = first["scene_light_presets"]
        assert presets == stats["scene_light_presets"] and "default" in presets
        assert first["scene_objects"] == stats["scene_objects"] != [] and first["credits"] == stats["credits"]


def test_retry_after_only_where_another_try_can_succeed():
    # While a replica drains, a full queue or the shutdown's refusal may succeed on the next try (another
    # replica); a render past its deadline or a crashed render process would fail again there.
    import asyncio

    from server.render_process import RenderProcessError, RenderStopped, RenderTimeout
    from server.worker import WorkerStopping

    app = create_app(Settings(allowed_hosts=["testserver"]))
    raised = {"queue": QueueFull("too many renders are waiting"), "stopping": WorkerStopping("the server is stopping"),
              "deadline": RenderTimeout("the render took longer than 60 s and was stopped"),
              "crash": RenderProcessError("the render process died (exit code -9) and was restarted"),
              "cancel": RenderStopped("cancelled")}

    @app.get("/test-raise/{name}")
    def raise_it(name: str) -> None:
        raise raised[name]

    app.state.ism.draining = asyncio.Event()
    app.state.ism.draining.set()  # no lifespan here: nothing renders, only the handlers answer
    client = TestClient(app)
    retry = {name: client.get(f"/test-raise/{name}") for name in raised}
    assert {name: reply.status_code for name, reply in retry.items()} == dict.fromkeys(raised, 503)
    assert {name: reply.headers.get("retry-after") for name, reply in retry.items()} == {
        "queue": "1", "stopping": "1", "deadline": None, "crash": None, "cancel": None}
