"""The GPU check's server step: ``python -m server`` on a free loopback port with N render processes on
one EGL device, concurrent REST renders, /api/health before and after, the stream measured in each
scene (scripts/measure_stream.py: previews while dragging, full-quality poses, the first full frame
after a drag), then SIGTERM.

    python scripts/gpu_check_server.py --device 0 --processes 2 --size 512 --json server.json

With ``--processes 2`` the server gets ``ISM_RENDER_DEVICES=[d, d]`` (issue 22; a server without it
runs one render process, which /api/health then shows). Exits 0 when every render is a PNG of the size
asked for and health lists the processes asked for (the stream's figures are reported, not judged);
prints and writes its findings as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def get_json(url: str, timeout: float = 5.0) -> dict[str, Any]:
    with urllib.request.urlopen(url, timeout=timeout) as response:
        return json.loads(response.read())


def render(base: str, size: int, seed: int) -> dict[str, Any]:
    body = json.dumps({"width": size, "height": size, "vpl_count": 256, "seed": seed}).encode()
    request = urllib.request.Request(f"{base}/api/render", data=body, headers={"content-type": "application/json"})
    start = time.perf_counter()
    try:
        with urllib.request.urlopen(request, timeout=120) as response:
            data, status = response.read(), response.status
    except urllib.error.HTTPError as exc:
        data, status = exc.read(), exc.code
    seconds = time.perf_counter() - start
    png = data.startswith(PNG_MAGIC)
    width = int.from_bytes(data[16:20], "big") if png else None
    height = int.from_bytes(data[20:24], "big") if png else None
    return {"status": status, "seconds": round(seconds, 3), "bytes": len(data), "png": png,
            "size_ok": png and width == size and height == size}


def stream_figures(port: int, size: int, scene: str, seconds: float) -> dict[str, Any]:
    """measure_stream.py's JSON for one scene, or what went wrong."""
    command = [sys.executable, str(ROOT / "scripts" / "measure_stream.py"), "--url", f"ws://127.0.0.1:{port}/api/stream",
               "--size", str(size), "--seconds", str(seconds), "--latency-samples", "4", "--scene", scene]
    try:
        done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=90)
    except subprocess.TimeoutExpired:
        return {"scene": scene, "error": "no answer within 90 s"}
    text = done.stdout
    try:
        return json.loads(text[text.index("{"):])
    except ValueError:
        tail = (done.stderr or text).strip().splitlines()[-1:] or ["no output"]
        return {"scene": scene, "error": tail[0][-300:]}


def stream_line(found: dict[str, Any]) -> str:
    if "error" in found:
        return f"stream {found['scene']}: {found['error']}"
    return (f"stream {found['scene']}: previews {found['fps_while_dragging']} fps, full-quality poses "
            f"{found['fps_full_quality_orbit']} fps (render {found['orbit_render_ms_median']} ms), first full frame "
            f"after a drag {found['release_render_ms_median']} ms")


def process_count(health: dict[str, Any]) -> int:
    processes = health.get("render_processes")
    return len(processes) if isinstance(processes, list) else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--device", type=int, default=0, help="EGL device index of every render process")
    parser.add_argument("--processes", type=int, default=1, help="render processes (ISM_RENDER_DEVICES when > 1)")
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--renders", type=int, default=4, help="REST renders sent at once")
    parser.add_argument("--startup-s", type=float, default=45.0)
    parser.add_argument("--stream-scenes", default="cornell_box,sibenik/sibenik.obj,sponza/sponza.glb",
                        help="scenes the stream is measured in, comma-separated (empty: none)")
    parser.add_argument("--stream-seconds", type=float, default=3.0, help="how long each drag is measured")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)

    port = free_port()
    base = f"http://127.0.0.1:{port}"
    env = {**os.environ, "ISM_HOST": "127.0.0.1", "ISM_PORT": str(port), "ISM_EGL_DEVICE": str(args.device)}
    if args.processes > 1:
        env["ISM_RENDER_DEVICES"] = json.dumps([args.device] * args.processes)
    report: dict[str, Any] = {"processes_asked": args.processes, "size": args.size}
    server = subprocess.Popen([sys.executable, "-m", "server"], cwd=ROOT, env=env, stdout=sys.stdout,
                              stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + args.startup_s
        health: dict[str, Any] = {}
        while time.monotonic() < deadline and server.poll() is None:
            try:
                health = get_json(f"{base}/api/health")
                if health.get("status") == "ok" and health.get("device"):
                    break
            except (OSError, ValueError):
                pass
            time.sleep(0.5)
        report["startup_s"] = round(args.startup_s - (deadline - time.monotonic()), 1)
        report["health_before"] = health
        if health.get("status") != "ok":
            report["error"] = f"no healthy server within {args.startup_s:.0f} s (exit {server.poll()})"
        else:
            with ThreadPoolExecutor(args.renders) as pool:
                report["renders"] = list(pool.map(lambda seed: render(base, args.size, seed), range(args.renders)))
            report["health_after"] = get_json(f"{base}/api/health")
            report["streams"] = [stream_figures(port, args.size, scene, args.stream_seconds)
                                 for scene in filter(None, args.stream_scenes.split(","))]
            if not all(r["status"] == 200 and r["size_ok"] for r in report["renders"]):
                report["error"] = "a render failed or is not a PNG of the size asked for"
            elif process_count(report["health_after"]) != args.processes:
                report["error"] = (f"/api/health lists {process_count(report['health_after'])} render "
                                   f"process(es), not {args.processes}")
    finally:
        server.send_signal(signal.SIGTERM)
        try:
            report["exit"] = server.wait(timeout=15)
        except subprocess.TimeoutExpired:
            server.kill()
            report["exit"] = "killed after 15 s"
    text = json.dumps(report, indent=1)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    renders = report.get("renders", [])
    slowest = max((r["seconds"] for r in renders), default=0.0)
    statuses = " ".join(str(r["status"]) for r in renders) or "none"
    listed = process_count(report.get("health_after", report["health_before"]))
    print(f"server: {args.processes} render process(es) asked on EGL device {args.device}, health lists {listed}; "
          f"{len(renders)} renders at once ({args.size}x{args.size}): {statuses}, slowest {slowest:.2f} s; "
          f"{report.get('error', 'ok')}")
    for found in report.get("streams", []):
        print(f"server: {stream_line(found)}")
    return 1 if "error" in report else 0


if __name__ == "__main__":
    sys.exit(main())
