"""Properties of the hemisphere_ring projection (ALGORITHM.md section 4b), each checked on the
real shader (shaders/tests/t_hard_cases.comp, through the storage format) against the numpy
mirror and the closed form:

(a) on N = Ng its luma is exactly max(v.Ng, 0) for any T of samples in Ng's hemisphere;
(b) a uniform sky of radiance L over Ng's hemisphere gives pi*L*(1 + Ng.N)/2;
(c) a single direction d gives I*max(N.d, 0);
(d) it is continuous in N and in T, and never negative;
(e) it is scale-free: exposures from 1e-3 to 1e3 give the same image within fp16 rounding.
"""

from __future__ import annotations

import numpy as np
import pytest

from app import tmath
from tests.kernels import run_hard_cases

NAME = "hemisphere_ring"


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _frame(n: int, rng: np.random.Generator) -> np.ndarray:
    return _unit(rng.normal(size=(n, 3)))


def _in_hemisphere(Ng: np.ndarray, rng: np.random.Generator, cos_min: float = 0.0
                   ) -> np.ndarray:
    """One random unit vector per row of Ng, with cos(angle to Ng) >= cos_min."""
    while True:
        d = _frame(len(Ng), rng)
        d = np.where(np.sum(d * Ng, 1, keepdims=True) < 0, -d, d)
        if (np.sum(d * Ng, 1) >= cos_min).all():
            return d
        bad = np.sum(d * Ng, 1) < cos_min
        d[bad] = _unit(d[bad] + 2 * Ng[bad])
        if (np.sum(d * Ng, 1) >= cos_min).all():
            return d


def _sampled_T(Ng: np.ndarray, samples: int, rng: np.random.Generator) -> tmath.T:
    """T summed from `samples` coloured samples per row, all in Ng's hemisphere, some of them
    grazing (so that light from opposite sides of the horizon cancels in v)."""
    total = tmath.init_T((len(Ng),))
    for _ in range(samples):
        d = _in_hemisphere(Ng, rng)
        rgb = rng.uniform(0.0, 2.0, (len(Ng), 3)) * rng.uniform(0.0, 1.0, (len(Ng), 1)) ** 3
        total = tmath.accumulate_T(total, tmath.irradiance_to_T(rgb, d), 1.0)
    return total


def _luma(rgb: np.ndarray) -> np.ndarray:
    return rgb @ tmath.LUMA


def _project(ctx, programs, L: tmath.T, N: np.ndarray, Ng: np.ndarray, fp32: bool = True
             ) -> np.ndarray:
    result = run_hard_cases(ctx, programs, a_v_I=L.v_I, a_CoCg=L.CoCg, N=N, Ng=Ng, fp32=fp32)
    return result.projections[NAME]


@pytest.mark.parametrize("samples", [1, 2, 3, 8, 64])
def test_on_the_geometric_normal_it_is_the_rgb_value(ctx, programs, samples: int) -> None:
    """(a), including the T the old hemisphere split gets wrong: light from above and below a
    wall (a ceiling light and the floor's bounce) cancels in v and moves u under the surface."""
    rng = np.random.default_rng(samples)
    Ng = _frame(512, rng)
    L = _sampled_T(Ng, samples, rng)
    projected = _project(ctx, programs, L, Ng, Ng)
    exact = np.maximum(np.sum(L.v_I[:, :3] * Ng, 1), 0.0)
    np.testing.assert_allclose(_luma(projected), exact, rtol=2e-5, atol=1e-6)
    np.testing.assert_allclose(projected, tmath.project_irradiance(L, Ng, Ng, NAME),
                               rtol=2e-5, atol=1e-6)
    if samples > 1:  # the case the hemisphere projection misses is among these
        hemisphere = _luma(tmath.project_irradiance(L, Ng, Ng, "hemisphere"))
        assert np.abs(hemisphere - exact).max() > 1e-3 * exact.max()


def test_uniform_sky_is_exact_on_any_shading_normal(ctx, programs) -> None:
    """(b): T of a uniform sky of radiance L is v = pi*L*Ng, Y = 2*pi*L (grey)."""
    rng = np.random.default_rng(11)
    Ng = _frame(256, rng)
    N = _in_hemisphere(Ng, rng)
    L = rng.uniform(0.01, 100.0, 256)
    sky = tmath.T(np.concatenate([np.pi * L[:, None] * Ng, 2 * np.pi * L[:, None]], 1),
                  np.zeros((256, 2)))
    exact = np.pi * L * (1 + np.sum(N * Ng, 1)) / 2
    projected = _project(ctx, programs, sky, N, Ng)
    np.testing.assert_allclose(projected, np.repeat(exact[:, None], 3, 1), rtol=1e-5)


