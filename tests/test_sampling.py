"""The primary hit's hemisphere strategies (--sampling; shaders/include/primary_sampling.glsl,
ALGORITHM.md section 6), on the real shader through a test kernel: the numpy mirror
(app/sampling.py) is what it computes, each pdf integrates to 1 over the sphere, and the
directions it draws are distributed as its pdf says (chi-square)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app import sampling
from app.shared import SAMPLING_KAPPA_MAX, SAMPLINGS

NG = np.array([0.0, 0.0, 1.0])


def _tilted(degrees: float) -> np.ndarray:
    """A unit vector `degrees` from NG, towards +x and a little +y."""
    t = math.radians(degrees)
    d = np.array([math.sin(t) * 0.8, math.sin(t) * 0.6, math.cos(t)])
    return d / np.linalg.norm(d)


# Guides as the lighting pass fits them, from a mean T (v, Y): none (cosine), a weak lobe,
# a strong lobe 70 degrees from Ng (a part of it below the horizon), and one whose kappa is
# clamped (R = 0.9999).
GUIDE_TS = {
    "none": np.zeros(4),
    "weak": np.array([*(0.3 * _tilted(40.0)), 1.0]),
    "tilted": np.array([*(0.9 * _tilted(70.0)), 1.0]),
    "clamped": np.array([*(0.9999 * _tilted(10.0)), 1.0]),
}
CASES = [("cosine", "none"), ("uniform", "none"),
         *(("guided", name) for name in GUIDE_TS)]


def run_kernel(ctx, programs, which: str, guide_T: np.ndarray, u: np.ndarray,
               dirs: np.ndarray) -> dict[str, np.ndarray]:
    """The shader's directions for u (n, 3), their pdf, the pdf at dirs (n, 3), and the
    guide it fitted to guide_T."""
    n = len(u)
    items = np.zeros((n, 2, 4), np.float32)
    items[:, 0, :3], items[:, 1, :3] = u, dirs
    program = programs.compute("tests/primary_sampling.comp",
                               {"SAMPLING": SAMPLINGS.index(which)})
    source, result = ctx.buffer(items.tobytes()), ctx.buffer(reserve=n * 3 * 16)
    try:
        source.bind_to_storage_buffer(0)
        result.bind_to_storage_buffer(1)
        program["count"] = n
        program["u_ng"] = tuple(NG)
        program["u_T"] = tuple(float(x) for x in guide_T)
        program.run((n + 63) // 64)
        ctx.memory_barrier()
        out = np.frombuffer(result.read(), np.float32).reshape(n, 3, 4).astype(np.float64)
    finally:
        source.release()
        result.release()
    return {"dir": out[:, 0, :3], "pdf": out[:, 0, 3], "pdf_at": out[:, 1, 0],
            "lobe": out[0, 1, 1], "axis": out[0, 2, :3], "kappa": out[0, 2, 3]}


def _sphere_grid(axis: np.ndarray, nz: int, nphi: int) -> tuple[np.ndarray, float]:
    """Midpoints of a (cos, phi) grid around `axis`: directions and each cell's solid angle."""
    z = -1.0 + (np.arange(nz) + 0.5) * (2.0 / nz)
    phi = (np.arange(nphi) + 0.5) * (2 * np.pi / nphi)
    zz, pp = np.meshgrid(z, phi, indexing="ij")
    s = np.sqrt(1 - zz ** 2)
    local = np.stack([s * np.cos(pp), s * np.sin(pp), zz], -1).reshape(-1, 3)
    return local @ sampling.basis_around(axis).T, (2.0 / nz) * (2 * np.pi / nphi)


def test_guide_fit_is_the_stated_estimator(ctx, programs) -> None:
    """kappa = R (3 - R^2) / (1 - R^2) clamped, lobe weight R (1 - defensive), axis v/|v|."""
    u = np.full((1, 3), 0.5)
    for name, t in GUIDE_TS.items():
        out = run_kernel(ctx, programs, "guided", t, u, np.array([NG]))
        expected = sampling.guide_from_T(t)
        assert out["lobe"] == pytest.approx(expected.lobe, rel=1e-5, abs=1e-7), name
        assert out["kappa"] == pytest.approx(expected.kappa, rel=1e-4, abs=1e-7), name
        if expected.lobe > 0:
            np.testing.assert_allclose(out["axis"], expected.axis, atol=1e-6)
    r = 0.9
    assert sampling.guide_from_T(GUIDE_TS["tilted"]).kappa == pytest.approx(
        r * (3 - r * r) / (1 - r * r))
    assert sampling.guide_from_T(GUIDE_TS["clamped"]).kappa == SAMPLING_KAPPA_MAX


