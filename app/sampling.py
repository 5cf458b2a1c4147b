"""Numpy mirror of the primary hit's hemisphere strategies (shaders/include/sampling.glsl,
primary_sampling.glsl; ALGORITHM.md section 6): each strategy's directions for uniform
numbers and its full pdf, on arrays of directions (..., 3)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.shared import SAMPLING_DEFENSIVE, SAMPLING_KAPPA_MAX, SAMPLINGS

# Below this concentration the vMF is the uniform sphere (as the shader's VMF_KAPPA_UNIFORM).
VMF_KAPPA_UNIFORM = 1e-4


@dataclass(frozen=True)
class Guide:
    """A mixture's lobe: unit axis, concentration, weight (0: plain cosine)."""

    axis: np.ndarray
    kappa: float
    lobe: float


NO_GUIDE = Guide(np.array([0.0, 0.0, 1.0]), 0.0, 0.0)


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


def primary_hemisphere_pdf(sampling: str, dirs: np.ndarray, ng: np.ndarray,
                           guide: Guide = NO_GUIDE) -> np.ndarray:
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
    raise ValueError(f"sampling {sampling!r}: expected one of {SAMPLINGS}")


def primary_hemisphere_direction(sampling: str, ng: np.ndarray, guide: Guide,
                                 u: np.ndarray) -> np.ndarray:
    """u (..., 3) uniform in [0, 1): the strategy's directions (u[..., 2] picks the
    mixture's component)."""
    if sampling == "cosine":
        return sample_cosine(ng, u[..., :2])
    if sampling == "uniform":
        return sample_uniform_hemisphere(ng, u[..., :2])
    if sampling == "guided":
        lobe = sample_vmf(guide.axis, guide.kappa, u[..., :2])
        return np.where((u[..., 2] < guide.lobe)[..., None], lobe, sample_cosine(ng, u[..., :2]))
    raise ValueError(f"sampling {sampling!r}: expected one of {SAMPLINGS}")
