#!/usr/bin/env bash
# The GPU check (issue 11): one short run, under 5 minutes, on a machine with an NVIDIA GPU.
#   bash scripts/gpu-check.sh [OUT_DIR]        (default: gpu-check-<date>-<time>)
# 1. installs what is missing (Mesa/glvnd EGL packages, the venv with the dev tools; a .venv that
#    travelled with the tree is reused, and .gl/*.deb, if present, is unpacked for machines without
#    the glvnd loader and no network);
# 2. prints the GL device that EGL picked, and fails if it is Mesa's llvmpipe (the check would then
#    measure the CPU; GPU_CHECK_ALLOW_CPU=1 goes on, to try the script itself);
# 3. runs the tests of the renderer on GL (not the server ones, whose deadlines assume a CPU's speed);
# 4. runs the bench rows of the thesis' two tables at 800x800 (Cornell box and Sibenik) and Sibenik
#    at 1920x1080 with 1024 VPLs, and writes their JSON and tables under OUT_DIR.
# Scenes come from the project's scenes/ (or ISM_SCENES_DIR).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT_DIR=${1:-gpu-check-$(date +%Y%m%d-%H%M%S)}
mkdir -p "$OUT_DIR"
echo "gpu-check: writing under $OUT_DIR"

if ls .gl/*.deb >/dev/null 2>&1; then
    for deb in .gl/*.deb; do dpkg -x "$deb" /; done
    ldconfig
fi
# Containers that mount the driver under /usr/local/nvidia do not register its EGL vendor file.
NVIDIA_EGL_VENDOR=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
if [ -z "${__EGL_VENDOR_LIBRARY_FILENAMES:-}" ] && [ -f "$NVIDIA_EGL_VENDOR" ]; then
    export __EGL_VENDOR_LIBRARY_FILENAMES=$NVIDIA_EGL_VENDOR
fi
if [ ! -x .venv/bin/python ]; then
    bash scripts/setup.sh --dev
fi
PY=.venv/bin/python
FRAMES=${GPU_CHECK_FRAMES:-5}  # timed frames per bench row (median)

nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>/dev/null \
    | sed 's/^/gpu-check: nvidia-smi: /' || echo "gpu-check: nvidia-smi not found"
$PY - "$OUT_DIR/device.json" <<'EOF'
import json
import os
import sys

from renderer.core.gl import create_context, describe_context

device = describe_context(create_context())
print("gpu-check: EGL picked", json.dumps(device))
with open(sys.argv[1], "w") as out:
    json.dump(device, out, indent=1)
if "llvmpipe" in device.get("renderer", "").lower() and os.environ.get("GPU_CHECK_ALLOW_CPU") != "1":
    sys.exit("gpu-check: EGL gave Mesa's llvmpipe, not the GPU: is the NVIDIA EGL vendor file installed "
             "(__EGL_VENDOR_LIBRARY_FILENAMES=.../10_nvidia.json)?")
EOF

echo "gpu-check: the tests that use GL"
$PY -m pytest -q -x -p no:cacheprovider tests/test_passes.py tests/test_pipeline.py tests/test_cornell.py \
    tests/test_accumulation.py tests/test_lights.py tests/test_objects.py tests/test_bounces.py \
    2>&1 | tee "$OUT_DIR/tests.txt" | tail -5 || echo "gpu-check: some tests FAILED (see $OUT_DIR/tests.txt); the bench runs anyway"

echo "gpu-check: the thesis' tables at 800x800"
$PY -m renderer.tools.bench --scene cornell_box --scene sibenik --frames $FRAMES --warmup 2 \
    --json "$OUT_DIR/thesis-800.json" --out "$OUT_DIR/thesis-800" 2>&1 | grep -v "row/s" || true
for motion in light camera; do
    $PY -m renderer.tools.bench --scene cornell_box --vpls 1024 --motion "$motion" --frames $FRAMES --warmup 2 \
        --json "$OUT_DIR/cornell-800-1024-$motion.json" --out "$OUT_DIR/cornell-800-1024-$motion" \
        2>&1 | grep -v "row/s" || true
done
echo "gpu-check: Sibenik 1920x1080, 1024 VPLs"
$PY -m renderer.tools.bench --scene sibenik --vpls 1024 --width 1920 --height 1080 --frames $FRAMES --warmup 2 --passes \
    --json "$OUT_DIR/sibenik-1080-1024.json" --out "$OUT_DIR/sibenik-1080-1024" 2>&1 | grep -v "row/s" || true
echo "gpu-check: done; JSON under $OUT_DIR"
