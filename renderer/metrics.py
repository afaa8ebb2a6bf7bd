"""Error metrics against a reference image, in one place: relative RMSE at full resolution and after a
k x k box filter, the mean ratio, HDR-FLIP, per component, and a false-colour error view with its scale.

Relative RMSE is sqrt(mean((a - r)^2)) / mean(r) over all pixels and channels: a scale-free number
that the issue's targets and the convergence benchmark use. The box filter (sum over k x k blocks)
measures the error of the image as seen a little blurred: it forgives per-pixel noise and aliasing
that a viewer averages away, and keeps the low-frequency bias. HDR-FLIP (Andersson et al. 2020, 2021;
NVIDIA's ``flip-evaluator``) is the field's perceptual measure for linear radiance: per pixel in [0, 1]
the difference a viewer would notice when flipping between the two images, over the exposures a
tone-mapped display would show; its mean is reported and its map is an error view.
"""

from __future__ import annotations

import numpy as np

ERROR_VIEW_SCALE = 0.25  # relative error at which the false-colour view saturates


def box_filter(image: np.ndarray, k: int) -> np.ndarray:
    """(H, W, C) -> (H // k, W // k, C): the mean of each k x k block (a partial edge block is cut)."""
    height, width = image.shape[0] // k * k, image.shape[1] // k * k
    blocks = image[:height, :width].astype(np.float64).reshape(height // k, k, width // k, k, -1)
    return blocks.mean(axis=(1, 3))


def relative_rmse(image: np.ndarray, reference: np.ndarray, box: int = 1) -> float:
    a, r = image.astype(np.float64), reference.astype(np.float64)
    if box > 1:
        a, r = box_filter(a, box), box_filter(r, box)
    scale = float(np.mean(r))
    return float(np.sqrt(np.mean((a - r) ** 2)) / scale) if scale > 0 else float("inf")


def mean_ratio(image: np.ndarray, reference: np.ndarray) -> float:
    """mean(image) / mean(reference): 1 for an unbiased estimate, whatever its noise."""
    scale = float(np.mean(reference, dtype=np.float64))
    return float(np.mean(image, dtype=np.float64)) / scale if scale > 0 else float("inf")


def flip_error(image: np.ndarray, reference: np.ndarray, magma: bool = False) -> tuple[float, np.ndarray]:
    """HDR-FLIP of linear radiance: the mean, in [0, 1], and the per-pixel map, (H, W) float32 in
    [0, 1] (with `magma`: (H, W, 3) float32, FLIP's magma colour scale). Negative values (a difference
    of components can have them) count as 0."""
    import flip_evaluator

    def prepared(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.clip(np.nan_to_num(a.astype(np.float32), nan=0.0), 0.0, None))

    error_map, mean, _ = flip_evaluator.evaluate(prepared(reference), prepared(image), "HDR", applyMagma=magma)
    error_map = np.asarray(error_map, dtype=np.float32)
    return float(mean), error_map if magma else error_map[..., 0]


def flip_view(image: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """The HDR-FLIP map as an error view, (H, W, 3) uint8 in FLIP's magma scale (black: no visible
    difference, light yellow: the largest)."""
    return (np.clip(flip_error(image, reference, magma=True)[1], 0.0, 1.0) * 255).round().astype(np.uint8)


def compare(image: np.ndarray, reference: np.ndarray, with_flip: bool = False) -> dict[str, float]:
    """The metrics of one image against its reference (both (H, W, 3) linear radiance); HDR-FLIP's mean
    too with `with_flip` (it costs about a second at 512x512 on a CPU, so per-frame overlays leave it out)."""
    metrics = {"rel_rmse": relative_rmse(image, reference), "rel_rmse4": relative_rmse(image, reference, 4),
               "mean_ratio": mean_ratio(image, reference)}
    if with_flip:
        metrics["flip"] = flip_error(image, reference)[0]
    return metrics


def compare_components(images: dict[str, np.ndarray], references: dict[str, np.ndarray]) -> dict[str, dict]:
    """Metrics per component present in both (``final``, ``direct``, ``indirect``)."""
    return {name: compare(images[name], references[name]) for name in images if name in references}


def error_view(image: np.ndarray, reference: np.ndarray, scale: float = ERROR_VIEW_SCALE) -> np.ndarray:
    """False colour of the signed relative error per pixel, (H, W, 3) uint8: blue where the image is
    darker than the reference, red where brighter, white at +-`scale` of the reference's mean or more."""
    luminance = np.array([0.2126, 0.7152, 0.0722])
    a, r = image.astype(np.float64) @ luminance, reference.astype(np.float64) @ luminance
    signed = np.clip((a - r) / max(float(r.mean()), 1e-12) / scale, -1.0, 1.0)
    strength = np.abs(signed)
    out = np.zeros((*signed.shape, 3))
    out[..., 0] = np.where(signed > 0, 1.0, 1.0 - strength)
    out[..., 2] = np.where(signed < 0, 1.0, 1.0 - strength)
    out[..., 1] = 1.0 - strength
    return (out * 255).round().astype(np.uint8)
