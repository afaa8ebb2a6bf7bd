"""Error metrics against a reference image, in one place: relative RMSE at full resolution and after a
k x k box filter, the mean ratio, HDR-FLIP, per component, and a false-colour error view with its scale.

Relative RMSE is sqrt(mean((a - r)^2)) / mean(r) over all pixels and channels: a scale-free number
that the issue's targets and the convergence benchmark use. The box filter (sum over k x k blocks)
measures the error of the image as seen a little blurred: it forgives per-pixel noise and aliasing
that a viewer averages away, and keeps the low-frequency bias. HDR-FLIP (Andersson et al. 2020, 2021;
NVIDIA's ``flip-evaluator``) is the field's perceptual measure for linear radiance: per pixel in [0, 1]
the difference a viewer would notice when flipping between the two images, over the exposures a
tone-mapped display would show; its mean is reported and its map is an error view.

flip-evaluator holds the interpreter lock for its whole run (about 0.5 s at 512x512 on two CPU cores),
so a server computes it in a process of its own: ``python -m renderer.metrics`` (:func:`main`).
"""

from __future__ import annotations

import io
import math
import sys
from typing import Any, BinaryIO

import numpy as np

ERROR_VIEW_SCALE = 0.25  # relative error at which the false-colour view saturates
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])  # linear sRGB / Rec. 709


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
    [0, 1] (with `magma`: (H, W, 3) float32, FLIP's magma colour scale). Negative and non-finite values
    (a difference of components can have negative ones) count as 0.

    HDR-FLIP takes its exposures from the reference, so it is the same for both images scaled alike:
    they are scaled to the reference's brightest pixel first, since flip-evaluator ends the process
    (``exit``) on a reference too dark for its exposure range. A black reference has none: the image's
    own range is used (0 where both are black)."""
    import flip_evaluator

    def prepared(a: np.ndarray, scale: float) -> np.ndarray:
        a = np.nan_to_num(a.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0).clip(0.0, None)
        return np.ascontiguousarray(a / scale, dtype=np.float32)

    def brightest(a: np.ndarray) -> float:
        return float((prepared(a, 1.0).astype(np.float64) @ LUMINANCE).max())

    shape = reference.shape[:2] + ((3,) if magma else ())
    scale, parameters = brightest(reference), {}
    if not scale > 0:
        scale = brightest(image)
        if not scale > 0:
            return 0.0, np.zeros(shape, np.float32)
        own = prepared(image, scale)
        used = flip_evaluator.evaluate(own, own, "HDR", applyMagma=False, computeMeanError=False)[2]
        parameters = {key: used[key] for key in ("startExposure", "stopExposure", "numExposures")}
    error_map, mean, _ = flip_evaluator.evaluate(prepared(reference, scale), prepared(image, scale), "HDR",
                                                 applyMagma=magma, parameters=parameters)
    error_map = np.nan_to_num(np.asarray(error_map, dtype=np.float32), nan=0.0).clip(0.0, 1.0)
    error_map = error_map if magma else error_map[..., 0]
    return (float(mean) if np.isfinite(mean) else float(error_map.mean())), error_map.reshape(shape)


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


def finite_metric(value: float, digits: int | None = None) -> float | None:
    """A metric as a user gets it (JSON, tables): None where it has no finite value (two black images:
    0 / 0), never Infinity or NaN, which JSON has no word for; rounded to `digits` if given."""
    if not math.isfinite(value):
        return None
    return float(value) if digits is None else round(float(value), digits)


def finite_metrics(metrics: dict[str, float], digits: int | None = None) -> dict[str, float | None]:
    """:func:`finite_metric` of each."""
    return {name: finite_metric(value, digits) for name, value in metrics.items()}


def error_view(image: np.ndarray, reference: np.ndarray, scale: float = ERROR_VIEW_SCALE) -> np.ndarray:
    """False colour of the signed relative error per pixel, (H, W, 3) uint8: blue where the image is
    darker than the reference, red where brighter, white at +-`scale` of the reference's mean or more."""
    a, r = image.astype(np.float64) @ LUMINANCE, reference.astype(np.float64) @ LUMINANCE
    signed = np.clip((a - r) / max(float(r.mean()), 1e-12) / scale, -1.0, 1.0)
    strength = np.abs(signed)
    out = np.zeros((*signed.shape, 3))
    out[..., 0] = np.where(signed > 0, 1.0, 1.0 - strength)
    out[..., 2] = np.where(signed < 0, 1.0, 1.0 - strength)
    out[..., 1] = 1.0 - strength
    return (out * 255).round().astype(np.uint8)


def main(source: BinaryIO | None = None, sink: BinaryIO | None = None) -> None:
    """``python -m renderer.metrics [--maps]``: HDR-FLIP of image pairs in a process of its own. Reads an
    .npz of ``image.<name>`` and ``reference.<name>`` arrays from stdin and writes an .npz of each pair's
    mean as ``flip.<name>`` (a float64 scalar) and, with ``--maps``, its :func:`flip_view` as
    ``map.<name>`` (uint8) to stdout."""
    if "--help" in sys.argv[1:] or "-h" in sys.argv[1:] or (source is None and sys.stdin.isatty()):
        print("python -m renderer.metrics is the server's HDR-FLIP child process (an .npz on stdin, one on "
              "stdout). To compare two images: python -m renderer compare IMAGE.npy REFERENCE.npy", file=sys.stderr)
        raise SystemExit(2)
    maps = "--maps" in sys.argv[1:]
    with np.load(io.BytesIO((source or sys.stdin.buffer).read()), allow_pickle=False) as data:
        pairs = {key.partition(".")[2]: (data[key], data["reference." + key.partition(".")[2]])
                 for key in data.files if key.startswith("image.")}
    out: dict[str, Any] = {}
    for name, (image, reference) in pairs.items():
        mean, error_map = flip_error(image, reference, magma=maps)
        out["flip." + name] = np.float64(mean)
        if maps:
            out["map." + name] = (error_map * 255).round().astype(np.uint8)
    buffer = io.BytesIO()
    np.savez(buffer, **out)
    (sink or sys.stdout.buffer).write(buffer.getvalue())


if __name__ == "__main__":
    main()
