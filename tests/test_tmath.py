"""The T library: GLSL equals the numpy mirror, and the document's three properties of T."""

from __future__ import annotations

import numpy as np
import pytest

from app import tmath
from app.gl.shaders import ProgramCache
from tests.kernels import run_t_kernel

T_ONLY = {"sh_irradiance": "linear"}  # (the t encoding ignores it)

N_ITEMS = 512


def _unit(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _inputs(seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    n = N_ITEMS
    return {
        "rgb_a": rng.uniform(0, 20, (n, 3)), "dir_a": _unit(rng, n),
        "rgb_b": rng.uniform(0, 20, (n, 3)), "dir_b": _unit(rng, n),
        "N": _unit(rng, n), "Ng": _unit(rng, n),
        "s": rng.uniform(0, 1, n), "scale": rng.uniform(0.1, 2, n),
    }


def _run_glsl(ctx, programs: ProgramCache, x: dict[str, np.ndarray], fp32: bool):
    n = len(x["s"])
    packed = np.zeros((n, 8, 4), np.float32)
    for slot, key in enumerate(["rgb_a", "dir_a", "rgb_b", "dir_b", "N", "Ng"]):
        packed[:, slot, :3] = x[key]
    packed[:, 6, 0], packed[:, 6, 1] = x["s"], x["scale"]
    return run_t_kernel(ctx, programs, "tests/t_functions.comp", packed, rows=4, outputs=3,
                        fp32=fp32, stages=({"STAGE": 0}, {"STAGE": 1}))


def _numpy_reference(x: dict[str, np.ndarray], storage: type):
    a = tmath.irradiance_to_T(x["rgb_a"], x["dir_a"])
    b = tmath.irradiance_to_T(x["rgb_b"], x["dir_b"])
    acc = tmath.accumulate_T(tmath.accumulate_T(tmath.init_T((len(x["s"]),)), a, x["scale"]),
                             b, 1.0)
    rows = [a, tmath.mix_T(a, b, x["s"]), acc, tmath.scale_T(acc, x["scale"])]
    return tmath.T(*(np.stack(parts).astype(storage).astype(np.float64)
                     for parts in zip(*rows, strict=True)))


def _numpy_projections(stored: tmath.T, x: dict[str, np.ndarray]) -> np.ndarray:
    return np.stack([tmath.project_T_irradiance(stored, x["N"]),
                     tmath.project_T_irradiance_quarter(stored, x["N"]),
                     tmath.project_T_irradiance_hemisphere(stored, x["N"], x["Ng"])], axis=1)


@pytest.mark.parametrize("fp32", [True, False], ids=["fp32", "fp16"])
def test_glsl_matches_numpy(ctx, programs, fp32: bool) -> None:
    x = _inputs(seed=1)
    v_I, CoCg, projected = _run_glsl(ctx, programs, x, fp32)
    ref = _numpy_reference(x, np.float32 if fp32 else np.float16)
    # Stored values: fp32 agrees to rounding; fp16 may differ by one half-precision ulp
    # where GPU and numpy round an fp32 intermediate on opposite sides of a tie.
    rtol = 1e-5 if fp32 else 2 ** -10
    np.testing.assert_allclose(v_I, ref.v_I, rtol=rtol, atol=1e-5)
    np.testing.assert_allclose(CoCg, ref.CoCg, rtol=rtol, atol=1e-4 if fp32 else 0.02)
    # Projections run in fp32 on both sides from the same stored T (the GPU's, so that a
    # one-ulp storage difference is not amplified by the cancellation in Y - |v|).
    gpu_acc = tmath.T(v_I[2], CoCg[2])
    np.testing.assert_allclose(projected, _numpy_projections(gpu_acc, x), rtol=1e-4, atol=1e-4)


def _random_samples(rng: np.random.Generator, n: int) -> np.ndarray:
    """Model-form samples (v, ambient) with ambient >= 0."""
    return np.concatenate([rng.normal(size=(n, 3)) * 3, rng.uniform(0, 2, (n, 1))], axis=1)


def test_energy_conservation() -> None:
    rng = np.random.default_rng(2)
    for n in (1, 2, 7, 100):
        V = _random_samples(rng, n)
        np.testing.assert_allclose(tmath.energy(tmath.combine(V)), tmath.energy(V).sum(),
                                   rtol=1e-12)


def test_associativity() -> None:
    rng = np.random.default_rng(3)
    x = _random_samples(rng, 1)
    V = _random_samples(rng, 9)
    whole = tmath.combine(np.concatenate([x, V]))
    nested = tmath.combine(np.concatenate([x, tmath.combine(V)[None]]))
    np.testing.assert_allclose(whole, nested, rtol=1e-12, atol=1e-12)


def test_linearity() -> None:
    rng = np.random.default_rng(4)
    x = _random_samples(rng, 1)
    for n in (1, 3, 50):
        np.testing.assert_allclose(tmath.combine(np.repeat(x, n, axis=0)), n * x[0], rtol=1e-12)


def test_stored_form_blending_is_the_T_operator() -> None:
    """Summing stored (v, Y) is T (ALGORITHM.md section 2), so SVGF can blend T linearly."""
    rng = np.random.default_rng(5)
    V = _random_samples(rng, 20)
    np.testing.assert_allclose(tmath.to_stored(V).sum(axis=0),
                               tmath.to_stored(tmath.combine(V)), rtol=1e-12)
    # The ambient part of the combination is never below the inputs' (triangle inequality).
    assert tmath.combine(V)[3] >= V[:, 3].sum() - 1e-12


def test_projections_of_one_direction_are_exact() -> None:
    """A single sample projects to its exact irradiance I*max(d.N, 0) in every variant."""
    rng = np.random.default_rng(6)
    rgb = rng.uniform(0.5, 3, (256, 3))
    d = _unit(rng, 256)
    N = _unit(rng, 256)
    t = tmath.irradiance_to_T(rgb, d)
    exact = rgb * np.maximum(np.sum(d * N, axis=1), 0)[:, None]
    np.testing.assert_allclose(tmath.project_T_irradiance_quarter(t, N), exact, atol=1e-9)
    np.testing.assert_allclose(tmath.project_T_irradiance_hemisphere(t, N, d), exact,
                               atol=1e-9)
    # The document's form is exact up to its +1e-3 in the denominator.
    Y = t.v_I[:, 3:4]
    np.testing.assert_allclose(tmath.project_T_irradiance(t, N), exact * Y / (Y + 1e-3),
                               rtol=1e-9, atol=1e-12)


def _samples_with_lengths(rng: np.random.Generator, lengths: np.ndarray) -> np.ndarray:
    """Stored samples (I*d, I) with the given intensities I and random directions d."""
    d = _unit(rng, len(lengths))
    return np.concatenate([d * lengths[:, None], lengths[:, None]], axis=1)


def _covariance_trace(samples: np.ndarray) -> float:
    v = samples[:, :3]
    return float(np.sum(np.var(v, axis=0)))  # population variance, 1/n


def test_variance_estimate_normalisation() -> None:
    """D = Y^2 - |v|^2 on the averaged T equals the trace of the sample covariance when all
    samples have the same length (Cauchy-Schwarz is tight) and is a lower bound otherwise.
    The document's formula read on the sum of n samples is n times too large in its first
    term, so its normalisation is off (ALGORITHM.md section 5)."""
    rng = np.random.default_rng(11)
    for n in (4, 32, 500):
        same = _samples_with_lengths(rng, np.full(n, 2.5))
        mean = same.mean(axis=0)
        np.testing.assert_allclose(tmath.variance_estimate(mean), _covariance_trace(same),
                                   rtol=1e-9)
        as_written = tmath.variance_as_written(same.sum(axis=0), n)
        assert abs(as_written - _covariance_trace(same)) > 0.5 * (n - 1) * 2.5 ** 2
        varied = _samples_with_lengths(rng, rng.uniform(0.1, 5.0, n))
        assert tmath.variance_estimate(varied.mean(axis=0)) <= _covariance_trace(varied) + 1e-9
    # One direction, different intensities: the estimate sees no spread although the
    # samples vary (it measures directional spread only).
    d = np.tile([0.0, 0.0, 1.0], (8, 1)) * np.arange(1, 9)[:, None]
    collinear = np.concatenate([d, np.arange(1, 9)[:, None]], axis=1)
    assert tmath.variance_estimate(collinear.mean(axis=0)) == 0.0
    assert _covariance_trace(collinear) > 1.0


def test_variance_estimate_scales_with_lambda_squared() -> None:
    rng = np.random.default_rng(12)
    mean = _samples_with_lengths(rng, rng.uniform(0.1, 5.0, 64)).mean(axis=0)
    for lam in (1e-3, 0.5, 7.0, 1e3):
        np.testing.assert_allclose(tmath.variance_estimate(lam * mean),
                                   lam ** 2 * tmath.variance_estimate(mean), rtol=1e-10)


def _coloured_T(chroma: str, Ng: np.ndarray, rng: np.random.Generator, n: int = 64
                ) -> tuple[tmath.T, np.ndarray]:
    """n samples of different colours in Ng's hemisphere (radiance / pdf, cosine pdf),
    encoded as the lighting pass does, and rgb's irradiance on Ng from the same samples."""
    total, rgb = tmath.init_T(), np.zeros(3)
    for _ in range(n):
        d = _unit(rng, 1)[0]
        d = d if d @ Ng > 0 else -d
        value = rng.uniform(0.0, 2.0, 3) * np.pi / max(d @ Ng, 1e-3)
        sample = tmath.irradiance_to_T(value, d)
        sample = tmath.T(sample.v_I, tmath.encode_chroma(sample.CoCg, d, Ng, chroma))
        total = tmath.accumulate_T(total, sample, 1.0 / n)
        rgb += value * (d @ Ng) / n
    return total, rgb


def test_irradiance_chroma_is_exact_on_the_geometric_normal() -> None:
    """ALGORITHM.md section 4c: weighting each sample's CoCg by its cosine to Ng makes the
    colour on N = Ng rgb's own, channel by channel, for samples of any colours; the
    document's weighting (like Y, by 1/cos for cosine-sampled light) does not."""
    rng = np.random.default_rng(21)
    Ng = _unit(rng, 1)[0]
    for projection in ("hemisphere_ring", "hemisphere"):
        L, rgb = _coloured_T("irradiance", Ng, rng)
        luma = tmath.project_irradiance(L, Ng, Ng, projection) @ tmath.LUMA
        got = tmath.signal_irradiance(L, Ng, Ng, "t", projection, "irradiance", **T_ONLY)
        np.testing.assert_allclose(got * (rgb @ tmath.LUMA) / luma, rgb, rtol=1e-9)
    L, rgb = _coloured_T("irradiance", Ng, rng)
    np.testing.assert_allclose(tmath.signal_irradiance(L, Ng, Ng, "t", "hemisphere_ring",
                                                       "irradiance", **T_ONLY), rgb, rtol=1e-9)
    L, rgb = _coloured_T("document", Ng, rng)
    document = tmath.signal_irradiance(L, Ng, Ng, "t", "hemisphere_ring", "document", **T_ONLY)
    assert np.abs(document / rgb - 1).max() > 0.02


def test_irradiance_chroma_is_bounded_where_filtering_mixed_normals() -> None:
    """A T whose v.Ng is tiny (neighbours of another Ng blended in) keeps the colour ratios
    of non-negative RGB instead of dividing CoCg by almost zero."""
    Ng = np.array([0.0, 0.0, 1.0])
    L = tmath.T(np.array([1.0, 0.0, 1e-9, 1.2]), np.array([0.3, -0.2]))
    converted = tmath.with_document_chroma(L, Ng, "irradiance")
    np.testing.assert_allclose(converted.CoCg, [4.0 * 1.2, -2.0 * 1.2])
    assert np.all(tmath.signal_irradiance(L, np.array([1.0, 0.0, 0.0]), Ng, "t",
                                          "hemisphere_ring", "irradiance", **T_ONLY) >= 0)
