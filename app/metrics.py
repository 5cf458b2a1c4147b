"""Image error metrics against a reference."""

from __future__ import annotations

import numpy as np

REL_MSE_EPSILON = 0.01  # keeps black reference pixels from dominating relMSE


def rel_mse(x: np.ndarray, reference: np.ndarray, epsilon: float = REL_MSE_EPSILON) -> float:
    """Relative MSE, mean((x - ref)^2 / (ref^2 + epsilon)) over all values."""
    return float(np.mean((x - reference) ** 2 / (reference ** 2 + epsilon)))


def psnr(x: np.ndarray, reference: np.ndarray) -> float:
    """PSNR in dB with the reference's peak as the signal range."""
    mse = float(np.mean((x - reference) ** 2))
    peak = float(np.max(reference))
    return float("inf") if mse == 0 else 10.0 * np.log10(peak * peak / mse)
