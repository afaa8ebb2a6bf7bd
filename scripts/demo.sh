#!/usr/bin/env bash
# Install what is needed and start the browser demo on the built-in Cornell box.
# Listens on 127.0.0.1:8000 (ISM_HOST / ISM_PORT or --host / --port change that) and prints the URL.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python -m server "$@"
