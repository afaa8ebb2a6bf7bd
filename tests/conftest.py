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

    def __init__(self, **settings: str) -> None:
        import os
        import subprocess
        import sys

        self.port = free_port()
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
