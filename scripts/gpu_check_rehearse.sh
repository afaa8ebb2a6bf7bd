#!/usr/bin/env bash
# scripts/gpu-check.sh --rehearse [--quick] [--keep]: run the GPU check's device command here, as the GPU
# machine would, so that its first run there works:
#   - in a clean folder holding only what travels (tracked and untracked-not-ignored files, .whl/, .gl/);
#   - with python3 a fresh venv of pyenv's Python 3.12 (the standard library and pip, and of the packages the
#     GPU machine's python3 3.12 has, only .whl-image/: scipy), and an environment emptied with env -i;
#   - with the network cut (unshare -n, where it works: as root; else pip is kept off the index with
#     PIP_NO_INDEX and PIP_CONFIG_FILE=/dev/null), apt-get and apt shims that fail;
#   - on llvmpipe, with GPU_CHECK_ALLOW_CPU=1; --quick (GPU_CHECK_QUICK=1) runs each step on tiny sizes.
# Then it checks what came back: at most 8 files in $OUT, the summary and the archive, every step ok.
# GPU_CHECK_REHEARSE_PYTHON names another Python 3.12; --keep leaves the folder (else it is removed);
# GPU_CHECK_TESTS, GPU_CHECK_TESTS_CAP_S, GPU_CHECK_BUDGET_S and GPU_CHECK_FRAMES are passed through.
set -euo pipefail
cd "$(dirname "$0")/.."
quick=0
keep=0
for arg in "$@"; do
    case $arg in
        --quick) quick=1 ;;
        --keep) keep=1 ;;
        *) echo "usage: scripts/gpu-check.sh --rehearse [--quick] [--keep]" >&2; exit 2 ;;
    esac
done
for folder in .whl .gl; do
    if ! ls "$folder"/* >/dev/null 2>&1; then
        echo "rehearse: $folder/ is missing: run bash scripts/gpu-check.sh --prepare first" >&2
        exit 2
    fi
done
python312=${GPU_CHECK_REHEARSE_PYTHON:-}
if [ -z "$python312" ]; then
    pyenv_root=${PYENV_ROOT:-$HOME/.pyenv}
    python312=$(ls -d "$pyenv_root"/versions/3.12*/bin/python3.12 2>/dev/null | sort -V | tail -1 || true)
fi
if [ -z "$python312" ] || ! "$python312" -c 'import sys; assert sys.version_info[:2] == (3, 12)' 2>/dev/null; then
    echo "rehearse: no Python 3.12 (pyenv install 3.12, or GPU_CHECK_REHEARSE_PYTHON=...)" >&2
    exit 2
fi

root=$(mktemp -d /tmp/gpu-check-rehearsal.XXXXXX)
[ "$keep" = 1 ] || trap 'rm -rf "$root"' EXIT
mkdir -p "$root/repo" "$root/out" "$root/tmp" "$root/home" "$root/shims"
# What the device tool sends: the files git tracks or does not ignore (as they are now), and the carried folders.
git ls-files -z -co --exclude-standard | while IFS= read -r -d '' path; do
    [ -f "$path" ] && printf '%s\0' "$path"
done | tar --null -T - -cf - | tar -xf - -C "$root/repo"
cp -r .whl .gl "$root/repo/"
"$python312" -m venv "$root/python"
# The GPU machine's python3 has scipy of its own (too big to carry): the stand-in gets it from .whl-image/.
if ls .whl-image/*.whl >/dev/null 2>&1; then
    "$root/python/bin/python3" -m pip install -q --no-index --no-deps --disable-pip-version-check .whl-image/*.whl
fi
for tool in apt-get apt; do
    printf '#!/bin/sh\necho "rehearsal: %s called: the GPU machine has no network" >&2\nexit 100\n' "$tool" \
        > "$root/shims/$tool"
    chmod +x "$root/shims/$tool"
done
# A new network namespace has only the loopback interface, down: bring it up (the server step uses it).
network=(unshare -n sh -c 'ip link set lo up 2>/dev/null || ifconfig lo up 2>/dev/null; exec "$@"' rehearsal)
if ! unshare -n true 2>/dev/null; then
    network=()
fi
environment=(env -i "PATH=$root/shims:$root/python/bin:/usr/local/bin:/usr/bin:/bin" "HOME=$root/home"
             "TMPDIR=$root/tmp" "OUT=$root/out" "LANG=C.UTF-8" "GPU_CHECK_ALLOW_CPU=1" "GPU_CHECK_QUICK=$quick"
             "PIP_CONFIG_FILE=/dev/null" "PIP_NO_INDEX=1")
for name in GPU_CHECK_TESTS GPU_CHECK_TESTS_CAP_S GPU_CHECK_BUDGET_S GPU_CHECK_FRAMES; do  # passed through
    [ -n "${!name:-}" ] && environment+=("$name=${!name}")
done
if [ ${#network[@]} -gt 0 ]; then
    cut=$("${network[@]}" "${environment[@]}" python3 -c '
import socket
try:
    socket.create_connection(("pypi.org", 443), timeout=3)
    print("NOT cut")
except OSError as exc:
    print(f"cut ({type(exc).__name__})")')
    echo "rehearse: network ${cut} by unshare -n"
else
    echo "rehearse: unshare -n does not work here: the network stays, pip runs with --no-index, apt-get is a shim"
fi
echo "rehearse: python3 = $("$root/python/bin/python3" -c 'import sys; print(sys.version.split()[0])') (fresh venv" \
     "of $python312); clean folder $root/repo ($(du -sm --apparent-size "$root/repo" | cut -f1) MiB); mode" \
     "$([ "$quick" = 1 ] && echo quick || echo full)"
command='bash scripts/gpu-check.sh "$OUT"'  # the device command, as --prepare prints it
echo "rehearse: running: $command"
set +e
(cd "$root/repo" && "${network[@]}" "${environment[@]}" bash -c "$command")
rc=$?
set -e
echo "rehearse: the device command exited $rc"
files=$(find "$root/out" -type f | wc -l)
problems=()
[ "$files" -le 8 ] || problems+=("$files files in \$OUT (at most 8 come back)")
[ -s "$root/out/summary.txt" ] || problems+=("no summary.txt")
[ -s "$root/out/gpu-check.tar.gz" ] || problems+=("no gpu-check.tar.gz")
[ "$rc" = 0 ] || problems+=("the device command failed (exit $rc)")
echo "rehearse: \$OUT holds $files file(s): $(cd "$root/out" && ls | tr '\n' ' ')"
if [ ${#problems[@]} -gt 0 ]; then
    printf 'rehearse: FAILED: %s\n' "${problems[@]}" >&2
    [ "$keep" = 1 ] && echo "rehearse: left in $root"
    exit 1
fi
echo "rehearse: ok"
[ "$keep" = 1 ] && echo "rehearse: left in $root"
exit 0
