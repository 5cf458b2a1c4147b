"""app/metrics.py against direct numpy sums."""

from __future__ import annotations

import numpy as np
import pytest

from app.metrics import REL_MSE_EPSILON, rel_mse, rel_mse_trimmed


def _per_pixel(x: np.ndarray, reference: np.ndarray) -> np.ndarray:
    return ((x - reference) ** 2 / (reference ** 2 + REL_MSE_EPSILON)).mean(axis=-1)


def test_trimmed_rel_mse_without_trim_is_rel_mse() -> None:
    rng = np.random.default_rng(1)
    reference = rng.uniform(0.0, 2.0, (9, 7, 3))
    x = reference + rng.normal(0.0, 0.1, reference.shape)
    assert rel_mse_trimmed(x, reference, trim=0.0) == pytest.approx(rel_mse(x, reference))


def test_trimmed_rel_mse_leaves_out_the_largest_pixel_errors() -> None:
    """One firefly on a dark pixel outweighs 10,000 others in relMSE; trimmed, the mean of
    the others is left (ceil(1e-4 x 10,001) = 2 pixels out: the firefly and the next)."""
    rng = np.random.default_rng(2)
    reference = rng.uniform(0.5, 1.0, (10_001, 3))
    x = reference * rng.uniform(0.9, 1.1, reference.shape)
    reference[17], x[17] = 0.05, 9.0
    errors = np.sort(_per_pixel(x, reference))
    assert rel_mse(x, reference) > 10 * errors[:-1].mean()
    assert rel_mse_trimmed(x, reference, trim=1e-4) == pytest.approx(errors[:-2].mean())


def test_trimmed_rel_mse_keeps_at_least_one_pixel() -> None:
    reference, x = np.full((1, 3), 0.5), np.full((1, 3), 1.0)
    assert rel_mse_trimmed(x, reference, trim=0.5) == pytest.approx(rel_mse(x, reference))
