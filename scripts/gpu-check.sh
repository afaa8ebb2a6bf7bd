#!/usr/bin/env bash
# The offline GPU check (issues 11, 23): one run of at most 9 minutes on a GPU machine without network.
#   bash scripts/gpu-check.sh --prepare             here, with the registries: build .whl/ and .gl/, print the
#                                                   device command (scripts/gpu_check_prepare.sh)
#   bash scripts/gpu-check.sh --rehearse [--quick]  here: the device command on llvmpipe, Python 3.12, no
#                                                   network, from a clean copy (scripts/gpu_check_rehearse.sh)
#   bash scripts/gpu-check.sh [--quick] [OUT_DIR]   the device command: the check itself (OUT_DIR: $OUT, else
#                                                   gpu-check-<date>-<time>)
# The check never runs apt or pip against a registry. It unpacks .gl/*.deb into a folder of its own (the
# glvnd loaders, on LD_LIBRARY_PATH), prints the GPU and the EGL devices before anything else, installs
# .whl/ with pip --no-index --no-deps --target, then runs, each step under a timeout and all within
# GPU_CHECK_BUDGET_S (540): the context on the device renderer.core.gl chooses (ISM_REQUIRE_GPU=1: it
# stops on a software rasteriser unless GPU_CHECK_ALLOW_CPU=1), the renderer's GL tests (no -x), the
# thesis' two tables at 800x800, the Cornell box at 1024 VPLs with the light and with the camera moving,
# Sibenik at 1920x1080 with 1024 VPLs and --passes, the temporal bench (where the bench has --temporal)
# and the server with two render processes on the device (where it has ISM_RENDER_DEVICES; else one),
# its stream measured in the three scenes (scripts/measure_stream.py).
# OUT_DIR gets two files: summary.txt (rewritten after every step) and gpu-check.tar.gz (every log,
# JSON, table and plot). GPU_CHECK_QUICK=1 (--quick) runs every step on tiny sizes, for rehearsals;
# GPU_CHECK_TESTS (test files), GPU_CHECK_TESTS_CAP_S and GPU_CHECK_BUDGET_S change the tests and the times.
set -uo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in
    --prepare) shift; exec bash scripts/gpu_check_prepare.sh "$@" ;;
    --rehearse) shift; exec bash scripts/gpu_check_rehearse.sh "$@" ;;
    --quick) shift; export GPU_CHECK_QUICK=1 ;;
    -h|--help) awk 'NR > 1 && /^#/ { print; next } NR > 1 { exit }' "$0"; exit 0 ;;
esac
export PYTHONUNBUFFERED=1 TQDM_DISABLE=1 PIP_DISABLE_PIP_VERSION_CHECK=1
OUT_DIR=${1:-${OUT:-gpu-check-$(date +%Y%m%d-%H%M%S)}}
BUDGET=${GPU_CHECK_BUDGET_S:-540}
RESERVE=15  # seconds kept for the archive at the end
QUICK=${GPU_CHECK_QUICK:-0}
FRAMES=${GPU_CHECK_FRAMES:-5}
PY=${GPU_CHECK_PYTHON:-python3}
mkdir -p "$OUT_DIR" || exit 2
OUT_DIR=$(cd "$OUT_DIR" && pwd)
WORK=$(mktemp -d "${TMPDIR:-/tmp}/gpu-check.XXXXXX")  # results, archived into OUT_DIR (at most 8 files come back)
SUMMARY=$OUT_DIR/summary.txt
STEPS=$WORK/steps.txt
: > "$STEPS"
exec > >(tee -a "$WORK/console.log") 2>&1

