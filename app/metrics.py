"""Image error metrics against a reference."""

from __future__ import annotations

import numpy as np

REL_MSE_EPSILON = 0.01  # keeps black reference pixels from dominating relMSE
# rel_mse_trimmed leaves out this share of the pixels, those of the largest error: at
# 256x256 the helmet's lighting relMSE after 5 a-trous steps is 83% one pixel of 25k, a
# firefly on a dark groove that no 16 frames average out (docs/denoiser.md, stop 23).
REL_MSE_TRIM = 1e-4


def rel_mse(x: np.ndarray, reference: np.ndarray, epsilon: float = REL_MSE_EPSILON) -> float:
    """Relative MSE, mean((x - ref)^2 / (ref^2 + epsilon)) over all values."""
    return float(np.mean((x - reference) ** 2 / (reference ** 2 + epsilon)))


def rel_mse_trimmed(x: np.ndarray, reference: np.ndarray, trim: float = REL_MSE_TRIM,
                    epsilon: float = REL_MSE_EPSILON) -> float:
    """rel_mse over the pixels (the first axes; the last is the channels) but the largest
    ceil(trim x pixels) per-pixel errors, each pixel's error its channels' mean; trim 0
    leaves none out (rel_mse, as long as every pixel has the same channels)."""
    per_pixel = ((x - reference) ** 2 / (reference ** 2 + epsilon)).reshape(
        -1, x.shape[-1]).mean(axis=-1)
    drop = min(int(np.ceil(trim * per_pixel.size)), per_pixel.size - 1)
    if drop > 0:
        per_pixel = np.partition(per_pixel, per_pixel.size - drop - 1)[:per_pixel.size - drop]
    return float(per_pixel.mean())


def psnr(x: np.ndarray, reference: np.ndarray) -> float:
    """PSNR in dB with the reference's peak as the signal range."""
    mse = float(np.mean((x - reference) ** 2))
    peak = float(np.max(reference))
    return float("inf") if mse == 0 else 10.0 * np.log10(peak * peak / mse)
