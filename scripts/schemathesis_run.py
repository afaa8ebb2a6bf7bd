"""Schemathesis against a server of its own: `python -m server` on a free loopback port with small
bounds (every render it asks for is short), every check on (tests/schemathesis.toml says which answers
schema-valid bodies may get), then the server's answers per operation from its access log.

    .venv/bin/python scripts/schemathesis_run.py --seconds 300     # the long run: 5 minutes
    .venv/bin/python scripts/schemathesis_run.py --max-examples 40 # CI's (tests/test_schema.py)

Fails (exit 1) when schemathesis finds a failure, the server answered a 5xx other than 503, or
/api/compare never rendered (its examples must pass its bounds). Loopback only.
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCHEMATHESIS = Path(sys.executable).parent / "schemathesis"
# The stream's default frame must be within them too (the server refuses to start otherwise).
BOUNDS = {"MAX_PIXELS": "16384", "MAX_GATHER": "5e7", "RENDER_DEADLINE_S": "10", "MAX_REFERENCE_PATHS": "20000",
          "MAX_SAMPLE_PIXELS": "200000", "REFERENCE_DEADLINE_S": "20", "STREAM_WIDTH": "64", "STREAM_HEIGHT": "64"}
ACCESS = re.compile(r'"(GET|POST|PUT|DELETE|PATCH|HEAD|OPTIONS) (/[^ ?"]*)[^"]*" (\d{3})')


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server(log, cache: str) -> tuple[subprocess.Popen, str]:
    port = free_port()
    env = {**os.environ, "ISM_HOST": "127.0.0.1", "ISM_PORT": str(port), "ISM_REFERENCE_CACHE": cache,
           **{f"ISM_{k}": v for k, v in BOUNDS.items()}}
    server = subprocess.Popen([sys.executable, "-m", "server"], cwd=ROOT, env=env, stdout=log,
                              stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and server.poll() is None:
        try:
            with urllib.request.urlopen(f"{url}/api/health", timeout=2):
                return server, url
        except OSError:
            time.sleep(0.3)
    server.kill()
    raise SystemExit("the server did not start")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=int, help="time budget of the run (schemathesis --max-time)")
    parser.add_argument("--max-examples", type=int, default=None, help="examples per operation")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    run = [str(SCHEMATHESIS), "--config-file", str(ROOT / "tests" / "schemathesis.toml"), "run", "--checks", "all",
           "--workers", "1", "--seed", str(args.seed)]
    if args.seconds is not None:
        run += ["--max-time", str(args.seconds), "--max-examples", str(args.max_examples or 100_000)]
    else:
        run += ["--max-examples", str(args.max_examples or 40)]
    with tempfile.TemporaryFile(mode="w+") as log, tempfile.TemporaryDirectory(prefix="ism-reference-") as cache:
        server, url = start_server(log, cache)
        try:
            done = subprocess.run([*run, f"{url}/openapi.json"], capture_output=True, text=True)
        finally:
            server.terminate()
            server.wait(30)
        log.seek(0)
        answers = collections.Counter(ACCESS.findall(log.read()))
    print(done.stdout[-6000:], done.stderr[-2000:], sep="\n")
    by_operation: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for (verb, path, code), count in answers.items():
        by_operation[f"{verb} {path}"][code] += count
    for operation, codes in sorted(by_operation.items()):
        print(f"{operation:24} " + "  ".join(f"{code}: {n}" for code, n in sorted(codes.items())))
    server_errors = sum(n for (_, _, code), n in answers.items() if code.startswith("5") and code != "503")
    compared = by_operation["POST /api/compare"]["200"]
    print(f"5xx other than 503: {server_errors}; /api/compare rendered {compared} times")
    return 0 if done.returncode == 0 and server_errors == 0 and compared > 0 else 1


if __name__ == "__main__":
    sys.exit(main())
