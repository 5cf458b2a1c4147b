"""Numpy mirror of the primary hit's hemisphere strategies (shaders/include/sampling.glsl,
primary_sampling.glsl; ALGORITHM.md section 6): each strategy's directions for uniform
numbers and its full pdf, on arrays of directions (..., 3); guided's lobe (Guide) and
guided_histogram's bins (HistogramGuide)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.shared import (
    GUIDE_RINGS,
    GUIDE_SECTORS,
    SAMPLING_DEFENSIVE,
    SAMPLING_GUIDE_PRIOR,
    SAMPLING_KAPPA_MAX,
    SAMPLING_TILT_COS,
    SAMPLING_UNIFORM_SHARE,
    SAMPLINGS,
)

# Below this concentration the vMF is the uniform sphere (as the shader's VMF_KAPPA_UNIFORM).
VMF_KAPPA_UNIFORM = 1e-4


@dataclass(frozen=True)
class Guide:
    """A mixture's lobe: unit axis, concentration, weight (0: plain cosine)."""

    axis: np.ndarray
    kappa: float
    lobe: float


NO_GUIDE = Guide(np.array([0.0, 0.0, 1.0]), 0.0, 0.0)
GUIDE_BINS = GUIDE_RINGS * GUIDE_SECTORS


@dataclass(frozen=True)
class HistogramGuide:
    """guided_histogram's bin probabilities (GUIDE_BINS,), the defensive share included
    (all 1 / GUIDE_BINS is cosine), and the uniform part's share of the mixture."""

    p: np.ndarray
    uniform_share: float = 0.0


NO_HISTOGRAM = HistogramGuide(np.full(GUIDE_BINS, 1.0 / GUIDE_BINS))


def basis_around(n: np.ndarray) -> np.ndarray:
    """The shader's orthonormal basis around unit n (Duff et al. 2017): columns t, b, n."""
    s = 1.0 if n[2] >= 0.0 else -1.0
    a = -1.0 / (s + n[2])
    b = n[0] * n[1] * a
    return np.array([[1.0 + s * n[0] * n[0] * a, b, n[0]],
                     [s * b, s + n[1] * n[1] * a, n[1]],
                     [-s * n[0], -n[1], n[2]]])