@pytest.mark.parametrize(("which", "guide"), CASES)
def test_shader_is_its_numpy_mirror(ctx, programs, which, guide) -> None:
    """Directions for the same uniform numbers, and pdfs, agree to fp32 rounding."""
    rng = np.random.default_rng(3)
    u = rng.random((4000, 3))
    dirs = rng.normal(size=(4000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    out = run_kernel(ctx, programs, which, GUIDE_TS[guide], u, dirs)
    g = sampling.guide_from_T(GUIDE_TS[guide])
    expected_dirs = sampling.primary_hemisphere_direction(which, NG, g, u.astype(np.float32))
    np.testing.assert_allclose(out["dir"], expected_dirs, atol=2e-4)
    np.testing.assert_allclose(out["pdf_at"], sampling.primary_hemisphere_pdf(which, dirs, NG, g),
                               rtol=2e-3, atol=1e-6)
    np.testing.assert_allclose(out["pdf"], sampling.primary_hemisphere_pdf(
        which, out["dir"], NG, g), rtol=2e-3, atol=1e-6)


@pytest.mark.parametrize(("which", "guide"), CASES)
def test_pdf_integrates_to_one_over_the_sphere(ctx, programs, which, guide) -> None:
    """Midpoint quadrature of the shader's pdf on a (cos, phi) grid around the lobe's axis
    (Ng's without a lobe): 1 to 1e-3, and 0 below Ng's horizon except for the lobe."""
    g = sampling.guide_from_T(GUIDE_TS[guide])
    axis = g.axis if g.lobe > 0 else NG
    dirs, cell = _sphere_grid(axis, 2048, 128)
    out = run_kernel(ctx, programs, which, GUIDE_TS[guide], np.zeros((len(dirs), 3)), dirs)
    assert float(out["pdf_at"].sum() * cell) == pytest.approx(1.0, abs=1e-3)
    below = dirs @ NG < 0
    if g.lobe == 0.0:
        assert (out["pdf_at"][below] == 0.0).all()
    else:
        np.testing.assert_allclose(out["pdf_at"][below], g.lobe * sampling.vmf_pdf(
            dirs[below], g.axis, g.kappa), rtol=2e-3, atol=1e-7)


def _chi_square_limit(dof: int, z: float = 3.09) -> float:
    """The chi-square quantile at p = 0.001 (z = 3.09), by Wilson and Hilferty."""
    return dof * (1 - 2 / (9 * dof) + z * math.sqrt(2 / (9 * dof))) ** 3


@pytest.mark.parametrize(("which", "guide"), CASES)
def test_samples_follow_the_pdf(ctx, programs, which, guide) -> None:
    """200000 of the shader's directions binned around the lobe's axis (Ng's without one)
    on a 32 x 16 grid of (s, phi), s = sin(theta / 2) = sqrt((1 - cos) / 2), fine near the
    axis where a lobe of kappa 64 lies, against the numpy pdf integrated over each bin (16 x 8
    midpoints, d omega = 4 s ds dphi): chi-square below its p = 0.001 quantile, bins of fewer
    than 5 expected pooled; no direction where the pdf is 0."""
    n = 200_000
    g = sampling.guide_from_T(GUIDE_TS[guide])
    axis = g.axis if g.lobe > 0 else NG
    out = run_kernel(ctx, programs, which, GUIDE_TS[guide],
                     np.random.default_rng(11).random((n, 3)), np.zeros((n, 3)))
    local = out["dir"] @ sampling.basis_around(axis)  # (t, b, axis) components
    ns, nphi, sub_s, sub_phi = 32, 16, 16, 8
    s = np.sqrt(np.clip((1 - local[:, 2]) / 2, 0.0, 1.0))
    si = np.clip((s * ns).astype(int), 0, ns - 1)
    phi = np.mod(np.arctan2(local[:, 1], local[:, 0]), 2 * np.pi)
    pi_ = np.clip((phi / (2 * np.pi) * nphi).astype(int), 0, nphi - 1)
    counts = np.bincount(si * nphi + pi_, minlength=ns * nphi).astype(float)
    # midpoints of the sub-cells, in the bins' order
    sm = (np.arange(ns * sub_s) + 0.5) / (ns * sub_s)
    pm = (np.arange(nphi * sub_phi) + 0.5) * (2 * np.pi / (nphi * sub_phi))
    ss, pp = np.meshgrid(sm, pm, indexing="ij")
    z = 1 - 2 * ss ** 2
    r = np.sqrt(np.maximum(1 - z ** 2, 0.0))
    dirs = np.stack([r * np.cos(pp), r * np.sin(pp), z], -1).reshape(-1, 3) \
        @ sampling.basis_around(axis).T
    weight = (4 * ss * (1.0 / (ns * sub_s)) * (2 * np.pi / (nphi * sub_phi))).reshape(-1)
    pdf = (sampling.primary_hemisphere_pdf(which, dirs, NG, g) * weight).reshape(
        ns, sub_s, nphi, sub_phi)
    expected = pdf.sum(axis=(1, 3)).reshape(-1) * n
    assert expected.sum() == pytest.approx(n, rel=2e-3)
    assert counts[expected == 0].sum() == 0
    big = expected >= 5
    observed = np.append(counts[big], counts[~big].sum())
    wanted = np.append(expected[big], expected[~big].sum())
    keep = wanted > 0
    chi = float(np.sum((observed[keep] - wanted[keep]) ** 2 / wanted[keep]))
    assert chi < _chi_square_limit(int(keep.sum()) - 1), (chi, int(keep.sum()))
