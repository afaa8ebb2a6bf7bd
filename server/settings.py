"""Server settings from the environment, prefix ``ISM_`` (e.g. ``ISM_PORT=9000``,
``ISM_SCENE_DIRS='["/data/scenes"]'``)."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from renderer.scenes import SCENES_DIR


def default_scene_dirs() -> list[Path]:
    return [SCENES_DIR] if SCENES_DIR.is_dir() else []


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="ISM_", extra="ignore")

    host: str = Field("127.0.0.1", description="bind address; 127.0.0.1 unless told otherwise")
    port: int = Field(8000, ge=1, le=65535)
    scene_dirs: list[Path] = Field(default_factory=default_scene_dirs, description="folders searched for scenes")
    default_scene: str = "cornell_box"
    max_pixels: int = Field(2048 * 2048, description="largest width * height a request may ask for")
    max_clients: int = Field(16, ge=1, description="WebSocket streams served at once")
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
    timing: str = Field("auto", pattern="^(auto|query|finish)$")
    # Bounds on what one request may cost, so no request can hold the renderer for long.
    render_deadline_s: float = Field(60.0, gt=0, description="a render still running after this is stopped")
    stale_after_ms: float = Field(250.0, ge=0, description="a stream frame running this long is cancelled by "
                                                           "newer controls")
    max_gather: float = Field(2.0e9, gt=0, description="pixel-VPL evaluations per frame (pixels x VPLs / k^2)")
    max_sample_pixels: float = Field(2.0**28, gt=0, description="pixels x samples of one request (2^28: 512x512 "
                                     "at 1024 samples): each sample has a fixed cost beyond the gather")
    max_splats: float = Field(2.0e8, gt=0, description="ISM splats per frame (vpl_count x points_per_ism)")
    max_gpu_bytes: int = Field(2 << 30, gt=0, description="GPU memory one request's slots may take")
    max_reference_paths: float = Field(2.0**26, gt=0, description="pixels x reference_spp of a path-traced "
                                       "reference (2^26: 256x256 at 1024 spp)")
    max_body_bytes: int = Field(1 << 20, ge=1024, description="largest request body; more gets 413")
    allowed_origins: list[str] = Field(default_factory=list, description="Origins allowed to open the stream "
                                       "besides the server's own (e.g. [\"https://demo.example\"]; [\"*\"] for any)")
