"""What changes from one accumulated sample to the next: the pixel jitter, the rotation of the VPL
pattern and the ISM point subsets. Sample 0 is the unjittered, unrotated frame of a 1-sample render.

The jitter of sample s is point s of the Sobol (0, 2)-sequence (van der Corput in base 2, and Sobol's
second dimension), shifted by one half on the torus and centred: uniform over the pixel's box (the box
filter of a path-traced reference), sample 0 at the pixel centre, and every first 2^m samples one per
cell of any 2^a x 2^b grid with a + b = m (16 samples: one in each cell of a 4 x 4 grid). That
stratification is what makes edges converge fast; Halton (2, 3) needed 64 samples for the error
these reach at 16. The VPL
pattern of sample s is the base pattern's per-VPL number u rotated by s * (golden ratio - 1) mod 1
(an additive recurrence), so the union of the samples' VPLs stays stratified inside every stratum.
"""

from __future__ import annotations

VIEW_CANDIDATES = 4  # vpl_sampling "view": equal-flux candidates per VPL (renderer/passes/vpl.py) ...
VIEW_PROBES = 32  # ... weighed against a VIEW_PROBES x VIEW_PROBES grid of G-buffer probes

GOLDEN_FRACTION = 0.6180339887498949


def radical_inverse(index: int, base: int) -> float:
    """The van der Corput radical inverse of `index` in `base`, in [0, 1)."""
    result, scale = 0.0, 1.0 / base
    while index > 0:
        index, digit = divmod(index, base)
        result += digit * scale
        scale /= base
    return result


def sobol_second(index: int) -> float:
    """The second dimension of the Sobol sequence (generator: Pascal's triangle mod 2), in [0, 1)."""
    result, direction = 0, 1 << 31
    while index:
        if index & 1:
            result ^= direction
        index >>= 1
        direction ^= direction >> 1
    return result / 2.0**32


def pixel_jitter(sample: int) -> tuple[float, float]:
    """Sub-pixel offset (x, y) in pixels, each in [-0.5, 0.5); (0, 0) for sample 0."""
    x = (radical_inverse(sample, 2) + 0.5) % 1.0 - 0.5
    y = (sobol_second(sample) + 0.5) % 1.0 - 0.5
    return (x, y)


# The full-resolution pixel of each s x s block that a reduced-resolution gather shades, by sample:
# sample 0 takes the block's centre texel (s / 2, s / 2), and s^2 samples visit every pixel once, so
# an accumulating still view leaves no pixel out (the upsampling still blends each sample's neighbours).
def gather_offset(scale: int, sample: int) -> tuple[int, int]:
    """Offset (x, y) within each scale x scale block of the pixel the gather shades for `sample`."""
    if scale == 1:
        return (0, 0)
    index = (sample + scale * (scale // 2) + scale // 2) % (scale * scale)  # sample 0: the centre
    return (index % scale, index // scale)


def vpl_rotation(sample: int) -> float:
    return (sample * GOLDEN_FRACTION) % 1.0


def splat_seed(seed: int, sample: int) -> int:
    """The seed of each ISM's point subset for a sample (sample 0: the request's seed)."""
    if sample == 0:
        return seed
    return (seed * 0x9E3779B1 + sample * 0x85EBCA77) & 0x7FFFFFFF
