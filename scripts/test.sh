#!/usr/bin/env bash
# Install what is needed (Mesa EGL, the venv with the dev tools) and run the linter and the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --dev
.venv/bin/python -m ruff check renderer server tests scripts
# pytest exits 5 when it collects no test: that fails this script too, as it should.
.venv/bin/python -m pytest -q "$@"
