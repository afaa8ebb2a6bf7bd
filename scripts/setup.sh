#!/usr/bin/env bash
# Install what the project needs on Debian/Ubuntu: Mesa's EGL (headless OpenGL on the CPU, or the
# vendor's EGL on a GPU machine) when missing, and a virtual environment in .venv with the project.
#   scripts/setup.sh          runtime dependencies
#   scripts/setup.sh --dev    plus the test and lint tools
set -euo pipefail
cd "$(dirname "$0")/.."

SYSTEM_PACKAGES=(libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri libgles2)
missing=()
for package in "${SYSTEM_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed" || missing+=("$package")
done
PYTHON=${PYTHON:-python3}
if ! "$PYTHON" -c 'import sys; assert sys.version_info >= (3, 11)' 2>/dev/null; then
    echo "error: $PYTHON is not Python 3.11 or newer (set PYTHON=...)" >&2
    exit 1
fi
"$PYTHON" -c 'import ensurepip, venv' 2>/dev/null || missing+=(python3-venv)
# The browser tests drive Debian's Chromium (never a downloaded one).
if [ "${1:-}" = "--dev" ] && ! command -v chromium >/dev/null 2>&1; then
    missing+=(chromium)
fi
# The replicas test runs Debian's HAProxy in front of three servers.
if [ "${1:-}" = "--dev" ] && ! command -v haproxy >/dev/null 2>&1; then
    missing+=(haproxy)
fi
# The README's curl examples run as tests.
if [ "${1:-}" = "--dev" ] && ! command -v curl >/dev/null 2>&1; then
    missing+=(curl)
fi
if [ ${#missing[@]} -gt 0 ]; then
    echo "installing system packages: ${missing[*]}"
    SUDO=""
    [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
if [ "${1:-}" = "--dev" ]; then
    .venv/bin/python -m pip install -q -e ".[dev,reference]"
else
    .venv/bin/python -m pip install -q -e ".[reference]"
fi
