"""Shared fixtures: one GL context for the session, GL error checks around every test that uses it,
small synthetic scenes, and diff images for failed image comparisons."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from renderer.request import Camera, SpotLight
from renderer.scenes import SCENES_DIR, Material, Scene, make_scene

FAILURE_DIR = Path(__file__).parent / "_failures"


@pytest.fixture(scope="session")
def renderer():
    from renderer.renderer import Renderer

    instance = Renderer(timing="finish")
    yield instance
    instance.release()


@pytest.fixture(autouse=True)
def gl_errors_checked(request):
    """The GL error flag must be clear before and after each test that touches the context."""
    if "renderer" not in request.fixturenames:
        yield
        return
    renderer = request.getfixturevalue("renderer")
    assert renderer.ctx.error == "GL_NO_ERROR", "GL error left by an earlier test"
    yield
    assert renderer.ctx.error == "GL_NO_ERROR", "this test left a GL error"


def facing_pairs(renderer, pairs: int, seed: int = 7) -> dict[str, np.ndarray]:
    """Random (pixel, VPL) pairs of the last frame that exchange light (both cosines over 0.05): the
    receiver `x` and its normal `n`, the VPL index `ids`, its position `xi` and flux, the distance and
    both cosines."""
    vpls = renderer.read_vpls()
    position = renderer.read_slot("gbuffer.position")
    normal = renderer.read_slot("gbuffer.normal")[..., :3]
    rng = np.random.default_rng(seed)
    pixels = np.argwhere(position[..., 3] > 0)
    chosen = pixels[rng.integers(0, len(pixels), pairs)]
    ids = rng.choice(np.flatnonzero(vpls["valid"]), pairs)
    x = position[chosen[:, 0], chosen[:, 1], :3].astype(np.float64)
    n = normal[chosen[:, 0], chosen[:, 1]].astype(np.float64)
    xi, ni = vpls["position"][ids].astype(np.float64), vpls["normal"][ids].astype(np.float64)
    distance = np.linalg.norm(x - xi, axis=1)
    w = (x - xi) / np.maximum(distance, 1e-30)[:, None]
    cos_vpl, cos_receiver = np.einsum("ij,ij->i", w, ni), np.einsum("ij,ij->i", -w, n)
    keep = (cos_vpl > 0.05) & (cos_receiver > 0.05)
    return {"x": x[keep], "n": n[keep], "ids": ids[keep], "xi": xi[keep], "distance": distance[keep],
            "flux": vpls["flux"][ids[keep]].astype(np.float64), "cos_vpl": cos_vpl[keep],
            "cos_receiver": cos_receiver[keep]}


def exact_visibility(scene, origins: np.ndarray, targets: np.ndarray, epsilon: float) -> np.ndarray:
    """True where the segment origin -> target hits no triangle (trimesh ray casts)."""
    import trimesh

    mesh = trimesh.Trimesh(scene.positions.reshape(-1, 3), np.arange(scene.triangle_count * 3).reshape(-1, 3),
                           process=False)
    direction = targets - origins
    distance = np.linalg.norm(direction, axis=1)
    direction /= distance[:, None]
    locations, ray_index, _ = mesh.ray.intersects_location(origins + direction * epsilon, direction,
                                                           multiple_hits=True)
    hit_distance = np.linalg.norm(locations - origins[ray_index], axis=1)
    blocked = np.zeros(len(origins), dtype=bool)
    blocked[ray_index[hit_distance < distance[ray_index] - 2 * epsilon]] = True
    return ~blocked


def plane_scene(albedo=(0.5, 0.5, 0.5), half_size=50.0, light_height=1.0, cutoff=50.0, beam=30.0,
                intensity=(2.0, 2.0, 2.0)) -> Scene:
    """A large square floor at y = 0 with a spot light looking straight down and a camera above."""
    s = half_size
    quad = np.array([[-s, 0, -s], [s, 0, -s], [s, 0, s], [-s, 0, s]], dtype=np.float64)
    tris = np.array([[quad[0], quad[2], quad[1]], [quad[0], quad[3], quad[2]]])  # normal +y
    camera = Camera((0.0, 3.0, 0.001), (0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=60.0)
    light = SpotLight((0.0, light_height, 0.0), (0.0, 0.0, 0.0), intensity, cutoff, beam)
    return make_scene("plane", tris, None, None, np.zeros(2, int), [Material("floor", albedo)], camera, light, "")


def requires_scene(relative: str) -> Path:
    path = SCENES_DIR / relative
    assert path.is_file(), f"scene {relative} is missing from the project's scenes/ ({SCENES_DIR})"
    return path


def save_diff(name: str, actual: np.ndarray, expected: np.ndarray) -> Path:
    """Write actual | expected | |difference| x 10 side by side as a PNG; returns its path."""
    from PIL import Image

    FAILURE_DIR.mkdir(exist_ok=True)

    def to_8bit(image: np.ndarray) -> np.ndarray:
        image = np.clip(image / max(float(np.percentile(expected, 99)), 1e-6), 0, 1) ** (1 / 2.2)
        return (image * 255).astype(np.uint8)

    diff = np.abs(actual - expected) * 10
    strip = np.concatenate([to_8bit(actual), to_8bit(expected), to_8bit(diff)], axis=1)
    path = FAILURE_DIR / f"{name}.png"
    Image.fromarray(strip).save(path)
    return path


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LiveServer:
    """`python -m server` in its own process on a free port (settings as ISM_* variables)."""

    def __init__(self, port: int | None = None, **settings: str) -> None:
        import os
        import subprocess
        import sys

        self.port = port or free_port()  # a given port: the same server again (a page reconnects to it)
        env = {**os.environ, "ISM_PORT": str(self.port), **{f"ISM_{k.upper()}": v for k, v in settings.items()}}
        # A file, not a pipe: nobody reads the log while tests run, and a full pipe would block the server.
        import tempfile

        self.log = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115 (closed in stop())
        self.process = subprocess.Popen([sys.executable, "-m", "server"], env=env, stdout=self.log,
                                        stderr=subprocess.STDOUT, text=True)
        self.url = f"http://127.0.0.1:{self.port}"
        self.ws_url = f"ws://127.0.0.1:{self.port}/api/stream"
        self._wait_until_healthy()

    def _wait_until_healthy(self, timeout: float = 90.0) -> None:
        import time
        import urllib.request

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                break
            try:
                with urllib.request.urlopen(f"{self.url}/api/health", timeout=1) as response:
                    if response.status == 200:
                        return
            except OSError:
                time.sleep(0.2)
        self.process.kill()
        self.log.seek(0)
        pytest.fail(f"server did not start: {self.log.read()[-3000:]}")

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=20)
            except Exception:
                self.process.kill()
        self.log.close()
