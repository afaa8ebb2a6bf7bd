"""The display encoding of linear values on the CPU, the same as present.frag's: exposure and a tone
map for radiance views, then sRGB. Used for accumulated images, whose mean is formed on the CPU."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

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


def radiance_display(linear: np.ndarray, request: Any) -> np.ndarray:
    """A radiance image as `request` shows it (its display fields), on the CPU: the one call of the CLI,
    sweeps, REST and the stream's references. The GPU's present pass and MeanPresenter take the same
    fields as uniforms (renderer/passes/present.py), so a new display field goes there too."""
    return to_display(linear, True, request.exposure, request.tone_map)


HINT_VIEWS = ("final", "direct")  # the views a black frame means "nothing lit" in
UNLIT_LEVEL = 8  # of 255: a displayed pixel this bright or brighter is lit
UNLIT_FRACTION = 0.01  # a frame with no more lit pixels than this is unlit


def _lit_fraction(display: np.ndarray) -> float:
    """The fraction of pixels with a channel at UNLIT_LEVEL or above. It runs on every stream frame: a
    lit frame has far more lit channels than 3x the limit's pixels (a pixel has three), which settles it
    at the cost of one comparison; max over the channel axis took 7 ms at 512x512."""
    pixels = display.shape[0] * display.shape[1]
    lit = display >= UNLIT_LEVEL
    if np.count_nonzero(lit) > 3 * UNLIT_FRACTION * pixels:  # at least a third of them are distinct pixels
        return float(np.count_nonzero(lit)) / (3 * pixels)  # a lower bound, over the limit already
    return float(np.count_nonzero(lit[..., 0] | lit[..., 1] | lit[..., 2])) / pixels


def unlit_hint(view: str, display: np.ndarray, light_types: Sequence[str], exposure: float = 0.0) -> str | None:
    """What to tell a user whose radiance view came out black, else None: a sun above a closed scene
    (CornellBox-Original) lights only its outside, which a camera inside never sees, and a black frame
    looks like a failure unless something says why. Black is at most 1% of the pixels lit: that box's
    frame has light along two seams (33 of 128x128 pixels). A frame whose pixels are mostly above zero
    but under the lit level is lit and too dim (a faint light, a low exposure): the exposure shows it."""
    if view not in HINT_VIEWS or _lit_fraction(display) > UNLIT_FRACTION:
        return None
    glimmer = float(np.count_nonzero(display.max(axis=2) > 0)) / (display.shape[0] * display.shape[1])
    if exposure < 0.0 or glimmer > 10 * UNLIT_FRACTION:  # lit, but too dark to see: not "nothing lit"
        return (f"The frame is too dark to see at this exposure ({exposure:g} EV; {glimmer:.0%} of its pixels "
                "hold some light): raise the exposure or the lights' intensity.")
    if "directional" in light_types:
        return ("Almost nothing in view is lit: a sun lights what is open to the sky, and this view sees little "
                "or none of it (over a closed scene its light falls on the outside). Try a spot or point light "
                "inside.")
    return ("Almost nothing in view is lit: no light reaches what the camera sees, or the scene is small in the "
            "frame (far away, a wide field of view). Check the lights' position, aim and intensity, and the camera.")
