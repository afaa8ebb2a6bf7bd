"""Image encodings of a render result (run on the worker thread, off the event loop)."""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

MEDIA_TYPES = {"png": "image/png", "jpeg": "image/jpeg", "npy": "application/x-npy"}


def encode_png(display: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(display).save(buffer, format="PNG", compress_level=1)
    return buffer.getvalue()


def encode_jpeg(display: np.ndarray, quality: int) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(display).save(buffer, format="JPEG", quality=quality)
    return buffer.getvalue()


def encode_npy(linear: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, linear.astype(np.float32))
    return buffer.getvalue()


def encode(result, fmt: str, quality: int = 90) -> bytes:  # type: ignore[no-untyped-def]
    if fmt == "npy":
        return encode_npy(result.linear)
    if fmt == "jpeg":
        return encode_jpeg(result.display, quality)
    return encode_png(result.display)
