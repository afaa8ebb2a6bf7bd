"""The server's child processes against `python -m server`: one supervisor owns them, a render
process that dies while idle is back by itself within seconds, and none survives SIGTERM (over
several runs, each with a render and a path-traced reference in flight)."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import httpx
import pytest
from conftest import LiveServer
from live_helpers import health, wait_for, write_random_obj

from server.reference_jobs import reference_available

SMALL = {"width": 32, "height": 32, "vpl_count": 16, "point_count": 5000}
# Path traced for far longer than a run: SIGTERM finds it running (64x64 x 16384 spp x 2 depths).
LONG_REFERENCE = {**SMALL, "width": 64, "height": 64, "reference_spp": 16384}
SIGTERM_RUNS = 10


def descendants(pid: int) -> list[int]:
    """Every process below `pid` (children of children too), from /proc."""
    found, todo = [], [pid]
    while todo:
        parent = todo.pop()
        try:
            tasks = os.listdir(f"/proc/{parent}/task")
        except OSError:
            continue
        for task in tasks:
            try:
                with open(f"/proc/{parent}/task/{task}/children") as children:
                    kids = [int(k) for k in children.read().split()]
            except OSError:
                continue
            found += kids
            todo += kids
    return found


def running(pid: int) -> bool:
    """Alive and not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_a_render_process_that_dies_while_idle_is_back_by_itself(capsys):
    server = LiveServer()
    try:
        state = wait_for(lambda: (h := health(server))["status"] == "ok" and h, 30)
        pid, restarts = state["render_process"]["pid"], state["render_process"]["restarts"]
        os.kill(pid, signal.SIGKILL)
        killed = time.monotonic()
        back = wait_for(lambda: (h := health(server))["status"] == "ok" and h["render_process"]["pid"] != pid and h,
                        30)
        took = time.monotonic() - killed
        with capsys.disabled():
            print(f"\nrender process killed while idle: ok again after {took:.1f} s, no request made")
        assert back, f"not back within 30 s: {health(server)}"
        assert back["render_process"]["restarts"] == restarts + 1
        assert took < 15
        # A process that keeps dying is started again with a growing wait, and serves once it stays.
        second = back["render_process"]["pid"]
        os.kill(second, signal.SIGKILL)
        assert wait_for(lambda: (h := health(server))["status"] == "ok" and h["render_process"]["pid"] != second, 30)
        assert httpx.post(f"{server.url}/api/render", json=SMALL, timeout=60).status_code == 200
    finally:
        server.stop()


def test_a_render_process_that_dies_loading_a_file_gets_503_and_is_remembered_the_second_time(tmp_path):
    write_random_obj(tmp_path / "heavy.obj", 200_000)
    server = LiveServer(scene_dirs=json.dumps([str(tmp_path)]))
    try:
        assert wait_for(lambda: httpx.get(f"{server.url}/api/scenes").json()["scenes"][0]["status"] == "ready", 30)
        replies: list = []  # (the Cornell box's own load is done: the load running below is the file's)

        def load() -> None:
            replies.append(httpx.post(f"{server.url}/api/render", json={**SMALL, "scene": "heavy.obj"}, timeout=60))

        for _ in range(2):  # the render process dies while it loads the file (as if out of memory), twice
            pid = wait_for(lambda: (h := health(server))["status"] == "ok" and h["render_process"]["pid"], 30)
            loading = threading.Thread(target=load)
            loading.start()
            assert wait_for(lambda: health(server)["running"] == "scene_defaults", 30, step=0.02)
            os.kill(pid, signal.SIGKILL)
            loading.join(60)
            reply = replies.pop()
            assert reply.status_code == 503 and reply.json()["detail"][0]["loc"] == ["scene"], reply.text
            assert "died while loading heavy.obj" in reply.json()["detail"][0]["msg"]
        started = time.monotonic()
        again = httpx.post(f"{server.url}/api/render", json={**SMALL, "scene": "heavy.obj"}, timeout=60)
        assert again.status_code == 503 and time.monotonic() - started < 1.0  # remembered: not loaded a third time
        assert wait_for(lambda: health(server)["status"] == "ok", 30)
        assert httpx.post(f"{server.url}/api/render", json=SMALL, timeout=60).status_code == 200
    finally:
        server.stop()


def one_sigterm_run(tmp_path, run: int) -> tuple[float, list[int], list]:
    """A server with a REST render and a reference in flight, stopped by SIGTERM: its exit time, its
    children still running 5 s after it exited, and the REST answers."""
    # ISM_DRAIN_S 1: the drain gives the REST render a second (the reference none), then stops both.
    server = LiveServer(reference_cache=str(tmp_path / f"cache{run}"), render_deadline_s="30", drain_s="1")
    answers: list = []

    def post(path: str, body: dict) -> None:
        try:
            answers.append(httpx.post(f"{server.url}{path}", json=body, timeout=60).status_code)
        except httpx.HTTPError as exc:
            answers.append(type(exc).__name__)

    clients = [threading.Thread(target=post, args=("/api/compare", LONG_REFERENCE)),
               threading.Thread(target=post, args=("/api/render", {**SMALL, "width": 1024, "height": 1024,
                                                                   "vpl_count": 1024, "interleave": 1}))]
    for client in clients:
        client.start()
    try:
        assert wait_for(lambda: (health(server).get("reference") or {}).get("running_s") is not None, 60), \
            "the reference never started"
        children = descendants(server.process.pid)
        started = time.perf_counter()
        server.process.send_signal(signal.SIGTERM)
        server.process.wait(timeout=30)
        took = time.perf_counter() - started
        for client in clients:
            client.join(30)
        deadline = time.monotonic() + 5.0  # a child may take a moment to see its parent gone
        while (left := [child for child in children if running(child)]) and time.monotonic() < deadline:
            time.sleep(0.1)
        return took, left, answers
    finally:
        for pid in descendants(server.process.pid) if server.process.poll() is None else []:
            os.kill(pid, signal.SIGKILL)
        server.stop()


@pytest.mark.skipif(not reference_available(), reason="Mitsuba 3 is not installed (extra 'reference')")
def test_no_child_survives_sigterm_over_ten_runs(tmp_path, capsys):
    exits, survivors, answers = [], [], []
    for run in range(SIGTERM_RUNS):
        took, left, replies = one_sigterm_run(tmp_path, run)
        exits.append(took)
        answers += replies
        for pid in left:  # never leave them running for the next test
            os.kill(pid, signal.SIGKILL)
        survivors.append(len(left))
    with capsys.disabled():
        print(f"\nSIGTERM during a render and a reference, {SIGTERM_RUNS} runs: exits "
              f"{min(exits):.2f}-{max(exits):.2f} s, children left {sum(survivors)}, answers {json.dumps(answers)}")
    assert sum(survivors) == 0, survivors
    assert max(exits) < 5.0
    assert all(answer == 503 for answer in answers), answers
