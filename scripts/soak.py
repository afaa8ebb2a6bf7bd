"""Soak a running server: N stream clients orbiting for T seconds, then frames per client, fairness
and the memory of the web and render processes at the start and the end.

    python -m server &
    python scripts/soak.py --url ws://127.0.0.1:8000/api/stream --clients 8 --seconds 300

Each client sends a small orbit after every frame it gets (continuous dragging), so every client
always has work waiting and the scheduler's round robin decides who gets frames. Loopback only.
"""

from __future__ import annotations

import json
import statistics
import threading
import time
import urllib.request
from urllib.parse import urlsplit

from stream_args import stream_parser
from websockets.sync.client import connect


def rss_mib(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/status") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def server_pids(http_url: str) -> tuple[int | None, int | None]:
    """The render process's pid (from /api/health) and its parent, the web process."""
    with urllib.request.urlopen(f"{http_url}/api/health", timeout=5) as reply:
        render_pid = json.loads(reply.read())["render_process"]["pid"]
    try:
        with open(f"/proc/{render_pid}/stat") as stat:
            parent = int(stat.read().rsplit(")", 1)[1].split()[1])
    except OSError:
        parent = None
    return parent, render_pid


def client(url: str, seconds: float, size: int, vpls: int, counts: list[int], errors: list[str], index: int) -> None:
    try:
        with connect(url, max_size=None) as ws:
            json.loads(ws.recv())  # hello
            ws.send(json.dumps({"width": size, "height": size, "vpl_count": vpls}))
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                message = ws.recv(timeout=120)
                if isinstance(message, bytes):
                    counts[index] += 1
                    ws.send(json.dumps({"orbit": [0.5, 0.0], "interactive": True}))
                elif json.loads(message)["type"] == "error":
                    errors.append(json.loads(message)["message"])
    except Exception as exc:  # reported, not raised: one client's failure is a finding
        errors.append(f"client {index}: {type(exc).__name__}: {exc}")


def main() -> None:
    parser = stream_parser(size=256, vpls=64, seconds=300.0)
    parser.add_argument("--clients", type=int, default=8)
    args = parser.parse_args()
    host = urlsplit(args.url)
    if host.hostname not in ("127.0.0.1", "localhost", "::1"):
        raise SystemExit("soak only loopback servers")
    http_url = f"http://{host.netloc}"
    web_pid, render_pid = server_pids(http_url)
    rss_start = {"web": rss_mib(web_pid) if web_pid else None, "render": rss_mib(render_pid) if render_pid else None}
    counts, errors = [0] * args.clients, []
    threads = [threading.Thread(target=client, args=(args.url, args.seconds, args.size, args.vpls, counts, errors, i))
               for i in range(args.clients)]
    started = time.monotonic()
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    elapsed = time.monotonic() - started
    web_pid_end, render_pid_end = server_pids(http_url)
    print(json.dumps({
        "clients": args.clients, "seconds": round(elapsed, 1), "size": args.size, "vpl_count": args.vpls,
        "frames_per_client": counts, "total_fps": round(sum(counts) / elapsed, 2),
        "fairness_min_over_max": round(min(counts) / max(max(counts), 1), 3),
        "frames_stdev_over_mean": round(statistics.pstdev(counts) / max(statistics.mean(counts), 1e-9), 3),
        "rss_mib_start": rss_start,
        "rss_mib_end": {"web": rss_mib(web_pid_end) if web_pid_end else None,
                        "render": rss_mib(render_pid_end) if render_pid_end else None},
        "render_process_restarted": render_pid_end != render_pid, "errors": errors[:10],
    }, indent=1))


if __name__ == "__main__":
    main()