summarize() {  # summary.txt: the steps so far, the device, the tests' tally, the bench tables
    {
        echo "gpu-check $(date -u +%Y-%m-%dT%H:%M:%SZ) on $(uname -n); mode $([ "$QUICK" = 1 ] && echo quick || echo full);" \
             "budget ${BUDGET}s, ${SECONDS}s used"
        [ -s "$WORK/nvidia-smi.log" ] && sed 's/^/nvidia-smi: /' "$WORK/nvidia-smi.log"
        [ -s "$WORK/egl.log" ] && { echo "EGL devices (before the install):"; sed 's/^/  /' "$WORK/egl.log"; }
        [ -s "$WORK/device.json" ] && { echo "GL context:"; sed 's/^/  /' "$WORK/device.json"; }
        echo
        printf '%-24s %-8s %7s  %s\n' step status seconds note
        cat "$STEPS"
        if [ -s "$WORK/tests.log" ]; then
            echo
            echo "tests:"
            grep -E '^(FAILED|ERROR) |[0-9]+ (passed|failed)' "$WORK/tests.log" | tail -40 | sed 's/^/  /'
        fi
        for name in thesis-800 cornell-800-1024-light cornell-800-1024-camera sibenik-1080-1024; do
            [ -s "$WORK/$name/bench.md" ] && { echo; echo "$name:"; cat "$WORK/$name/bench.md"; }
        done
        [ -s "$WORK/sibenik-1080-1024.log" ] && grep -q 'ceiling' "$WORK/sibenik-1080-1024.log" &&
            { echo; echo "sibenik-1080-1024 --passes:"; grep -E '^\|' "$WORK/sibenik-1080-1024.log" | head -40; }
        [ -s "$WORK/temporal.log" ] && { echo; echo "temporal:"; grep -E '^\||^Light' "$WORK/temporal.log"; }
        [ -s "$WORK/server.log" ] && { echo; grep '^server: ' "$WORK/server.log"; }
    } > "$SUMMARY.tmp" 2>/dev/null
    mv "$SUMMARY.tmp" "$SUMMARY"
}

pack() {  # the archive, rewritten after every step so a run stopped from outside still leaves one
    tar -czf "$OUT_DIR/gpu-check.tar.gz.tmp" -C "$WORK" --exclude=site --exclude=gl . 2>/dev/null &&
        mv "$OUT_DIR/gpu-check.tar.gz.tmp" "$OUT_DIR/gpu-check.tar.gz"
}

record() {  # record STEP STATUS SECONDS NOTE
    printf '%-24s %-8s %7s  %s\n' "$1" "$2" "$3" "$4" >> "$STEPS"
    summarize
    pack
}

step() {  # step NAME CAP_S COMMAND...: under a timeout (CAP_S, at most what the budget has left), logged
    local name=$1 cap=$2
    shift 2
    local left=$((BUDGET - SECONDS - RESERVE))
    if [ "$left" -lt 10 ]; then
        record "$name" skipped 0 "the budget is spent (${left}s left)"
        return 1
    fi
    [ "$cap" -gt "$left" ] && cap=$left
    echo "gpu-check: == $name (timeout ${cap}s, $((BUDGET - SECONDS))s of the budget left)"
    local start=$SECONDS
    timeout -k 10 "$cap" "$@" 2>&1 | tee "$WORK/$name.log"
    local rc=${PIPESTATUS[0]}
    local took=$((SECONDS - start))
    case $rc in
        0) record "$name" ok "$took" "" ;;
        124|137) record "$name" TIMEOUT "$took" "stopped after ${cap}s" ;;
        *) record "$name" FAILED "$took" "exit $rc: $(grep -v '^\s*$' "$WORK/$name.log" | tail -1 | cut -c1-120)" ;;
    esac
    return $rc
}

skip() { record "$1" skipped 0 "$2"; }

