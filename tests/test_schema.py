"""Schemathesis against the live app: every response (status, content type, body, headers) must match
the app's own OpenAPI document, with every check on (tests/schemathesis.toml says why 422 is an
accepted answer to schema-valid data)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import LiveServer

CONFIG = Path(__file__).with_name("schemathesis.toml")
SCHEMATHESIS = shutil.which("schemathesis", path=str(Path(sys.executable).parent))


@pytest.mark.skipif(SCHEMATHESIS is None, reason="schemathesis is not installed (the dev extra)")
def test_every_response_matches_the_openapi_document(capsys):
    # Small bounds keep the renders that schema-valid bodies ask for short.
    server = LiveServer(max_pixels="16384", max_gather="5e7", render_deadline_s="10", max_reference_paths="20000",
                        max_sample_pixels="200000")
    try:
        done = subprocess.run(
            [SCHEMATHESIS, "--config-file", str(CONFIG), "run", f"{server.url}/openapi.json", "--checks", "all",
             "--max-examples", "40", "--workers", "1", "--seed", "1"],
            capture_output=True, text=True, timeout=600,
        )
    finally:
        server.stop()
    counts = re.search(r"(\d+) generated, (.*)", done.stdout)
    with capsys.disabled():
        print(f"\nschemathesis: {counts.group(0) if counts else 'no summary'}")
    assert done.returncode == 0, done.stdout[-6000:] + done.stderr[-2000:]
    assert counts is not None and int(counts.group(1)) > 100
