"""Server settings from the environment, prefix ``ISM_`` (e.g. ``ISM_PORT=9000``,
``ISM_SCENE_DIRS='["/data/scenes"]'``)."""

from __future__ import annotations

import socket
from pathlib import Path
from typing import Annotated

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from renderer.reference import CACHE_DIR
from renderer.scenes import SCENES_DIR
from renderer.scenes.loaders import SceneLimits
from server.hosts import default_hosts


def default_scene_dirs() -> list[Path]:
    return [SCENES_DIR] if SCENES_DIR.is_dir() else []


_LIMITS = SceneLimits()
DeviceIndex = Annotated[int, Field(ge=0, le=63)]


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="ISM_", extra="ignore")

    host: str = Field("127.0.0.1", description="bind address; 127.0.0.1 unless told otherwise")
    port: int = Field(8000, ge=1, le=65535)
    scene_dirs: list[Path] = Field(default_factory=default_scene_dirs, description="folders searched for scenes")
    default_scene: str = "cornell_box"
    max_pixels: int = Field(2048 * 2048, gt=0, description="largest width * height a request may ask for")
    max_clients: int = Field(16, ge=1, description="WebSocket streams served at once")
    max_clients_per_address: int = Field(8, ge=1, description="WebSocket streams of one client address at once "
                                         "(behind a proxy every client has the proxy's: raise it there)")
    stream_read_timeout_s: float = Field(10.0, ge=1, description="a stream that has not read what it was sent "
                                         "for this long (keepalive pings unanswered) is closed with 1008")
    rest_queue: int = Field(8, ge=1, description="REST renders waiting at once; more get 503")
    stream_width: int = Field(512, ge=16, le=4096)
    stream_height: int = Field(512, ge=16, le=4096)
    stream_vpl_count: int = Field(256, ge=1, le=4096)
    fit_max_side: int = Field(640, ge=64, le=4096, description="largest frame side the page's Fit resolution asks "
                              "for (the canvas's width in device pixels); a GPU server can take 2048")
    preview_divisor: int = Field(2, ge=1, le=8, description="resolution divisor while the user drags")
    preview_vpl_count: int = Field(64, ge=1, le=4096, description="VPL cap while the user drags")
    max_samples: int = Field(64, ge=1, le=1024, description="samples a still stream view accumulates to")
    idle_refine_ms: float = Field(120.0, ge=0, description="quiet time before the full-quality frame")
    settle_ms: float = Field(40.0, ge=0, le=10_000, description="after a still view's first frame, how long to "
                             "wait for more controls before accumulating (a sample stops only between passes)")
    timing: str = Field("auto", pattern="^(auto|query|finish)$")
    # Past one machine: several render processes, a name behind a balancer, a drain on SIGTERM.
    render_devices: list[DeviceIndex] | None = Field(
        None, min_length=1, max_length=16, description="EGL device indices, one render process each (e.g. [0, 1]; "
        "an index twice shares a device); default: one process on the device ISM_EGL_DEVICE names or the first "
        "GPU found")
    replica_name: str | None = Field(None, max_length=200, description="this server's name in /api/health, the "
                                     "X-ISM-Replica header and the stream's hello; default host name:port")
    drain_s: float = Field(10.0, ge=0, le=3600, description="after SIGTERM, how long open streams and REST "
                           "renders in flight may run on (new streams are refused, /api/ready says 503) before "
                           "the server stops")
    # Bounds on what one request may cost, so no request can hold the renderer for long.
    render_deadline_s: float = Field(60.0, gt=0, description="a render still running after this is stopped")
    stale_after_ms: float = Field(250.0, ge=0, description="a stream frame running this long is cancelled by "
                                                           "newer controls")
    max_gather: float = Field(2.0e9, gt=0, description="pixel-VPL evaluations per frame (pixels x VPLs / k^2)")
    max_sample_pixels: float = Field(2.0**28, gt=0, description="pixels x samples of one request (2^28: 512x512 "
                                     "at 1024 samples): each sample has a fixed cost beyond the gather")
    max_splats: float = Field(2.0e8, gt=0, description="ISM splats per frame (vpl_count x points_per_ism)")
    max_exact_triangles: float = Field(5.0e7, gt=0, description="triangles method ir rasterises for one "
                                       "request (scene x VPLs x samples, a long triangle counted as 12; "
                                       "llvmpipe: ~0.5 us each)")
    max_gpu_bytes: int = Field(2 << 30, gt=0, description="GPU memory one request's slots may take")
    max_reference_paths: float = Field(2.0**26, gt=0, description="pixels x reference_spp of a path-traced "
                                       "reference (2^26: 256x256 at 1024 spp)")
    max_body_bytes: int = Field(1 << 20, ge=1024, description="largest request body; more gets 413")
    body_timeout_s: float = Field(30.0, gt=0, le=3600, description="a request body not all in after this "
                                  "long gets 408 (a half-sent body holds its connection no longer)")
    allowed_hosts: list[str] | None = Field(None, description="Host names the server answers to (HTTP and the "
                                            "stream; others get 400); default: the bind address, localhost and "
                                            "127.0.0.1 (bound to 0.0.0.0, the machine's name and address "
                                            "too); [\"*\"]: any")
    allowed_origins: list[str] = Field(default_factory=list, description="Origins allowed to open the stream "
                                       "besides the server's own (e.g. [\"https://demo.example\"]; [\"*\"] for any)")
    # The path-traced reference (compare, the reference method, the page's measurement): one reference
    # process, bounded like the renders.
    reference_queue: int = Field(4, ge=1, description="references waiting at once; more get 503")
    reference_deadline_s: float = Field(300.0, gt=0, description="a reference still path tracing after this is "
                                        "stopped (its process is restarted)")
    reference_cache: Path = Field(CACHE_DIR, description="folder of the reference's disk cache")
    reference_cache_bytes: int = Field(1 << 30, ge=0, description="size bound of the reference cache; the least "
                                       "recently used images are removed beyond it")
    # Scene files, checked in the render process before and while they are parsed.
    max_scene_bytes: int = Field(_LIMITS.max_bytes, ge=1, description="largest scene file")
    max_scene_triangles: int = Field(_LIMITS.max_triangles, ge=1, description="most triangles a scene file may "
                                     "declare (OBJ faces after triangulation, glTF indices / 3)")
    max_scene_vertices: int = Field(_LIMITS.max_vertices, ge=1, description="most vertices a scene file may declare")
    max_texture_side: int = Field(_LIMITS.max_texture_side, ge=1, description="largest side of a scene's texture")
    scene_load_deadline_s: float = Field(_LIMITS.load_s, gt=0, description="a scene still loading after this is "
                                         "refused (remembered until its file changes)")

    @field_validator("allowed_hosts")
    @classmethod
    def _host_names(cls, hosts: list[str] | None) -> list[str] | None:
        # A Host header is matched without its port: "localhost:8000" would refuse every request.
        for host in hosts or []:
            if ":" in host.strip("[]") and not host.startswith("["):
                raise ValueError(f"{host!r}: a host name without its port (e.g. \"{host.split(':')[0]}\")")
            if "/" in host:
                raise ValueError(f"{host!r}: a host name, not a URL (e.g. \"demo.example\")")
        return hosts

    @field_validator("allowed_origins")
    @classmethod
    def _origins(cls, origins: list[str]) -> list[str]:
        # An Origin header is scheme://host[:port]: "demo.example" would match no page.
        for origin in origins:
            if origin != "*" and not origin.startswith(("http://", "https://")):
                raise ValueError(f"{origin!r}: an origin is scheme://host[:port], e.g. \"https://{origin}\"")
        return origins

    @property
    def trusted_hosts(self) -> list[str]:
        """The Host names the server answers to."""
        if self.allowed_hosts is not None:
            return self.allowed_hosts
        return default_hosts(self.host)

    @property
    def replica(self) -> str:
        return self.replica_name or f"{socket.gethostname()}:{self.port}"

    @property
    def scene_limits(self) -> SceneLimits:
        return SceneLimits(self.max_scene_bytes, self.max_scene_triangles, self.max_scene_vertices,
                           self.max_texture_side, self.scene_load_deadline_s)
