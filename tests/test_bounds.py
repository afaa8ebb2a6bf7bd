"""Every path bounded, against `python -m server`: the path-traced reference of /api/compare is priced,
queued, stopped at its deadline and when its client leaves, shown in /api/health, and its cache stays
under its size; scene files are bounded before and while they are parsed, a failed one is remembered
until its file changes, the scene list never waits; derived defaults render any scene; loader errors
are the project's own words."""

from __future__ import annotations

import json
import os
import socket
import threading
import time

import httpx
import pytest
from conftest import LiveServer
from live_helpers import health, wait_for, write_random_obj
from websockets.sync.client import connect

from renderer.errors import quote
from renderer.request import RequestError, parse_request
from server.reference_cache import cache_path
from server.reference_jobs import reference_available

SMALL = {"width": 32, "height": 32, "vpl_count": 16, "point_count": 5000}
LONG_REFERENCE = {**SMALL, "width": 64, "height": 64, "reference_spp": 16384}  # 2^26 paths: at the bound
LOAD_DEADLINE_S = 0.5
REFERENCE_DEADLINE_S = 8.0
CACHE_BYTES = 15_000  # two 16x16 references (about 7 KB each), not three
needs_mitsuba = pytest.mark.skipif(not reference_available(), reason="Mitsuba 3 is not installed (extra 'reference')")


def write_obj(path, vertices, faces, header: str = "") -> None:
    with open(path, "w") as out:
        out.write(header)
        out.writelines(f"v {x:g} {y:g} {z:g}\n" for x, y, z in vertices)
        out.writelines("f " + " ".join(map(str, face)) + "\n" for face in faces)


