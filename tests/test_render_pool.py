"""Several render processes in one server (ISM_RENDER_DEVICES; two on llvmpipe's one device prove the
mechanics), the replica's name, readiness, the SIGTERM drain and /metrics, against live servers."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import httpx
import pytest
from conftest import LiveServer
from live_helpers import health, wait_for
from websockets.sync.client import connect

SMALL = {"width": 32, "height": 32, "vpl_count": 8, "point_count": 2048}
STREAM = {"stream_width": "64", "stream_height": "64", "stream_vpl_count": "8"}


def receive_until(ws, predicate, timeout: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        message = ws.recv(timeout=max(deadline - time.monotonic(), 0.1))
        if isinstance(message, str) and predicate(parsed := json.loads(message)):
            return parsed
    raise AssertionError("no such message")


@pytest.fixture(scope="module")
def pair():
    server = LiveServer(render_devices="[0, 0]", replica_name="alpha", max_clients="2", **STREAM)
    yield server
    server.stop()


def test_two_render_processes_are_listed_and_split_the_streams(pair):
    rows = health(pair)["render_processes"]
    assert [row["index"] for row in rows] == [0, 1] and [row["device_index"] for row in rows] == [0, 0]
    assert len({row["pid"] for row in rows}) == 2 and all(row["status"] == "ok" for row in rows)
    with connect(pair.ws_url) as first, connect(pair.ws_url) as second:
        for ws in (first, second):
            hello = receive_until(ws, lambda m: m["type"] == "hello")
            assert hello["replica"] == "alpha"
            receive_until(ws, lambda m: m["type"] == "stats")
        assert [row["streams"] for row in health(pair)["render_processes"]] == [1, 1]
        # Both slots taken: this replica is not ready for a new user, though alive.
        reply = httpx.get(f"{pair.url}/api/ready")
        assert reply.status_code == 503 and reply.json() == {"ready": False, "replica": "alpha",
                                                             "reason": "no free stream slot"}
    assert wait_for(lambda: [row["streams"] for row in health(pair)["render_processes"]] == [0, 0], 10)
    reply = httpx.get(f"{pair.url}/api/ready")
    assert reply.status_code == 200 and reply.json()["ready"] and reply.json()["free_streams"] == 2
    assert reply.headers["x-ism-replica"] == "alpha"


def test_concurrent_rest_renders_use_both_processes(pair):
    """Four renders sent at once: each process gets some. The server gives a request its worker before
    the request has queued its job, so the pool holds the worker for it until it is answered (else all
    four found the first process idle, as CI saw once)."""
    before = [row["frames_rendered"] for row in health(pair)["render_processes"]]
    answers: list[int] = []
    start = threading.Barrier(4)

    def post() -> None:
        body = {**SMALL, "width": 128, "height": 128, "vpl_count": 64, "samples": 4}
        with httpx.Client(timeout=120) as client:
            start.wait(30)
            answers.append(client.post(f"{pair.url}/api/render", json=body).status_code)

    clients = [threading.Thread(target=post) for _ in range(4)]
    for client in clients:
        client.start()
    for client in clients:
        client.join(120)
    after = [row["frames_rendered"] for row in health(pair)["render_processes"]]
    assert answers == [200] * 4
    assert all(a > b for a, b in zip(after, before, strict=True)), (before, after)


def test_a_killed_render_process_is_restarted_and_the_other_keeps_serving(pair):
    rows = health(pair)["render_processes"]
    os.kill(rows[1]["pid"], signal.SIGKILL)
    assert httpx.post(f"{pair.url}/api/render", json=SMALL, timeout=60).status_code == 200
    assert wait_for(lambda: (r := health(pair)["render_processes"][1])["restarts"] >= 1 and r["status"] == "ok", 60)
    assert health(pair)["render_processes"][0]["pid"] == rows[0]["pid"]


def test_metrics_count_renders_refusals_and_queues(pair):
    assert httpx.post(f"{pair.url}/api/render", json=SMALL, timeout=60).status_code == 200
    assert httpx.post(f"{pair.url}/api/render", json={"vpl_count": -1}, timeout=60).status_code == 422
    text = httpx.get(f"{pair.url}/metrics").text
    assert 'ism_renders_total{kind="rest",method="ism"}' in text
    assert 'ism_render_seconds_bucket{le="60.0",method="ism"}' in text
    assert 'ism_refusals_total{field="vpl_count"} 1.0' in text
    # A client's own key names make no series of their own (nor a JSON decode's character offset).
    for junk in ("zz_junk_1", "zz_junk_2"):
        assert httpx.post(f"{pair.url}/api/render", json={junk: 1}, timeout=60).status_code == 422
    text = httpx.get(f"{pair.url}/metrics").text
    assert "zz_junk" not in text and 'ism_refusals_total{field="unknown"} 2.0' in text
    assert 'ism_queue_depth{process="1"} 0.0' in text and 'ism_render_process_up{process="0"} 1.0' in text
    assert "ism_streams 0.0" in text


def test_sigterm_drains_streams_after_their_frame_then_exits():
    # Two render processes: the REST render during the drain runs beside the stream's slow frame, not
    # queued behind it (the server stops once the stream has closed, and would answer a waiting one 503).
    server = LiveServer(drain_s="20", replica_name="draining", render_devices="[0, 0]", **STREAM)
    try:
        with connect(server.ws_url) as ws:
            receive_until(ws, lambda m: m["type"] == "stats")
            # A slow frame in flight when the drain starts (seconds here): it is delivered, then the close.
            ws.send(json.dumps({"width": 640, "height": 640, "vpl_count": 1024, "interleave": 1}))
            time.sleep(0.3)
            started = time.monotonic()
            server.process.send_signal(signal.SIGTERM)
            assert wait_for(lambda: httpx.get(f"{server.url}/api/ready").status_code == 503, 10)
            assert httpx.get(f"{server.url}/api/ready").json()["reason"] == "draining"
            with pytest.raises(Exception) as refused, connect(server.ws_url) as late:
                late.recv(timeout=10)
                late.recv(timeout=10)
            assert refused.value.rcvd.code == 1013 and "draining" in refused.value.rcvd.reason
            assert httpx.post(f"{server.url}/api/render", json=SMALL, timeout=60).status_code == 200
            delivered = []
            with pytest.raises(Exception) as closed:
                while True:
                    message = ws.recv(timeout=30)
                    if isinstance(message, str) and json.loads(message)["type"] == "stats":
                        delivered.append(json.loads(message)["width"])
            assert closed.value.rcvd.code == 1012 and "draining" in closed.value.rcvd.reason
            # The frame in flight, then nothing more (earlier frames of the small view may still have been
            # on their way when the signal came).
            assert delivered[-1:] == [640] and delivered.count(640) == 1, delivered
        assert server.process.wait(timeout=15) == 0  # a clean stop, after main()'s cleanup
        took = time.monotonic() - started
        assert took < 15, took  # the stream closed: no waiting for the whole ISM_DRAIN_S
    finally:
        server.stop()
