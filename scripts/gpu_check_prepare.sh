#!/usr/bin/env bash
# scripts/gpu-check.sh --prepare: build, on a machine that reaches PyPI and Debian's archive, what the
# offline GPU check carries to a GPU machine that has no network, and print the command to run there.
#   .whl/  cp312 manylinux x86_64 wheels of scripts/gpu_check_requirements*.txt (pinned, one version each;
#          the server's set is left out when the tree would travel over 64 MiB with it)
#   .gl/   glvnd's EGL/GL loaders as Debian amd64 .debs (libEGL.so.1, libOpenGL.so.0, libGL.so.1, ...);
#          the GPU driver brings its own EGL vendor library
#   .whl-image/  what the GPU machine's python3 already has and is too big to carry (scipy): never
#          travels; --rehearse installs it into its stand-in for that python3
# All three are ignored by git. The scenes the rows need (scenes/sibenik) are tracked and travel with the tree.
# Re-running reuses both folders while their inputs are unchanged (GPU_CHECK_REFRESH=1 fetches again).
set -euo pipefail
cd "$(dirname "$0")/.."

LIMIT_BYTES=$((64 * 1024 * 1024))  # what travels: tracked and untracked-not-ignored files plus carried folders
PYTHON=${GPU_CHECK_PIP_PYTHON:-}
if [ -z "$PYTHON" ]; then
    if [ -x .venv/bin/python ]; then PYTHON=.venv/bin/python; else PYTHON=python3; fi
fi
PLATFORMS=()
for tag in manylinux_2_28 manylinux_2_27 manylinux_2_24 manylinux_2_17 manylinux2014 manylinux_2_5 manylinux1; do
    PLATFORMS+=(--platform "${tag}_x86_64")
done
GL_PACKAGES=(libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2)
REQUIREMENTS=(scripts/gpu_check_requirements.txt scripts/gpu_check_requirements_server.txt)

mib() { awk -v b="$1" 'BEGIN { printf "%.1f MiB", b / 1048576 }'; }
folder_bytes() { find "$@" -type f -printf '%s\n' 2>/dev/null | awk '{ s += $1 } END { print s + 0 }'; }
stamp_of() { cat "$@" | sha256sum | cut -c1-16; }

fetch_wheels() {  # fetch_wheels FOLDER REQUIREMENTS...: FOLDER holds exactly their wheels
    local folder=$1 stamp
    shift
    stamp=$(stamp_of "$@")
    if [ "${GPU_CHECK_REFRESH:-0}" != 1 ] && [ "$(cat "$folder/.stamp" 2>/dev/null)" = "$stamp" ]; then
        echo "prepare: $folder/ is up to date ($(find "$folder" -name '*.whl' | wc -l) wheels)"
        return
    fi
    local fresh
    fresh=$(mktemp -d "${TMPDIR:-/tmp}/gpu-check-whl.XXXXXX")
    local args=()
    for file in "$@"; do args+=(-r "$file"); done
    echo "prepare: downloading the wheels of $* (cp312, manylinux x86_64)"
    if ! "$PYTHON" -m pip download -q --disable-pip-version-check --no-deps --only-binary=:all: \
            --python-version 3.12 --implementation cp "${PLATFORMS[@]}" -d "$fresh" "${args[@]}" >"$fresh.log" 2>&1; then
        grep -v '^WARNING: Location' "$fresh.log" >&2
        exit 1
    fi
    rm -f "$fresh.log"
    local wanted got
    wanted=$(grep -hEv '^\s*(#|$)' "$@" | wc -l)
    got=$(find "$fresh" -name '*.whl' | wc -l)
    if [ "$wanted" != "$got" ]; then
        echo "prepare: expected $wanted wheels, got $got" >&2
        exit 1
    fi
    rm -rf "$folder"
    mv "$fresh" "$folder"
    echo "$stamp" > "$folder/.stamp"
}

fetch_debs() {
    local stamp
    stamp=$(echo "${GL_PACKAGES[*]}" | sha256sum | cut -c1-16)
    if [ "${GPU_CHECK_REFRESH:-0}" != 1 ] && [ "$(cat .gl/.stamp 2>/dev/null)" = "$stamp" ]; then
        echo "prepare: .gl/ is up to date ($(find .gl -name '*.deb' | wc -l) packages)"
        return
    fi
    # amd64 package lists of their own, so this works on any host architecture and leaves apt's state alone.
    local lists
    lists=$(mktemp -d "${TMPDIR:-/tmp}/gpu-check-apt.XXXXXX")
    mkdir -p "$lists/partial"
    local options=(-o APT::Architecture=amd64 -o APT::Architectures=amd64 -o "Dir::State::Lists=$lists")
    echo "prepare: downloading ${GL_PACKAGES[*]} (Debian, amd64)"
    apt-get "${options[@]}" update -qq
    rm -rf .gl
    mkdir -p .gl
    (cd .gl && apt-get "${options[@]}" download -qq "${GL_PACKAGES[@]}")
    rm -rf "$lists"
    echo "$stamp" > .gl/.stamp
}

travelling_bytes() {  # the tree as the device tool sends it: tracked and untracked files git does not ignore
    git ls-files -z -co --exclude-standard | xargs -0 -r stat -c %s 2>/dev/null | awk '{ s += $1 } END { print s + 0 }'
}

fetch_debs
fetch_wheels .whl "${REQUIREMENTS[@]}"
fetch_wheels .whl-image scripts/gpu_check_requirements_image.txt
tree=$(travelling_bytes)
total=$((tree + $(folder_bytes .whl .gl)))
if [ "$total" -gt "$LIMIT_BYTES" ]; then
    echo "prepare: $(mib "$total") would travel: leaving the server's wheels out (the check then skips its server step)"
    fetch_wheels .whl "${REQUIREMENTS[0]}"
    total=$((tree + $(folder_bytes .whl .gl)))
fi

for scene in scenes/sibenik/sibenik.obj; do
    git ls-files --error-unmatch "$scene" >/dev/null 2>&1 || { echo "prepare: $scene is not in the tree" >&2; exit 1; }
done
for folder in .whl .gl .whl-image; do
    git check-ignore -q "$folder/x" || { echo "prepare: $folder/ is not ignored by git (.gitignore)" >&2; exit 1; }
done

echo "prepare: what travels: tree $(mib "$tree") + .whl $(mib "$(folder_bytes .whl)") + .gl $(mib "$(folder_bytes .gl)")" \
     "= $(mib "$total") of $(mib "$LIMIT_BYTES")"
if [ "$total" -gt "$LIMIT_BYTES" ]; then
    echo "prepare: over the limit even without the server's wheels" >&2
    exit 1
fi
cat <<'EOF'
prepare: the device command (the device tool's run; a plain GPU machine runs the same line in a copy of the
         tree with .whl/ and .gl/ beside it, OUT being any folder):
    command:   bash scripts/gpu-check.sh "$OUT"
    carry:     [".whl", ".gl"]
    timeout_s: 600
prepare: rehearse it here first: bash scripts/gpu-check.sh --rehearse --quick
EOF
