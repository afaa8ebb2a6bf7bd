"""The command-line arguments every stream-measuring script shares (measure_stream.py, soak.py)."""

from __future__ import annotations

import argparse


def stream_parser(size: int, vpls: int, seconds: float) -> argparse.ArgumentParser:
    """A parser with --url (the stream), --size, --vpls and --seconds, defaulting to the given values."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--url", default="ws://127.0.0.1:8000/api/stream", help="the server's /api/stream")
    parser.add_argument("--size", type=int, default=size, help="frame width and height, pixels")
    parser.add_argument("--vpls", type=int, default=vpls, help="VPLs of the full-quality frames")
    parser.add_argument("--seconds", type=float, default=seconds, help="how long to measure")
    return parser
