"""Measure what a browser gets from a running server: frames per second delivered over the WebSocket
the time from a control message to the first frame that reflects it, and a click's time to its pick.

    python -m server &            # or scripts/demo.sh
    python scripts/measure_stream.py --url ws://127.0.0.1:8000/api/stream --size 512 --vpls 256
"""

from __future__ import annotations

import json
import statistics
import time

from stream_args import stream_parser
from websockets.sync.client import connect


def next_frame(ws):  # type: ignore[no-untyped-def]
    """(stats of the next frame, arrival time), skipping the binary payload's own message."""
    while True:
        message = ws.recv()
        if isinstance(message, str):
            data = json.loads(message)
            if data["type"] == "stats":
                return data, time.perf_counter()
            if data["type"] == "error":
                raise RuntimeError(data["message"])


def main() -> None:
    parser = stream_parser(size=512, vpls=256, seconds=15.0)
    parser.add_argument("--latency-samples", type=int, default=8)
    parser.add_argument("--scene", help="a scene name as GET /api/scenes lists it (default: the server's)")
    parser.add_argument("--drag", choices=("orbit", "light"), default="orbit",
                        help="what the drag moves: the camera (orbit) or the light (light_move, persisting VPLs)")
    args = parser.parse_args()
    with connect(args.url, max_size=None) as ws:
        json.loads(ws.recv())  # hello
        setup = {"width": args.size, "height": args.size, "vpl_count": args.vpls, **(
            {"scene": args.scene} if args.scene else {})}
        ws.send(json.dumps(setup))
        stats, _ = next_frame(ws)
        while (stats["width"] != args.size or stats["vpl_count"] != args.vpls
               or (args.scene and stats["settings"]["scene"] != args.scene)):
            stats, _ = next_frame(ws)
        # Continuous interaction: a small orbit per frame keeps frames coming (previews while dragging);
        # each control's time to the frame that shows it is the input-to-frame latency while dragging.
        start, count, previews, drag_latencies = time.perf_counter(), 0, 0, []
        while time.perf_counter() - start < args.seconds:
            sent = time.perf_counter()
            drag = {"orbit": [0.5, 0]} if args.drag == "orbit" else {"light_move": [0.002, 0]}
            ws.send(json.dumps({**drag, "interactive": True}))
            stats, arrived = next_frame(ws)
            drag_latencies.append((arrived - sent) * 1e3)
            count += 1
            previews += stats["preview"]
        dragging_fps = count / (time.perf_counter() - start)
        # Full quality only: one control (an exposure change), wait for its frame; repeat.
        latencies, full_ms = [], []
        for i in range(args.latency_samples):
            sent = time.perf_counter()
            ws.send(json.dumps({"exposure": 0.01 * (i + 1)}))
            while True:
                stats, arrived = next_frame(ws)
                if abs(stats["settings"].get("exposure", 0.0) - 0.01 * (i + 1)) < 1e-9 and not stats["preview"]:
                    break
            latencies.append((arrived - sent) * 1e3)
            full_ms.append(stats["render_ms"])
        # Full quality while orbiting: explicit camera poses (not a motion control, so no preview).
        orbit_latencies, orbit_ms = [], []
        camera = dict(stats["settings"]["camera"])
        for i in range(args.latency_samples):
            position = list(camera["position"])
            position[0] += 0.01 * (1 if i % 2 else -1)
            sent = time.perf_counter()
            ws.send(json.dumps({"camera": {**camera, "position": position}}))
            while True:
                stats, arrived = next_frame(ws)
                if stats["settings"]["camera"]["position"][0] == position[0] and not stats["preview"]:
                    break
            orbit_latencies.append((arrived - sent) * 1e3)
            orbit_ms.append(stats["render_ms"])
        orbit_passes = stats.get("ran")
        # A drag's end after a still view had accumulated: the first full-quality frame at the new pose
        # (its light side comes back from the first sample's kept copy: renderer/core/kept.py).
        accumulated = min(4, int(stats["max_samples"]))  # a server with ISM_MAX_SAMPLES under 4 stops there
        while stats["samples"] < accumulated:
            stats, _ = next_frame(ws)
        release_ms, release_passes = [], None
        for i in range(3):
            for _ in range(3):
                ws.send(json.dumps({"orbit": [0.5 * (1 if i % 2 else -1), 0], "interactive": True}))
                stats, _ = next_frame(ws)
            while stats["preview"]:
                stats, _ = next_frame(ws)
            release_ms.append(stats["render_ms"])
            release_passes = stats.get("ran")
            while stats["samples"] < accumulated:
                stats, _ = next_frame(ws)
        # Picks while the still view accumulates: a click's time to its "picked" answer.
        pick_ms = []
        for i in range(args.latency_samples):
            sent = time.perf_counter()
            ws.send(json.dumps({"pick": [0.2 + 0.6 * ((i * 7) % 10) / 10, 0.2 + 0.6 * ((i * 3) % 10) / 10]}))
            while not (isinstance(m := ws.recv(), str) and json.loads(m)["type"] == "picked"):
                pass
            pick_ms.append((time.perf_counter() - sent) * 1e3)
        print(json.dumps({
            "size": args.size, "vpl_count": args.vpls, "drag": args.drag,
            "scene": stats["settings"]["scene"],
            "fps_while_dragging": round(dragging_fps, 2), "preview_share": round(previews / max(count, 1), 2),
            "drag_control_to_frame_ms_median": round(statistics.median(drag_latencies), 1),
            "fps_full_quality": round(1e3 / statistics.median(latencies), 2),
            "control_to_frame_ms_median": round(statistics.median(latencies), 1),
            "control_to_frame_ms_max": round(max(latencies), 1),
            "full_render_ms_median": round(statistics.median(full_ms), 1),
            "fps_full_quality_orbit": round(1e3 / statistics.median(orbit_latencies), 2),
            "orbit_control_to_frame_ms_median": round(statistics.median(orbit_latencies), 1),
            "orbit_render_ms_median": round(statistics.median(orbit_ms), 1),
            "orbit_passes_run": orbit_passes,
            "release_render_ms_median": round(statistics.median(release_ms), 1),
            "release_passes_run": release_passes,
            "pick_ms_median": round(statistics.median(pick_ms), 1), "pick_ms_max": round(max(pick_ms), 1),
        }, indent=1))


if __name__ == "__main__":
    main()