# 1. The GL/EGL loaders, then the GPU and the EGL devices, before anything else.
GLROOT=$WORK/gl
if ls .gl/*.deb >/dev/null 2>&1; then
    mkdir -p "$GLROOT"
    for deb in .gl/*.deb; do
        dpkg-deb -x "$deb" "$GLROOT" 2>/dev/null || (cd "$GLROOT" && ar p "$OLDPWD/$deb" 'data.tar.xz' | tar -xJ)
    done
    LD_LIBRARY_PATH=$GLROOT/usr/lib/x86_64-linux-gnu${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
fi
for dir in /usr/local/nvidia/lib64 /usr/local/nvidia/lib; do
    [ -d "$dir" ] && LD_LIBRARY_PATH=$LD_LIBRARY_PATH:$dir
done
export LD_LIBRARY_PATH=${LD_LIBRARY_PATH:-}
# Containers that mount the driver under /usr/local/nvidia do not register its EGL vendor file: list its
# folder first, and the system's after it (so Mesa's devices, if any, are seen too and the choice matters).
if [ -z "${__EGL_VENDOR_LIBRARY_FILENAMES:-}${__EGL_VENDOR_LIBRARY_DIRS:-}" ]; then
    dirs=""
    for dir in /usr/local/nvidia/share/glvnd/egl_vendor.d /etc/glvnd/egl_vendor.d /usr/share/glvnd/egl_vendor.d; do
        [ -d "$dir" ] && dirs=${dirs:+$dirs:}$dir
    done
    [ -n "$dirs" ] && export __EGL_VENDOR_LIBRARY_DIRS=$dirs
fi
echo "gpu-check: writing $OUT_DIR/summary.txt and gpu-check.tar.gz; LD_LIBRARY_PATH=$LD_LIBRARY_PATH" \
     "__EGL_VENDOR_LIBRARY_DIRS=${__EGL_VENDOR_LIBRARY_DIRS:-} __EGL_VENDOR_LIBRARY_FILENAMES=${__EGL_VENDOR_LIBRARY_FILENAMES:-}"
if command -v nvidia-smi >/dev/null 2>&1; then
    timeout 20 nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader > "$WORK/nvidia-smi.log" 2>&1
    cat "$WORK/nvidia-smi.log"
else
    echo "not found" > "$WORK/nvidia-smi.log"
fi
step egl 30 "$PY" -m renderer.core.gl  # the standard library only: no install needed yet

# 2. The wheels, into a folder of their own ahead of the interpreter's packages.
# .whl-image/ (scipy: too big to carry) is installed too where it came along; else the image's copy serves.
if ls .whl/*.whl >/dev/null 2>&1; then
    SITE=$WORK/site
    wheels=(.whl/*.whl)
    ls .whl-image/*.whl >/dev/null 2>&1 && wheels+=(.whl-image/*.whl)
    if step install 150 "$PY" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target "$SITE" \
            "${wheels[@]}"; then
        export PYTHONPATH=$SITE${PYTHONPATH:+:$PYTHONPATH}
    fi
elif [ -x .venv/bin/python ]; then
    PY=.venv/bin/python
    skip install "no .whl/: using .venv (scripts/setup.sh --dev)"
else
    skip install "no .whl/ and no .venv: run bash scripts/gpu-check.sh --prepare where the registries are reachable"
fi

# Which copy of each package runs (carried or the interpreter's own); a required one missing fails here.
step imports 60 "$PY" -c '
import importlib, sys
required = "numpy moderngl glcontext trimesh PIL scipy rtree pytest tqdm".split()
missing = []
for name in required + "matplotlib flip_evaluator fastapi fastapi_offline uvicorn pydantic_settings websockets prometheus_client".split():
    try:
        module = importlib.import_module(name)
    except ImportError as exc:
        print(f"{name:18} MISSING ({exc})")
        missing += [name] if name in required else []
        continue
    version = getattr(module, "__version__", "?")
    print(f"{name:18} {version:12} {module.__file__}")
print("python", sys.version.split()[0], sys.executable)
sys.exit(f"missing: {missing}" if missing else 0)'

# 3. The context on the chosen device; the rest measures nothing on a software rasteriser.
if [ "${GPU_CHECK_ALLOW_CPU:-0}" != 1 ]; then
    export ISM_REQUIRE_GPU=1
fi
json_of() {  # json_of LOG: the first JSON object in a log (warnings may come before it)
    "$PY" -c 'import json, sys; text = open(sys.argv[1]).read()
print(json.dumps(json.JSONDecoder().raw_decode(text[text.index("{"):])[0], indent=1))' "$1" 2>/dev/null
}
if ! step device 60 "$PY" -m renderer.core.gl --context; then
    json_of "$WORK/device.log" > "$WORK/device.json"
    for name in tests thesis-800 cornell-light cornell-camera sibenik-1080 temporal server; do
        skip "$name" "no GL context on a GPU (see device; GPU_CHECK_ALLOW_CPU=1 goes on)"
    done
    echo "gpu-check: no GPU context; see $SUMMARY"
    exit 1
fi
json_of "$WORK/device.log" > "$WORK/device.json"

# 4. The renderer's tests that use GL (not the server's, whose deadlines assume a CPU's speed).
TESTS=(tests/test_gl_device.py tests/test_passes.py tests/test_pipeline.py tests/test_cornell.py
       tests/test_accumulation.py tests/test_lights.py tests/test_objects.py tests/test_bounces.py
       tests/test_cli_and_scenes.py tests/test_vpl_view.py)
[ "$QUICK" = 1 ] && TESTS=(tests/test_gl_device.py tests/test_passes.py)
[ -n "${GPU_CHECK_TESTS:-}" ] && read -r -a TESTS <<< "$GPU_CHECK_TESTS"  # a rehearsal's choice
step tests "${GPU_CHECK_TESTS_CAP_S:-200}" "$PY" -m pytest -q -rfE -p no:cacheprovider --junitxml="$WORK/tests.xml" "${TESTS[@]}"

# 5. The bench rows.
if [ "$QUICK" = 1 ]; then
    SIZE=(--width 64 --height 64) BIG=(--width 192 --height 108) TIMING=(--frames 1 --warmup 0)
    SMALL=(--ism-size 16 --points-per-ism 64)
else
    SIZE=(--width 800 --height 800) BIG=(--width 1920 --height 1080) TIMING=(--frames "$FRAMES" --warmup 2)
    SMALL=()
fi
bench() {  # bench NAME CAP_S ARGS...
    local name=$1 cap=$2
    shift 2
    step "$name" "$cap" "$PY" -m renderer.tools.bench "${TIMING[@]}" "${SMALL[@]}" "$@" \
        --json "$WORK/$name.json" --out "$WORK/$name"
}
bench thesis-800 150 --scene cornell_box --scene sibenik "${SIZE[@]}"
bench cornell-800-1024-light 45 --scene cornell_box --vpls 1024 --motion light "${SIZE[@]}"
bench cornell-800-1024-camera 45 --scene cornell_box --vpls 1024 --motion camera "${SIZE[@]}"
bench sibenik-1080-1024 90 --scene sibenik --vpls 1024 --passes "${BIG[@]}"

# 6. What exists only once other work lands: the temporal bench, several render processes.
if timeout 60 "$PY" -m renderer.tools.bench --help 2>/dev/null | grep -q -- '--temporal'; then
    if [ "$QUICK" = 1 ]; then
        step temporal 90 "$PY" -m renderer.tools.bench --temporal --scene cornell_box --vpls 16 --size 32 \
            --path-frames 3 --json "$WORK/temporal.json"
    else
        step temporal 90 "$PY" -m renderer.tools.bench --temporal --json "$WORK/temporal.json"
    fi
else
    skip temporal "python -m renderer.tools.bench has no --temporal yet (issue 18)"
fi
if ! "$PY" -c "import fastapi, fastapi_offline, uvicorn, pydantic_settings, websockets, prometheus_client" 2>/dev/null; then
    skip server "the server's packages are not installed (.whl/ without them: see --prepare)"
else
    index=$("$PY" -c 'import json, sys; print(json.load(open(sys.argv[1]))["index"])' "$WORK/device.json")
    processes=1
    grep -rqs ISM_RENDER_DEVICES server/ && processes=2
    [ "$processes" = 1 ] && echo "gpu-check: the server has no ISM_RENDER_DEVICES (issue 22): one render process"
    step server 150 "$PY" scripts/gpu_check_server.py --device "$index" --processes "$processes" \
        --size "$([ "$QUICK" = 1 ] && echo 32 || echo 512)" --json "$WORK/server.json"
fi

summarize
pack
files=$(find "$OUT_DIR" -maxdepth 3 -type f | wc -l)
echo "gpu-check: done in ${SECONDS}s; $files file(s) in $OUT_DIR (at most 8 come back)"
cat "$SUMMARY"
grep -qE ' (FAILED|TIMEOUT) ' "$STEPS" && exit 1
exit 0
