#!/usr/bin/env bash
# Install what is needed and render the built-in Cornell box (800x800, 1024 VPLs) to cornell.png.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/python -m renderer render -o cornell.png --size 800 --vpls 1024 "$@"
echo "wrote $(pwd)/cornell.png"
