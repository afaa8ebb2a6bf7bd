"""What changes from one accumulated sample to the next: the pixel jitter, the rotation of the VPL
pattern and the ISM point subsets. Sample 0 is the unjittered, unrotated frame of a 1-sample render.

The jitter of sample s >= 1 is the Halton (2, 3) point s minus one half: uniform over the pixel's box
(the box filter of a path-traced reference), well spread for any prefix of the sequence. The VPL
pattern of sample s is the base pattern's per-VPL number u rotated by s * (golden ratio - 1) mod 1
(an additive recurrence), so the union of the samples' VPLs stays stratified inside every stratum.
"""

from __future__ import annotations

GOLDEN_FRACTION = 0.6180339887498949


def radical_inverse(index: int, base: int) -> float:
    """The van der Corput radical inverse of `index` in `base`, in [0, 1)."""
    result, scale = 0.0, 1.0 / base
    while index > 0:
        index, digit = divmod(index, base)
        result += digit * scale
        scale /= base
    return result


def pixel_jitter(sample: int) -> tuple[float, float]:
    """Sub-pixel offset (x, y) in pixels, each in [-0.5, 0.5)."""
    if sample == 0:
        return (0.0, 0.0)
    return (radical_inverse(sample, 2) - 0.5, radical_inverse(sample, 3) - 0.5)


def vpl_rotation(sample: int) -> float:
    return (sample * GOLDEN_FRACTION) % 1.0


def splat_seed(seed: int, sample: int) -> int:
    """The seed of each ISM's point subset for a sample (sample 0: the request's seed)."""
    if sample == 0:
        return seed
    return (seed * 0x9E3779B1 + sample * 0x85EBCA77) & 0x7FFFFFFF
