"""The sh encoding's irradiance from its L1 coefficients (ALGORITHM.md section 4d): both
reconstructions on the real shader (shaders/tests/t_hard_cases.comp) against the numpy
mirror (app/tmath.py project_SH_irradiance), and the properties the nonlinear one is chosen
for: exact for one direction, the same mean over the sphere as the linear one, the linear
one to first order in |v|/Y, never negative."""

from __future__ import annotations

import numpy as np
import pytest

from app import tmath
from app.shared import SH_IRRADIANCES
from tests.kernels import run_hard_cases


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _sphere(n: int) -> np.ndarray:
    """n Fibonacci points: an even cover of the sphere for its means."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = np.pi * (1.0 + 5.0 ** 0.5) * i
    s = np.sqrt(1.0 - z * z)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], -1)


def _random_T(n: int, rng: np.random.Generator) -> tmath.T:
    """Sums of 1-8 coloured samples in random directions: |v| <= Y, any r in [0, 1]."""
    total = tmath.init_T((n,))
    count = rng.integers(1, 9, n)
    for k in range(8):
        rgb = rng.uniform(0.0, 2.0, (n, 3)) * (k < count)[:, None]
        total = tmath.accumulate_T(total, tmath.irradiance_to_T(rgb, _unit(
            rng.normal(size=(n, 3)))), 1.0)
    return total


def test_shader_matches_numpy(ctx, programs) -> None:
    rng = np.random.default_rng(4)
    L = _random_T(2048, rng)
    L = tmath.T(L.v_I.astype(np.float32).astype(np.float64),
                L.CoCg.astype(np.float32).astype(np.float64))  # as the kernel reads them
    N = _unit(rng.normal(size=(2048, 3))).astype(np.float32).astype(np.float64)
    result = run_hard_cases(ctx, programs, a_v_I=L.v_I, a_CoCg=L.CoCg, N=N, Ng=N)
    for name in SH_IRRADIANCES:
        np.testing.assert_allclose(result.projections[f"sh_{name}"],
                                   tmath.project_SH_irradiance(L, N, name),
                                   rtol=1e-4, atol=1e-6, err_msg=name)


def test_one_direction_is_exact_facing_it() -> None:
    """A single direction d (|v| = Y): E(N) = Y ((1 + d.N) / 2)^3, Y itself at N = d, where
    the linear reconstruction gives 3/4 of it."""
    d = _unit(np.array([0.3, -0.5, 0.8]))
    L = tmath.irradiance_to_T(np.array([[1.0, 1.0, 1.0]]), d[None])
    N = _sphere(4096)
    Y = L.v_I[0, 3]
    luma = tmath.project_SH_irradiance(tmath.T(np.repeat(L.v_I, len(N), 0),
                                               np.repeat(L.CoCg, len(N), 0)), N,
                                       "nonlinear") @ tmath.LUMA
    np.testing.assert_allclose(luma, Y * ((1.0 + N @ d) / 2.0) ** 3, rtol=1e-9, atol=1e-12)
    facing = tmath.T(L.v_I, L.CoCg)
    assert tmath.project_SH_irradiance(facing, d, "nonlinear") @ tmath.LUMA \
        == pytest.approx(Y, rel=1e-9)
    assert tmath.project_SH_irradiance(facing, d, "linear") @ tmath.LUMA \
        == pytest.approx(0.75 * Y, rel=1e-9)


@pytest.mark.parametrize("r", [0.0, 1e-3, 0.3, 0.7, 0.99, 1.0])
def test_mean_over_the_sphere_and_first_order(r: float) -> None:
    """For every share r = |v|/Y of the L1 band: the mean over all normals is Y/4 (the DC
    term's, as for the linear one), the value is never negative, and it differs from the
    linear one by O(r^2) Y."""
    N = _sphere(200_000)
    u = _unit(np.array([0.2, 0.9, -0.4]))
    Y = 3.0
    v_I = np.broadcast_to(np.concatenate([r * Y * u, [Y]]), (len(N), 4))
    L = tmath.T(v_I, np.zeros((len(N), 2)))
    nonlinear = tmath.project_SH_irradiance(L, N, "nonlinear") @ tmath.LUMA
    linear = tmath.project_SH_irradiance(L, N, "linear") @ tmath.LUMA
    assert nonlinear.min() >= 0.0
    assert nonlinear.mean() == pytest.approx(Y / 4.0, rel=1e-4)
    assert np.abs(nonlinear - linear).max() <= 2.0 * r * r * Y + 1e-12