def write_scenes(folder) -> None:
    from PIL import Image

    s = 2000.0  # a box of 2 km: its derived light would be over the intensity bound
    box = [(0, 0, 0), (s, 0, 0), (s, s, 0), (0, s, 0), (0, 0, s), (s, 0, s), (s, s, s), (0, s, s)]
    write_obj(folder / "scaled.obj", box, [(1, 2, 3, 4), (5, 8, 7, 6), (1, 5, 6, 2), (4, 3, 7, 8), (1, 4, 8, 5),
                                           (2, 6, 7, 3)])
    write_obj(folder / "flat.obj", [(0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1)], [(1, 4, 3, 2)])  # a floor
    write_obj(folder / "many.obj", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [range(1, 300_004)])  # one 300001-triangle fan
    (folder / "vertices.obj").write_text("v 0 0 0\n" * 700_001 + "f 1 2 3\n")
    with open(folder / "huge.obj", "wb") as out:  # 21 MiB (sparse)
        out.truncate(21 << 20)
    Image.new("RGB", (128, 1)).save(folder / "wide.png")
    (folder / "textured.mtl").write_text("newmtl a\nKd 1 1 1\nmap_Kd wide.png\n")
    write_obj(folder / "textured.obj", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [(1, 2, 3)],
              "mtllib textured.mtl\nusemtl a\n")
    (folder / "leak").mkdir()
    (folder / "leak" / "leak.gltf").write_text(json.dumps({
        "asset": {"version": "2.0"}, "buffers": [{"uri": "../../../etc/passwd", "byteLength": 36}],
        "bufferViews": [{"buffer": 0, "byteLength": 36}], "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
        "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}]}))
    write_random_obj(folder / "slow.obj", 200_000)  # about 2.5 s to parse here, over LOAD_DEADLINE_S


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    scenes = tmp_path_factory.mktemp("scenes")
    write_scenes(scenes)
    cache = tmp_path_factory.mktemp("reference-cache")
    live = LiveServer(scene_dirs=json.dumps([str(scenes)]), reference_cache=str(cache),
                      reference_cache_bytes=str(CACHE_BYTES), reference_queue="1",
                      reference_deadline_s=str(REFERENCE_DEADLINE_S), max_scene_triangles="250000",
                      max_scene_vertices="700000", max_scene_bytes=str(20 << 20), max_texture_side="64",
                      scene_load_deadline_s=str(LOAD_DEADLINE_S))
    live.scene_dir, live.cache_dir = scenes, cache
    yield live
    live.stop()


def post(server, body, path="/api/render", timeout=120.0) -> httpx.Response:
    return httpx.post(f"{server.url}{path}", json=body, timeout=timeout)


def reference_running(server) -> bool:
    return (health(server).get("reference") or {}).get("running_s") is not None


def reference_idle(server) -> bool:
    """No reference runs (none has started yet, or the process is up with nothing running)."""
    reference = health(server).get("reference")
    return reference is None or (reference["status"] == "ok" and reference["running_s"] is None)


def field_of(reply: httpx.Response) -> list:
    return reply.json()["detail"][0]["loc"]


# -- the reference ------------------------------------------------------------------------------------
@needs_mitsuba
def test_a_request_over_a_bound_by_its_samples_alone_is_refused_naming_samples():
    # The page's error view asks for a still view's samples (up to 256) in one request: over the splat
    # bound that named points_per_ism, which the user never touched (found walking the page).
    from server.cost import check_cost
    from server.settings import Settings

    settings = Settings(max_splats=2e8, max_gather=1e12)
    fields = {"width": 64, "height": 64, "vpl_count": 256}
    check_cost(parse_request({**fields, "samples": 128}), settings)
    with pytest.raises(RequestError) as refused:
        check_cost(parse_request({**fields, "samples": 256}), settings)
    assert refused.value.field == "samples" and "at most 190 samples" in refused.value.reason, refused.value
    with pytest.raises(RequestError) as refused:  # one sample over: the field that makes it so
        check_cost(parse_request({**fields, "vpl_count": 4096, "points_per_ism": 65536, "point_count": 10**6}),
                   settings)
    assert refused.value.field == "points_per_ism"


def test_a_frame_over_the_gpu_memory_bound_names_what_scales_its_largest_part():
    # 4096 VPLs at ism_size 256: the atlas is 1 GiB of depths. The page's VPL slider got a refusal naming
    # only ism_size, which the user had not moved: it names both.
    from server.cost import check_cost
    from server.settings import Settings

    settings = Settings(max_gpu_bytes=2**31)
    check_cost(parse_request({"width": 64, "height": 64, "vpl_count": 1024, "ism_size": 256}), settings)
    with pytest.raises(RequestError) as refused:
        check_cost(parse_request({"width": 64, "height": 64, "vpl_count": 4096, "ism_size": 256}), settings)
    assert refused.value.field == "ism_size" and "vpl_count x bounces x ism_size^2" in refused.value.reason
    assert "ISM_MAX_GPU_BYTES" in refused.value.reason, refused.value


def test_method_ir_is_priced_by_the_triangles_it_rasterises(server):
    # ir draws the whole scene into every VPL's map: Sponza at 128x128 with 8 samples ran into the
    # 60 s deadline and held every client (found scripting the REST API).
    from renderer.scenes.cornell import build_cornell_box
    from renderer.scenes.gpu import PATCH_COST, exact_triangle_count
    from server.cost import check_exact_cost
    from server.settings import Settings

    box = build_cornell_box()
    assert exact_triangle_count(box) == 30 * PATCH_COST == 360  # every wall a patch (long triangles)
    settings = Settings(max_exact_triangles=1.5e5)
    defaults = {"exact_triangles": 360}
    check_exact_cost(parse_request({"method": "ir", "vpl_count": 256}), defaults, settings)  # 92,160
    for fields, field in (({"vpl_count": 1024}, "vpl_count"), ({"vpl_count": 256, "samples": 4}, "samples")):
        with pytest.raises(RequestError) as refused:
            check_exact_cost(parse_request({"method": "ir", **fields}), defaults, settings)
        assert refused.value.field == field and "ISM_MAX_EXACT_TRIANGLES" in refused.value.reason
    check_exact_cost(parse_request({"method": "ism", "vpl_count": 4096}), defaults, settings)  # splats: priced apart
    # Over HTTP, at the default bound (5e7): 360 x 4096 VPLs x 64 samples is refused before rendering.
    started = time.monotonic()
    reply = post(server, {"width": 16, "height": 16, "method": "ir", "vpl_count": 4096, "samples": 64})
    assert reply.status_code == 422 and field_of(reply) == ["samples"], reply.text
    assert "at most 33 samples" in reply.json()["detail"][0]["msg"] and time.monotonic() - started < 10


def test_compare_is_priced_like_the_reference_method(server):
    over = {"width": 64, "height": 64, "reference_spp": 65536}
    for path, body in (("/api/compare", over), ("/api/render", {**over, "method": "reference"})):
        reply = post(server, body, path)
        assert reply.status_code == 422 and field_of(reply) == ["reference_spp"], reply.text
        assert "ISM_MAX_REFERENCE_PATHS" in reply.json()["detail"][0]["msg"]


def raw_post(server, path: str, body: dict) -> socket.socket:
    """A request whose client can go away at a moment of the test's choosing (closing the socket)."""
    data = json.dumps(body).encode()
    sock = socket.create_connection(("127.0.0.1", server.port))
    sock.sendall(f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nContent-Type: application/json\r\n"
                 f"Content-Length: {len(data)}\r\n\r\n".encode() + data)
    return sock


@needs_mitsuba
def test_an_abandoned_compare_stops_its_reference_and_the_next_waits_little(server, capsys):
    wait_for(lambda: health(server)["waiting"] == 0, 30)
    abandoned = [raw_post(server, "/api/compare", {**LONG_REFERENCE, "seed": 1})]
    assert wait_for(lambda: reference_running(server), 60), health(server)
    abandoned.append(raw_post(server, "/api/compare", {**LONG_REFERENCE, "seed": 2}))
    assert wait_for(lambda: health(server)["reference"]["waiting"] == 1, 30)  # one runs, one waits: both shown
    for sock in abandoned:
        sock.close()
    started = time.monotonic()
    assert wait_for(lambda: health(server)["reference"]["waiting"] == 0, 5)  # the waiting one is dropped at once
    reply = post(server, {**SMALL, "width": 16, "height": 16, "reference_spp": 4, "seed": 77}, "/api/compare")
    took = time.monotonic() - started
    with capsys.disabled():
        print(f"\na small compare after two abandoned 64x64x16384 compares: {reply.status_code} in {took:.1f} s")
    assert reply.status_code == 200, reply.text
    # The abandoned references (about 80 s each on an idle machine) were stopped, not waited for: the small one
    # takes 5-9 s alone, 16 s with two other jobs on both cores; waiting would be 80 s or more.
    assert took < 40
    assert health(server)["reference"]["process"]["restarts"] >= 1  # the running one was killed


@needs_mitsuba
def test_a_stream_that_ends_stops_the_reference_it_asked_for(server):
    assert wait_for(lambda: reference_idle(server), 30)
    with connect(server.ws_url) as ws:  # the page's "Measure against the reference": 512x512 at 256 spp
        assert json.loads(ws.recv(timeout=60))["type"] == "hello"
        ws.send(json.dumps({"reference": True, "seed": 5}))
        assert wait_for(lambda: reference_running(server), 60), health(server)
    assert wait_for(lambda: reference_idle(server), 15), "the measurement went on after its stream ended"


@needs_mitsuba
def test_the_reference_queue_is_bounded_and_its_deadline_stops_one(server):
    assert wait_for(lambda: reference_idle(server), 30)
    replies: dict = {}

    def compare(name: str, seed: int) -> None:
        replies[name] = post(server, {**LONG_REFERENCE, "seed": seed}, "/api/compare")

    first = threading.Thread(target=compare, args=("first", 10))
    first.start()
    assert wait_for(lambda: reference_running(server), 60)
    second = threading.Thread(target=compare, args=("second", 11))
    second.start()
    assert wait_for(lambda: health(server)["reference"]["waiting"] == 1, 30)
    third = post(server, {**LONG_REFERENCE, "seed": 12}, "/api/compare")
    assert third.status_code == 503 and "waiting" in third.json()["detail"], third.text
    assert third.headers.get("retry-after") == "1"  # a full queue drains soon: try again
    first.join(REFERENCE_DEADLINE_S + 30)
    assert replies["first"].status_code == 503 and "longer than" in replies["first"].json()["detail"]
    second.join(REFERENCE_DEADLINE_S + 30)
    assert replies["second"].status_code == 503
    assert wait_for(lambda: reference_idle(server), 30)


@needs_mitsuba
def test_the_reference_cache_keeps_its_size_bound_least_recently_used_first(server):
    def key(seed: int) -> str:
        return cache_path(parse_request({**tiny, "seed": seed}), server.cache_dir).name

    tiny = {**SMALL, "width": 16, "height": 16, "reference_spp": 4}
    for seed in (101, 102, 101, 103):  # 101 is used again after 102: 102 is the least recently used
        assert post(server, {**tiny, "seed": seed}, "/api/compare").status_code == 200
        time.sleep(0.05)
    files = {p.name: p.stat().st_size for p in server.cache_dir.iterdir()}
    assert sum(files.values()) <= CACHE_BYTES
    assert key(101) in files and key(103) in files and key(102) not in files, files


# -- scene files --------------------------------------------------------------------------------------
@pytest.mark.parametrize(("scene", "words"), [
    ("many.obj", "ISM_MAX_SCENE_TRIANGLES"), ("vertices.obj", "ISM_MAX_SCENE_VERTICES"),
    ("huge.obj", "ISM_MAX_SCENE_BYTES"), ("textured.obj", "ISM_MAX_TEXTURE_SIDE"),
])
def test_a_scene_over_its_bounds_is_refused_naming_the_scene_before_it_is_parsed(server, scene, words):
    started = time.monotonic()
    reply = post(server, {**SMALL, "scene": scene})
    assert reply.status_code == 422 and field_of(reply) == ["scene"], reply.text
    assert words in reply.json()["detail"][0]["msg"] and time.monotonic() - started < 10


def test_a_slow_scene_is_refused_remembered_until_it_changes_and_the_list_never_waits(server, capsys):
    started = time.monotonic()
    first = post(server, {**SMALL, "scene": "slow.obj"})
    took = time.monotonic() - started
    assert first.status_code == 422 and field_of(first) == ["scene"], first.text
    assert "ISM_SCENE_LOAD_DEADLINE_S" in first.json()["detail"][0]["msg"]
    assert took < LOAD_DEADLINE_S + 10
    started = time.monotonic()
    again = post(server, {**SMALL, "scene": "slow.obj"})
    remembered = time.monotonic() - started
    assert again.json() == first.json() and remembered < 1.0  # not loaded again: the renderer stays free
    assert post(server, SMALL).status_code == 200
    with capsys.disabled():
        print(f"\na scene slower than the {LOAD_DEADLINE_S} s load deadline: 422 after {took:.1f} s, then "
              f"{remembered * 1e3:.0f} ms (remembered)")
    path = server.scene_dir / "slow.obj"
    with open(path, "a") as out:
        out.write("# changed\n")
    started = time.monotonic()  # the list answers at once, and starts loading the changed file behind it
    scenes = {s["name"]: s for s in httpx.get(f"{server.url}/api/scenes", timeout=30).json()["scenes"]}
    assert time.monotonic() - started < 1.0
    assert scenes["slow.obj"]["status"] in ("unloaded", "loading"), scenes["slow.obj"]

    def listed() -> dict:
        return {s["name"]: s for s in httpx.get(f"{server.url}/api/scenes").json()["scenes"]}["slow.obj"]

    again = wait_for(lambda: (entry := listed())["status"] == "failed" and entry, 30)  # loaded again, refused again
    assert again and "ISM_SCENE_LOAD_DEADLINE_S" in again["error"], listed()


@pytest.mark.parametrize("scene", ["scaled.obj", "flat.obj"])
def test_derived_defaults_render_any_scene_with_every_light_type(server, scene):
    for body in ({}, {"lights": [{"type": "spot"}, {"type": "point"}, {"type": "directional"}]}):
        reply = post(server, {**SMALL, "scene": scene, **body, "format": "npy"})
        assert reply.status_code == 200, reply.text
    import io

    import numpy as np

    image = np.load(io.BytesIO(reply.content))
    assert np.isfinite(image).all() and image.max() > 0  # lit and seen


def test_loader_errors_are_the_projects_and_a_guessed_path_gets_the_unknown_answer(server):
    reply = post(server, {**SMALL, "scene": "leak/leak.gltf"})
    assert reply.status_code == 422 and "outside its folder" in reply.text
    scenes = {s["name"]: s for s in wait_for(lambda: [
        s for s in httpx.get(f"{server.url}/api/scenes").json()["scenes"] if s["status"] != "loading"], 30)}
    with connect(server.ws_url) as ws:
        json.loads(ws.recv(timeout=60))
        ws.send(json.dumps({"scene": "leak/leak.gltf"}))
        stream_error = next(m for m in (json.loads(ws.recv(timeout=60)) for _ in range(50))
                            if isinstance(m, dict) and m.get("type") == "error")
    for text in (reply.text, scenes["leak/leak.gltf"]["error"], stream_error["message"]):
        assert "outside its folder" in text and str(server.scene_dir) not in text and "resolver" not in text
        assert "/tmp" not in text and "etc/passwd" not in text
    # A guessed absolute path of a catalogue scene gets the answer of any unknown name (its own value
    # quoted back), not its catalogue name: the reply does not confirm the guess.
    existing, missing = str(server.scene_dir / "flat.obj"), str(server.scene_dir / "nothing.obj")
    assert os.path.isfile(existing)
    answers = {name: post(server, {**SMALL, "scene": name}) for name in (existing, missing)}
    assert {reply.status_code for reply in answers.values()} == {422}
    texts = {reply.json()["detail"][0]["msg"].replace(quote(name), "NAME") for name, reply in answers.items()}
    assert len(texts) == 1 and "NAME" in texts.pop(), answers
