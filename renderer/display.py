"""The display encoding of linear values on the CPU, the same as present.frag's: exposure and a tone
map for radiance views, then sRGB. Used for accumulated images, whose mean is formed on the CPU."""

from __future__ import annotations

import numpy as np


def tone_map(values: np.ndarray, name: str) -> np.ndarray:
    if name == "reinhard":
        return values / (1.0 + values)
    if name == "aces":  # Narkowicz 2015 fit, as in present.frag
        return np.clip(values * (2.51 * values + 0.03) / (values * (2.43 * values + 0.59) + 0.14), 0.0, 1.0)
    return values


def encode_srgb(values: np.ndarray) -> np.ndarray:
    c = np.clip(values, 0.0, 1.0)
    return np.where(c < 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)


def to_display(linear: np.ndarray, radiance: bool, exposure: float, tone: str) -> np.ndarray:
    """(H, W, 3) linear float -> (H, W, 3) uint8 sRGB."""
    values = tone_map(linear * 2.0**exposure, tone) if radiance else linear
    return np.round(encode_srgb(values.astype(np.float32)) * 255.0).astype(np.uint8)