def test_one_direction_is_exact(ctx, programs) -> None:
    """(c) for any N, Ng the direction's hemisphere included."""
    rng = np.random.default_rng(12)
    Ng = _frame(256, rng)
    d = _in_hemisphere(Ng, rng)
    N = _frame(256, rng)
    intensity = rng.uniform(0.01, 100.0, 256)
    single = tmath.T(np.concatenate([d * intensity[:, None], intensity[:, None]], 1),
                     np.zeros((256, 2)))
    exact = intensity * np.maximum(np.sum(N * d, 1), 0.0)
    projected = _project(ctx, programs, single, N, Ng)
    np.testing.assert_allclose(projected, np.repeat(exact[:, None], 3, 1), rtol=1e-5,
                               atol=1e-5 * intensity.max())


def test_continuous_in_the_normal_and_never_negative(ctx, programs) -> None:
    """(d): N swept in small steps around a circle through Ng and below the horizon; each
    step's change is bounded by the step times Y (the irradiance is Y-Lipschitz in N)."""
    rng = np.random.default_rng(13)
    Ng = np.array([[0.0, 0.0, 1.0]])
    steps = 2000
    angle = np.linspace(0.0, 2 * np.pi, steps)
    for _ in range(8):
        L = _sampled_T(Ng, 4, rng)
        axis = _unit(np.cross(_frame(1, rng), Ng))[0]
        N = np.cos(angle)[:, None] * Ng + np.sin(angle)[:, None] * axis
        rows = tmath.T(np.repeat(L.v_I, steps, 0), np.repeat(L.CoCg, steps, 0))
        luma = _luma(_project(ctx, programs, rows, N, np.repeat(Ng, steps, 0)))
        assert (luma >= 0).all()
        jump = np.abs(np.diff(luma)).max()
        assert jump <= L.v_I[0, 3] * (angle[1] - angle[0]) * 1.01 + 1e-6


def test_continuous_where_the_direction_reaches_the_horizon(ctx, programs) -> None:
    """(d) in T: a sample from 0.3 rad above the horizon plus a grazing one from the other
    side, its weight w rising in small steps, moves the split's u from above the surface
    to under it (the ring case); the projection on a tilted N changes by at most a few
    times the step in T there, with no jump where the two models meet."""
    Ng = np.array([0.0, 0.0, 1.0])
    N = _unit(np.array([0.6, 0.2, 0.8]))
    w = np.linspace(0.0, 1.0, 3000)
    up = np.repeat([[np.cos(0.3), 0.0, np.sin(0.3)]], len(w), 0)
    down = np.repeat(_unit(np.array([[-1.0, 0.0, 0.02]])), len(w), 0)
    white = np.ones((len(w), 3))
    L = tmath.accumulate_T(tmath.irradiance_to_T(white, up),
                           tmath.irradiance_to_T(white, down), w)
    luma = _luma(_project(ctx, programs, L, np.repeat(N[None], len(w), 0),
                          np.repeat(Ng[None], len(w), 0)))
    a_u, _ = tmath.hemisphere_split(L.v_I[:, :3], L.v_I[:, 3], Ng)
    assert a_u[:, 2].min() < 0 < a_u[:, 2].max()  # the sweep crosses into the ring case
    assert np.abs(np.diff(luma)).max() <= 3.0 * (w[1] - w[0])


@pytest.mark.parametrize("exposure", [1e-3, 1e-1, 10.0, 1e3])
def test_scale_free_through_fp16_storage(ctx, programs, exposure: float) -> None:
    """(e): T pre-exposed by `exposure` and stored as rgba16f, projected, divided by the
    exposure: the same as at exposure 1 within fp16 rounding (2^-11 relative per value)."""
    rng = np.random.default_rng(14)
    Ng = _frame(256, rng)
    N = _unit(Ng + 0.7 * _frame(256, rng))
    L = _sampled_T(Ng, 4, rng)

    def stored_projection(scale: float) -> np.ndarray:
        stored = tmath.storable_T(tmath.scale_T(L, scale), fp32=False)
        return _project(ctx, programs, stored, N, Ng, fp32=False) / scale

    reference = stored_projection(1.0)
    scale = np.abs(reference).max()
    np.testing.assert_allclose(stored_projection(exposure), reference, rtol=1e-2,
                               atol=2e-3 * scale)
