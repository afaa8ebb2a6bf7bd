"""Three replicas behind Debian's HAProxy with deploy/haproxy.cfg, on loopback, driven by REST and by
the real page in headless Chromium: stickiness, balancing, failover, readiness and the drain.

Each replica is `python -m server` with one stream slot (ISM_MAX_CLIENTS=1), so "full" is one page
away; the tests run in order and share the replicas: (b) REST reaches every replica, (a) a page and
its stream stay on one replica, (d) a second page skips the full one, (c) killing the first page's
replica moves it to the third with the same view, (e) a SIGTERM drains that one and the page moves
back. The failover time and the REST throughput with 1 and 3 replicas are printed (pytest -s)."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest
from conftest import LiveServer, free_port
from live_helpers import wait_for

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "deploy" / "haproxy.cfg"
HAPROXY = shutil.which("haproxy")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
LAUNCH_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync"]
DRAIN_S = 4
REPLICA_SETTINGS = {"stream_width": "128", "stream_height": "128", "stream_vpl_count": "16", "fit_max_side": "128",
                    "max_samples": "1", "max_clients": "1", "drain_s": str(DRAIN_S)}
REST_RENDER = {"width": 32, "height": 32, "vpl_count": 16, "format": "png"}
PAGE_VIEW = {"vpl_count": 8, "orbit": [25, 6], "exposure": 0.5}  # differs from a new stream's

needs_haproxy = pytest.mark.skipif(HAPROXY is None, reason="Debian's haproxy is not installed (setup.sh --dev)")
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed")


class Balancer:
    """`haproxy -db -f deploy/haproxy.cfg` in front of `replicas` (ISM_REPLICA_1.. = their addresses)."""

    def __init__(self, replicas: list[LiveServer]) -> None:
        self.port, self.stats_port = free_port(), free_port()
        env = {k: v for k, v in os.environ.items() if not k.startswith(("ISM_REPLICA_", "ISM_REPLICAS_"))}
        env.update({"ISM_FRONT": f"127.0.0.1:{self.port}", "ISM_STATS": f"127.0.0.1:{self.stats_port}"})
        env.update({f"ISM_REPLICA_{i}": f"127.0.0.1:{r.port}" for i, r in enumerate(replicas, 1)})
        self.slots = {f"local{i}": r for i, r in enumerate(replicas, 1)}
        self.log = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115 (closed in stop())
        self.process = subprocess.Popen([HAPROXY, "-db", "-f", str(CONFIG)], env=env, stdout=self.log,
                                        stderr=subprocess.STDOUT, text=True)
        self.url = f"http://127.0.0.1:{self.port}"
        if not wait_for(lambda: set(self.states().values()) == {"UP"} and len(self.states()) == len(replicas), 20):
            self.stop()
            pytest.fail(f"HAProxy did not see every replica up: {self.states()}\n{self.output()}")

    def states(self) -> dict[str, str]:
        """Each server's state in HAProxy's stats (UP, DOWN, ...), from its CSV."""
        try:
            text = httpx.get(f"http://127.0.0.1:{self.stats_port}/;csv", timeout=2).text
        except httpx.HTTPError:
            return {}
        rows = csv.DictReader(text.lstrip("# ").splitlines())
        return {row["svname"]: row["status"].split()[0] for row in rows
                if row["pxname"] == "ism" and row["svname"] not in ("BACKEND", "FRONTEND")}

    def state_of(self, replica: LiveServer) -> str:
        return self.states().get(next(s for s, r in self.slots.items() if r is replica), "?")

    def output(self) -> str:
        self.log.seek(0)
        return self.log.read()[-4000:]

    def stop(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            self.process.kill()
        self.process.wait(timeout=10)
        self.log.close()


def start_replicas(count: int) -> list[LiveServer]:
    with ThreadPoolExecutor(count) as pool:
        futures = [pool.submit(LiveServer, replica_name=f"replica-{i}", **REPLICA_SETTINGS)
                   for i in range(1, count + 1)]
        return [future.result() for future in futures]


def stop_replica(replica: LiveServer) -> None:
    """SIGTERM (a drain), a second one (stop at once), then SIGKILL; the log is closed."""
    process = replica.process
    for _ in range(2):
        if process.poll() is None:
            process.terminate()
            with contextlib.suppress(subprocess.TimeoutExpired):
                process.wait(timeout=DRAIN_S + 4)
    if process.poll() is None:
        process.kill()
        process.wait(timeout=10)
    replica.log.close()


def replica_log(replica: LiveServer) -> str:
    replica.log.seek(0)
    return replica.log.read()[-3000:]


@pytest.fixture(scope="module")
def replicas():
    started = start_replicas(3)
    yield started
    for replica in started:
        stop_replica(replica)


@pytest.fixture(scope="module")
def balancer(replicas):
    front = Balancer(replicas)
    yield front
    front.stop()


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        instance = playwright.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS)
        yield instance
        instance.close()


def named(replicas: list[LiveServer], name: str) -> LiveServer:
    """The replica that calls itself `name` (ISM_REPLICA_NAME)."""
    return replicas[int(name.rsplit("-", 1)[1]) - 1]


def render_through(url: str, client: httpx.Client | None = None) -> str:
    """One small REST render through the balancer, without a cookie unless `client` keeps one: the
    replica that answered (X-ISM-Replica)."""
    if client is None:
        reply = httpx.post(f"{url}/api/render", json=REST_RENDER, timeout=60)
    else:
        reply = client.post(f"{url}/api/render", json=REST_RENDER, timeout=60)
    assert reply.status_code == 200, reply.text[:300]
    assert reply.content[:8] == b"\x89PNG\r\n\x1a\n"
    return reply.headers["x-ism-replica"]


def throughput(url: str, renders: int = 20, clients: int = 4) -> float:
    """Renders per second of `renders` small REST renders from `clients` concurrent clients."""
    render_through(url)  # warm: the first render of a replica builds its pipeline
    start = time.monotonic()
    with ThreadPoolExecutor(clients) as pool:
        list(pool.map(lambda _: render_through(url), range(renders)))
    return renders / (time.monotonic() - start)


# -- the config, without processes ---------------------------------------------------------------------

@needs_haproxy
@pytest.mark.parametrize("where", ["loopback", "dns", "none"])
def test_the_haproxy_config_is_valid_for_loopback_compose_and_kubernetes(where):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("ISM_REPLICA_", "ISM_REPLICAS_"))}
    if where == "loopback":
        env.update(ISM_REPLICA_1="127.0.0.1:1", ISM_REPLICA_2="127.0.0.1:2", ISM_REPLICA_3="127.0.0.1:3")
    elif where == "dns":
        env.update(ISM_REPLICAS_DNS="ism:8000", ISM_FRONT=":8080", ISM_STATS=":8404")
    result = subprocess.run([HAPROXY, "-c", "-f", str(CONFIG)], env=env, capture_output=True, text=True, timeout=30)
    assert result.returncode == 0, result.stdout + result.stderr


def test_compose_runs_replicas_behind_haproxy_with_the_config():
    yaml = pytest.importorskip("yaml")
    services = yaml.safe_load((ROOT / "deploy" / "compose.yaml").read_text())["services"]
    ism, gpu, haproxy = services["ism"], services["ism-gpu"], services["haproxy"]
    assert (ROOT / "deploy" / ism["build"]["context"] / ism["build"]["dockerfile"]).is_file()
    env = ism["environment"]
    assert "ISM_REPLICA_NAME" not in env, "hostname:port names each container"
    assert env["ISM_HOST"] == "0.0.0.0" and json.loads(env["ISM_ALLOWED_HOSTS"]) == ["*"]
    assert int(env["ISM_MAX_CLIENTS_PER_ADDRESS"]) > 8
    assert "./haproxy.cfg:/usr/local/etc/haproxy/haproxy.cfg:ro" in haproxy["volumes"]
    assert haproxy["environment"]["ISM_REPLICAS_DNS"] == "ism:8000" and "8000" in ism["expose"]
    assert "ports" not in ism, "only HAProxy is published"
    (device,) = gpu["deploy"]["resources"]["reservations"]["devices"]
    assert device["count"] == 1 and device["driver"] == "nvidia" and gpu["profiles"] == ["gpu"]
    assert gpu["environment"]["NVIDIA_DRIVER_CAPABILITIES"] == "graphics,compute,utility"
    assert "ism" in gpu["networks"]["default"]["aliases"], "HAProxy finds the GPU replicas by the same name"
    has_compose = shutil.which("docker") and subprocess.run(["docker", "compose", "version"], capture_output=True,
                                                            timeout=30).returncode == 0
    if not has_compose:
        return  # no compose plugin here (nor a Docker engine): the file's content is what can be checked
    result = subprocess.run(["docker", "compose", "-f", str(ROOT / "deploy" / "compose.yaml"), "config", "-q"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr


# -- live: three replicas, HAProxy, the page ------------------------------------------------------------

@pytest.fixture(scope="module")
def pages(browser):
    """The pages the tests below open, by role, as (context, page, replica name); closed at the end."""
    opened: dict[str, tuple] = {}
    yield opened
    for context, _, _ in opened.values():
        with contextlib.suppress(Exception):
            context.close()


def open_page(browser, url: str) -> tuple:
    context = browser.new_context(viewport={"width": 900, "height": 700})
    page = context.new_page()
    response = page.goto(url)
    assert response is not None and response.ok
    page.wait_for_function("window.ism.hello && window.ism.lastStats && !window.ism.lastStats.preview", timeout=30000)
    return context, page, response.headers["x-ism-replica"]


def ready_of(replica: LiveServer) -> tuple[int, dict]:
    reply = httpx.get(f"{replica.url}/api/ready", timeout=2)
    return reply.status_code, reply.json()


def view_of(page) -> dict:
    return page.evaluate("window.ism.lastStats.settings")


def wait_for_moved(page, away_from: str, timeout_ms: int = 20000) -> dict:
    """After the page's replica went away: the first frame drawn from another replica, and every stats
    message of the new stream (the page's state window.ism)."""
    page.wait_for_function(f"""() => {{
        const s = window.ism.lastStats, h = window.ism.hello;
        return h && h.replica !== {json.dumps(away_from)} && s !== window.__before && !s.preview
          && Number(document.getElementById('view').dataset.frames) > window.__frames; }}""", timeout=timeout_ms)
    return page.evaluate("""() => ({replica: window.ism.hello.replica, stats: window.ism.lastStats,
        since: window.ism.recentStats.slice(window.ism.recentStats.indexOf(window.__before) + 1),
        notice: document.getElementById('reconnecting').dataset, hidden: document.getElementById('reconnecting').hidden,
        hash: location.hash})""")


def mark_before(page) -> None:
    page.evaluate("window.__before = window.ism.lastStats; "
                  "window.__frames = Number(document.getElementById('view').dataset.frames)")


def assert_same_view(restored: dict, before: dict) -> None:
    for key in ("vpl_count", "exposure", "width", "height"):
        assert restored.get(key) == before.get(key), key
    for key in ("position", "target", "up"):
        assert restored["camera"][key] == pytest.approx(before["camera"][key], abs=1e-9), f"camera.{key}"


@needs_haproxy
def test_rest_renders_without_a_cookie_reach_every_replica_and_with_it_stay(balancer, replicas):
    answered = [render_through(balancer.url) for _ in range(30)]
    counts = {name: answered.count(name) for name in sorted(set(answered))}
    assert set(counts) == {"replica-1", "replica-2", "replica-3"}, counts
    with httpx.Client() as client:  # keeps the cookie HAProxy sets
        first = render_through(balancer.url, client)
        assert "ISM_REPLICA" in client.cookies
        assert {render_through(balancer.url, client) for _ in range(5)} == {first}
    # Throughput (loopback, small renders, 4 clients): llvmpipe already spreads one render over the
    # cores, so more replicas on the same cores do not render more per second.
    three = throughput(balancer.url)
    single = Balancer(replicas[:1])
    try:
        one = throughput(single.url)
    finally:
        single.stop()
    print(f"\nREST throughput through HAProxy, 32x32 renders, 4 clients: {one:.1f}/s with 1 replica, "
          f"{three:.1f}/s with 3 replicas (spread {counts})")


@needs_haproxy
@needs_chromium
def test_a_page_and_its_stream_stay_on_one_replica(balancer, replicas, browser, pages):
    context, page, replica = open_page(browser, balancer.url)
    pages["first"] = (context, page, replica)
    assert page.evaluate("window.ism.hello.replica") == replica, "the stream went where the page came from"
    assert [c for c in context.cookies() if c["name"] == "ISM_REPLICA"], "HAProxy set its cookie"
    status, body = ready_of(named(replicas, replica))
    assert status == 503 and body["reason"] == "no free stream slot" and body["replica"] == replica, body


@needs_haproxy
@needs_chromium
def test_a_full_replica_is_skipped_through_its_readiness_check(balancer, replicas, browser, pages):
    _, first_page, full = pages["first"]
    assert wait_for(lambda: balancer.state_of(named(replicas, full)) == "DOWN", 5), balancer.states()
    context, page, replica = open_page(browser, balancer.url)
    pages["second"] = (context, page, replica)
    assert replica != full and page.evaluate("window.ism.hello.replica") == replica
    # Out of rotation is not out of service: the full replica still serves its stream.
    first_page.evaluate(f"window.ism.socket.send({json.dumps(json.dumps(PAGE_VIEW))})")
    first_page.wait_for_function("(s => s && !s.preview && s.settings.vpl_count === 8 && s.settings.exposure === 0.5)"
                                 "(window.ism.lastStats) && location.hash.includes('vpl_count=8')", timeout=30000)


@needs_haproxy
@needs_chromium
def test_killing_a_pages_replica_moves_the_page_to_another_with_the_same_view(balancer, replicas, pages):
    _, page, killed = pages["first"]
    busy = pages["second"][2]
    before, hash_before = view_of(page), page.evaluate("location.hash")
    mark_before(page)
    start = time.monotonic()
    named(replicas, killed).process.kill()
    moved = wait_for_moved(page, killed)
    failover_s = time.monotonic() - start
    print(f"\nfailover after SIGKILL: {failover_s:.2f} s from the kill to the first frame of the same view "
          f"on {moved['replica']}")
    assert moved["replica"] not in (killed, busy), "the only replica with a free slot"
    assert int(moved["notice"]["closes"]) >= 1 and moved["hidden"], "the notice showed, and is gone"
    assert_same_view(moved["stats"]["settings"], before)
    assert all(s["settings"]["vpl_count"] == 8 for s in moved["since"]), "no default frame first"
    assert moved["hash"] == hash_before
    assert page.eval_on_selector("#exposure", "e => e.value") == "0.5", "the panels show the view too"
    pages["first"] = (pages["first"][0], page, moved["replica"])
    assert failover_s < 10


@needs_haproxy
@needs_chromium
def test_sigterm_drains_the_replica_and_its_page_moves(balancer, replicas, pages):
    _, page, draining_name = pages["first"]
    context, _, freed = pages.pop("second")
    context.close()  # its replica has a free slot again
    draining = named(replicas, draining_name)
    assert wait_for(lambda: balancer.state_of(named(replicas, freed)) == "UP", 10), balancer.states()
    page.evaluate("""() => {  // the order of what the page hears
        const client = window.ism.client, onMessage = client.onMessage, onClose = client.onClose;
        window.__heard = [];
        client.onMessage = (m) => { window.__heard.push([m.type, m.settings && m.settings.vpl_count]); onMessage(m); };
        client.onClose = (e, retryMs) => { window.__heard.push(["close", e.code]); onClose(e, retryMs); };
    }""")
    # A frame in flight when the SIGTERM comes: it is delivered, then the stream is closed with 1012.
    page.evaluate("window.ism.socket.send(JSON.stringify({vpl_count: 256, width: 320, height: 320}))")
    in_flight = wait_for(lambda: httpx.get(f"{draining.url}/api/health", timeout=2).json().get("running_for") == "ws",
                         5, step=0.01)
    mark_before(page)
    start = time.monotonic()
    draining.process.send_signal(signal.SIGTERM)
    assert in_flight, "the 320x320 frame was seen rendering"
    said = wait_for(lambda: (lambda r: r if r[0] == 503 else None)(ready_of(draining)), 2, step=0.02)
    assert said and said[1]["reason"] == "draining", said
    moved = wait_for_moved(page, draining_name)
    code = draining.process.wait(timeout=DRAIN_S + 8)
    drained_s = time.monotonic() - start
    heard = page.evaluate("window.__heard")
    print(f"\ndrain: the page moved to {moved['replica']}; the replica exited with {code} {drained_s:.2f} s after "
          f"SIGTERM; the page heard {heard}")
    assert code == 0, replica_log(draining)
    assert moved["replica"] == freed and ["close", 1012] in heard, heard
    assert heard.index(["stats", 256]) < heard.index(["close", 1012]), "the frame in flight came first"
    assert moved["stats"]["settings"]["vpl_count"] == 256 and moved["notice"]["code"] in ("1012", "1013")
    assert drained_s < DRAIN_S + 8
