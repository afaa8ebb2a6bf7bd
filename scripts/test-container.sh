#!/usr/bin/env bash
# Build the image with podman from a locally made Debian base, start the server from the built image,
# render one frame through POST /api/render, check it is a valid PNG of the right size and not blank,
# stop the server and clean up. Runs without a registry and without `podman run` (which fails on these
# machines): the image is mounted and its command run under chroot on the host's network.
set -euo pipefail
cd "$(dirname "$0")/.."

for tool in podman debootstrap; do
    if ! command -v "$tool" >/dev/null 2>&1; then
        echo "error: $tool is missing; install it (apt-get install -y podman debootstrap) to test the container" >&2
        exit 1
    fi
done
if [ "$(id -u)" -ne 0 ]; then
    echo "error: run as root (debootstrap, podman image mount and chroot need it)" >&2
    exit 1
fi

WORK=$(mktemp -d /tmp/ism-container.XXXXXX)
TAG="ism-$(date +%s)-$$"
BASE="localhost/ism-base:$TAG"
IMAGE="localhost/ism-gi:$TAG"
MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
PORT=${ISM_TEST_PORT:-$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')}
MOUNT=""
SERVER_PID=""

cleanup() {
    set +e
    [ -n "$SERVER_PID" ] && kill "$SERVER_PID" 2>/dev/null && wait "$SERVER_PID" 2>/dev/null
    if [ -n "$MOUNT" ]; then
        for sub in tmp proc sys dev; do umount -l "$MOUNT/$sub" 2>/dev/null; done
        podman image unmount "$IMAGE" >/dev/null 2>&1
    fi
    podman rmi -f "$IMAGE" "$BASE" >/dev/null 2>&1
    rm -rf "$WORK"
}
trap cleanup EXIT

echo "== base image: debootstrap bookworm (minbase) from $MIRROR"
debootstrap --variant=minbase bookworm "$WORK/rootfs" "$MIRROR" >"$WORK/debootstrap.log" 2>&1 \
    || { tail -20 "$WORK/debootstrap.log" >&2; echo "error: debootstrap failed" >&2; exit 1; }
tar -C "$WORK/rootfs" -c . | podman import - "$BASE" >/dev/null
rm -rf "$WORK/rootfs"

echo "== build $IMAGE"
# pip inside the build trusts the host's CA bundle (which may hold a proxy's CA), mounted beside the
# image's own /etc/ssl so that Debian's ca-certificates still installs there.
volumes=()
if [ -f /etc/ssl/certs/ca-certificates.crt ]; then
    printf '[global]\ncert = /run/host-ca.crt\n' >"$WORK/pip.conf"
    volumes+=(--volume /etc/ssl/certs/ca-certificates.crt:/run/host-ca.crt:ro
              --volume "$WORK/pip.conf:/etc/pip.conf:ro")
fi
podman build --isolation chroot --pull=never --network host ${volumes[@]+"${volumes[@]}"} \
    --build-arg "BASE_IMAGE=$BASE" -t "$IMAGE" . >"$WORK/build.log" 2>&1 \
    || { tail -40 "$WORK/build.log" >&2; echo "error: podman build failed" >&2; exit 1; }
SIZE=$(podman image inspect "$IMAGE" --format '{{.Size}}')
echo "image size: $((SIZE / 1024 / 1024)) MiB"

echo "== start the server from the image (chroot on the mounted image, port $PORT)"
MOUNT=$(podman image mount "$IMAGE")
mount --bind /proc "$MOUNT/proc"
mount --bind /sys "$MOUNT/sys"
mount --bind /dev "$MOUNT/dev"
# The mounted image is read-only, as a Kubernetes pod's root file system is (deploy/k8s: an emptyDir on
# /tmp, HOME on a volume): a tmpfs on /tmp, HOME under it.
mount -t tmpfs -o mode=1777 tmpfs "$MOUNT/tmp"
# The image's own command, user and environment, as `podman run` would use them.
chroot --userspec=10001:10001 "$MOUNT" /usr/bin/env -i PATH=/usr/bin:/bin HOME=/tmp \
    ISM_HOST=127.0.0.1 ISM_PORT="$PORT" ISM_SCENE_DIRS='[]' PYTHONUNBUFFERED=1 \
    /bin/sh -c 'cd /app && exec /opt/venv/bin/python -m server' >"$WORK/server.log" 2>&1 &
SERVER_PID=$!

check() {
    chroot "$MOUNT" /opt/venv/bin/python - "$PORT" <<'PY'
import io, json, sys, time, urllib.request
port = sys.argv[1]
base = f"http://127.0.0.1:{port}"
for _ in range(120):
    try:
        health = json.load(urllib.request.urlopen(f"{base}/api/health", timeout=2))
        break
    except OSError:
        time.sleep(0.5)
else:
    sys.exit("the server did not answer /api/health")
print("health:", health["status"], health["device"].get("renderer"))
body = json.dumps({"width": 160, "height": 120, "vpl_count": 64}).encode()
request = urllib.request.Request(f"{base}/api/render", body, {"Content-Type": "application/json"})
response = urllib.request.urlopen(request, timeout=120)
data = response.read()
from PIL import Image
import numpy as np
image = Image.open(io.BytesIO(data))
assert response.headers["Content-Type"] == "image/png", response.headers["Content-Type"]
assert image.format == "PNG" and image.size == (160, 120), (image.format, image.size)
pixels = np.asarray(image.convert("RGB"), dtype=np.float64)
assert pixels.std() > 5 and pixels.mean() > 10, f"blank image: mean {pixels.mean():.1f}, std {pixels.std():.1f}"
print(f"rendered: PNG {image.size[0]}x{image.size[1]}, mean {pixels.mean():.1f}, std {pixels.std():.1f}")
# The image carries the path-traced reference (Mitsuba 3, scalar_rgb) the page measures against.
body = json.dumps({"width": 32, "height": 32, "method": "reference", "reference_spp": 4, "format": "npy"}).encode()
request = urllib.request.Request(f"{base}/api/render", body, {"Content-Type": "application/json"})
reference = np.load(io.BytesIO(urllib.request.urlopen(request, timeout=300).read()))
assert reference.shape == (32, 32, 3) and np.isfinite(reference).all() and reference.mean() > 0, reference.mean()
print(f"reference: 32x32 at 4 spp, mean radiance {reference.mean():.3f}")
PY
}
if ! check; then
    echo "--- server log" >&2
    cat "$WORK/server.log" >&2
    echo "error: the container did not serve a valid frame" >&2
    exit 1
fi
echo "container test passed"
