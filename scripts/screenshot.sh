#!/usr/bin/env bash
# Retake the README's screenshot (docs/screenshot.png) with the browser test that writes it.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --dev
ISM_WRITE_SCREENSHOT=1 .venv/bin/python -m pytest -q tests/test_browser.py -k readme_screenshot
