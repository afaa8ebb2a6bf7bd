"""Schemathesis against the live app: every response (status, content type, body, headers) must match
the app's own OpenAPI document, with every check on (tests/schemathesis.toml says why 422 is an
accepted answer to schema-valid data), /api/compare included with its bounds. The run is
scripts/schemathesis_run.py (the long one: --seconds 300)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "schemathesis_run.py"
SCHEMATHESIS = Path(sys.executable).parent / "schemathesis"


@pytest.mark.skipif(not SCHEMATHESIS.exists(), reason="schemathesis is not installed (the dev extra)")
def test_every_response_matches_the_openapi_document(capsys):
    done = subprocess.run([sys.executable, str(SCRIPT), "--max-examples", "40", "--seed", "1"], capture_output=True,
                          text=True, timeout=600)
    counts = re.search(r"(\d+) generated, (.*)", done.stdout)
    compare = re.search(r"POST /api/compare .*", done.stdout)
    with capsys.disabled():
        print(f"\nschemathesis: {counts.group(0) if counts else 'no summary'}; "
              f"{compare.group(0) if compare else 'no /api/compare'}")
    assert done.returncode == 0, done.stdout[-6000:] + done.stderr[-2000:]
    assert counts is not None and int(counts.group(1)) > 100
    assert compare is not None and " 200: " in compare.group(0)