def _around(n: np.ndarray, cos_theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    sin_theta = np.sqrt(np.maximum(1.0 - cos_theta ** 2, 0.0))
    local = np.stack([sin_theta * np.cos(phi), sin_theta * np.sin(phi), cos_theta], axis=-1)
    return local @ basis_around(np.asarray(n, float)).T


def sample_cosine(n: np.ndarray, u: np.ndarray) -> np.ndarray:
    """u (..., 2): cosine-weighted directions around n, pdf cos / pi."""
    r, phi = np.sqrt(u[..., 0]), 2 * np.pi * u[..., 1]
    local = np.stack([r * np.cos(phi), r * np.sin(phi),
                      np.sqrt(np.maximum(1.0 - u[..., 0], 0.0))], axis=-1)
    return local @ basis_around(np.asarray(n, float)).T


def sample_uniform_hemisphere(n: np.ndarray, u: np.ndarray) -> np.ndarray:
    """u (..., 2): uniform directions in the hemisphere around n, pdf 1 / (2 pi)."""
    return _around(n, u[..., 0], 2 * np.pi * u[..., 1])


def vmf_pdf(dirs: np.ndarray, axis: np.ndarray, kappa: float) -> np.ndarray:
    """kappa / (2 pi (1 - exp(-2 kappa))) exp(kappa (cos - 1)) on the sphere."""
    if kappa < VMF_KAPPA_UNIFORM:
        return np.full(dirs.shape[:-1], 1.0 / (4 * np.pi))
    return (kappa / (2 * np.pi * (1 - np.exp(-2 * kappa)))
            * np.exp(kappa * (dirs @ np.asarray(axis, float) - 1.0)))


def sample_vmf(axis: np.ndarray, kappa: float, u: np.ndarray) -> np.ndarray:
    """u (..., 2): vMF directions by inverting the cdf in cos (Jakob 2012)."""
    if kappa < VMF_KAPPA_UNIFORM:
        cos_theta = 1.0 - 2.0 * u[..., 0]
    else:
        cos_theta = 1.0 + np.log(u[..., 0] + (1 - u[..., 0]) * np.exp(-2 * kappa)) / kappa
    return _around(axis, np.clip(cos_theta, -1.0, 1.0), 2 * np.pi * u[..., 1])


def guide_from_mean(v_Y: np.ndarray, m2: float, n: float) -> Guide:
    """The lobe fitted to a mean (v, Y) of n hemisphere samples (y w, y) whose mean y^2 is
    m2: axis v/|v|, R = sqrt(|v|^2 - m2/n) / Y (the noise's share of |v|^2 taken out),
    kappa = R (3 - R^2) / (1 - R^2) (Banerjee et al. 2005) clamped to SAMPLING_KAPPA_MAX,
    weight R (1 - SAMPLING_DEFENSIVE)."""
    v, y = np.asarray(v_Y[:3], float), float(v_Y[3])
    length = float(np.linalg.norm(v))
    signal = length ** 2 - m2 / n
    if not (y > 0.0 and signal > 0.0):
        return NO_GUIDE
    r = min(math.sqrt(signal) / y, 1.0)
    kappa = min(r * (3 - r * r) / (1 - r * r), SAMPLING_KAPPA_MAX) if r < 1.0 \
        else SAMPLING_KAPPA_MAX
    return Guide(v / length, kappa, r * (1.0 - SAMPLING_DEFENSIVE))


def guide_bin(dirs: np.ndarray, ng: np.ndarray) -> np.ndarray:
    """The bin of each direction (..., 3) above ng's horizon: ring floor(sin^2 theta x
    GUIDE_RINGS), sector the quadrant of phi in [0, 2 pi) in basis_around(ng), the
    coordinates sample_cosine draws from."""
    local = dirs @ basis_around(np.asarray(ng, float))
    ring = np.minimum((np.maximum(1.0 - local[..., 2] ** 2, 0.0) * GUIDE_RINGS).astype(int),
                      GUIDE_RINGS - 1)
    x, y = local[..., 0], local[..., 1]
    sector = np.where(y >= 0.0, np.where(x > 0.0, 0, 1), np.where(x < 0.0, 2, 3))
    return ring * GUIDE_SECTORS + sector


def guide_uniform_share(shading: np.ndarray, ng: np.ndarray) -> float:
    """SAMPLING_UNIFORM_SHARE where the shading normal leans from ng by more than
    acos(SAMPLING_TILT_COS), else 0."""
    return SAMPLING_UNIFORM_SHARE if float(np.dot(shading, ng)) < SAMPLING_TILT_COS else 0.0


def guide_from_bins(mean: np.ndarray, m2: float, n: float) -> HistogramGuide:
    """The bins' probabilities from their means (GUIDE_BINS,) of n samples' y whose mean
    y^2 is m2: negative means as 0; the evidence n_eff = min(n Y^2 / m2, n) (Y the bins'
    sum); the shares' posterior mean under SAMPLING_GUIDE_PRIOR pseudo-samples spread evenly,
    (n_eff share + prior / bins) / (n_eff + prior); SAMPLING_DEFENSIVE of cosine mixed in.
    Cosine where no mean is positive."""
    w = np.maximum(np.asarray(mean, float), 0.0)
    total = float(w.sum())
    if not (0.0 < total < math.inf and m2 > 0.0):
        return NO_HISTOGRAM
    evidence = min(n * total * total / m2, n)
    learned = (1.0 - SAMPLING_DEFENSIVE) * evidence / (evidence + SAMPLING_GUIDE_PRIOR)
    return HistogramGuide(w * (learned / total) + (1.0 - learned) / GUIDE_BINS)


def _histogram(guide: Guide | HistogramGuide) -> HistogramGuide:
    """guided_histogram's guide: the one given, or cosine's bins for none (NO_GUIDE)."""
    return guide if isinstance(guide, HistogramGuide) else NO_HISTOGRAM


def primary_hemisphere_pdf(sampling: str, dirs: np.ndarray, ng: np.ndarray,
                           guide: Guide | HistogramGuide = NO_GUIDE) -> np.ndarray:
    """The strategy's full pdf (solid angle) of every direction on the sphere."""
    cos_theta = dirs @ np.asarray(ng, float)
    cosine = np.maximum(cos_theta, 0.0) / np.pi
    if sampling == "cosine":
        return cosine
    if sampling == "uniform":
        return np.where(cos_theta > 0.0, 1.0 / (2 * np.pi), 0.0)
    if sampling == "guided":
        lobe = vmf_pdf(dirs, guide.axis, guide.kappa) if guide.lobe > 0.0 else 0.0
        return guide.lobe * lobe + (1.0 - guide.lobe) * cosine
    if sampling == "guided_histogram":
        h = _histogram(guide)
        histogram = cosine * GUIDE_BINS * h.p[guide_bin(dirs, ng)]
        return np.where(cosine > 0.0, (1.0 - h.uniform_share) * histogram
                        + h.uniform_share / (2 * np.pi), 0.0)
    raise ValueError(f"sampling {sampling!r}: expected one of {SAMPLINGS}")


def primary_hemisphere_direction(sampling: str, ng: np.ndarray, guide: Guide | HistogramGuide,
                                 u: np.ndarray) -> np.ndarray:
    """u (..., 3) uniform in [0, 1): the strategy's directions (u[..., 2] picks the
    mixture's component; for the histogram, uniform below its uniform share, else,
    rescaled to [0, 1), the first ring whose cumulative probability exceeds it and the first
    sector of it likewise, the last if none does, in float32 as the shader sums them)."""
    if sampling == "cosine":
        return sample_cosine(ng, u[..., :2])
    if sampling == "uniform":
        return sample_uniform_hemisphere(ng, u[..., :2])
    if sampling == "guided":
        lobe = sample_vmf(guide.axis, guide.kappa, u[..., :2])
        return np.where((u[..., 2] < guide.lobe)[..., None], lobe, sample_cosine(ng, u[..., :2]))
    if sampling == "guided_histogram":
        h = _histogram(guide)
        share = h.uniform_share
        pick = (u[..., 2] - share) / (1.0 - share)
        p32 = h.p.astype(np.float32).reshape(GUIDE_RINGS, GUIDE_SECTORS)
        below = np.cumsum(p32.sum(1, dtype=np.float32), dtype=np.float32)
        ring = (below[:3] <= pick[..., None]).sum(-1)
        start = np.where(ring > 0, below[np.maximum(ring - 1, 0)], np.float32(0.0))
        within = start[..., None] + np.cumsum(p32[ring], -1, dtype=np.float32)
        sector = (within[..., :3] <= pick[..., None]).sum(-1)
        cell = np.stack([ring, sector], -1)
        binned = sample_cosine(ng, (cell + u[..., :2]) / np.array([GUIDE_RINGS, GUIDE_SECTORS]))
        return np.where(u[..., 2:3] < share, sample_uniform_hemisphere(ng, u[..., :2]), binned)
    raise ValueError(f"sampling {sampling!r}: expected one of {SAMPLINGS}")
