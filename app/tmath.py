"""numpy mirror of the T math in shaders/include/t_encoding.glsl and t_projection.glsl.

Arrays broadcast over leading axes: v_I is (..., 4), CoCg is (..., 2). The model's own form
(ALGORITHM.md section 1) is V = (v, ambient) with energy w = |v| + ambient; the stored form
keeps Y = w in the 4th component, so plain weighted sums of stored T are the T operator.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from app import shared
from app.shared import PROJECTIONS, SH_IRRADIANCES

LUMA = np.array(shared.LUMA)  # the Y of YCoCg: irradiance_to_T's luma weights


class T(NamedTuple):
    v_I: np.ndarray
    CoCg: np.ndarray


def _length(v: np.ndarray) -> np.ndarray:
    return np.sqrt(np.sum(v * v, axis=-1))


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def T_rgb(L: T) -> np.ndarray:
    Y = L.v_I[..., 3]
    t = Y - L.CoCg[..., 1] * 0.5
    B = t - L.CoCg[..., 0] * 0.5
    return np.stack([B + L.CoCg[..., 0], L.CoCg[..., 1] + t, B], axis=-1)


def project_T_irradiance(L: T, N: np.ndarray) -> np.ndarray:
    """The document's projection, +1e-3 included."""
    Y = L.v_I[..., 3]
    v = L.v_I[..., :3]
    factor = (np.maximum(_dot(v, N), 0.0) + (Y - _length(v))) / (Y + 1e-3)
    return np.maximum(T_rgb(L) * factor[..., None], 0.0)


def irradiance_to_T(irradiance: np.ndarray, direction: np.ndarray) -> T:
    Co = irradiance[..., 0] - irradiance[..., 2]
    t = irradiance[..., 2] + Co * 0.5
    Cg = irradiance[..., 1] - t
    Y = np.maximum(t + Cg * 0.5, 0.0)
    return T(np.concatenate([direction * Y[..., None], Y[..., None]], axis=-1),
             np.stack([Co, Cg], axis=-1))


def mix_T(a: T, b: T, s: float | np.ndarray) -> T:
    """GLSL's mix(x, y, s) = x * (1 - s) + y * s, the spec's formula, in a's precision."""
    s = np.asarray(s, dtype=np.result_type(a.v_I, np.float32))[..., None]
    return T(a.v_I * (1 - s) + b.v_I * s, a.CoCg * (1 - s) + b.CoCg * s)


def init_T(shape: tuple[int, ...] = ()) -> T:
    return T(np.zeros((*shape, 4)), np.zeros((*shape, 2)))


def scale_T(A: T, x: float | np.ndarray) -> T:
    x = np.asarray(x)
    return T(A.v_I * x[..., None], A.CoCg * x[..., None])


def accumulate_T(accum: T, b: T, scale: float | np.ndarray) -> T:
    """Functional form of the GLSL `inout` version: returns accum + b * scale."""
    scale = np.asarray(scale)
    return T(accum.v_I + b.v_I * scale[..., None], accum.CoCg + b.CoCg * scale[..., None])


def T_chroma(L: T) -> np.ndarray:
    Y = L.v_I[..., 3:4]
    safe = np.where(Y > 0.0, Y, 1.0)
    return np.where(Y > 0.0, T_rgb(L) / safe, 0.0)


def project_T_irradiance_scale_free(L: T, N: np.ndarray) -> np.ndarray:
    Y = L.v_I[..., 3]
    v = L.v_I[..., :3]
    luma = np.maximum(_dot(v, N), 0.0) + (Y - np.minimum(_length(v), Y))
    return np.maximum(T_chroma(L) * luma[..., None], 0.0)


def project_T_irradiance_quarter(L: T, N: np.ndarray) -> np.ndarray:
    Y = L.v_I[..., 3]
    v = L.v_I[..., :3]
    luma = np.maximum(_dot(v, N), 0.0) + 0.25 * (Y - np.minimum(_length(v), Y))
    return np.maximum(T_chroma(L) * luma[..., None], 0.0)


def hemisphere_split(v: np.ndarray, Y: np.ndarray, Ng: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(a*u, b): one direction plus a uniform hemisphere around Ng (ALGORITHM.md section 4)."""
    len_v = np.minimum(_length(v), Y)
    v_n = _dot(v, Ng)
    v_t = v - v_n[..., None] * Ng
    p = 2.0 * Y - v_n
    c = (Y - len_v) * (Y + len_v)
    disc = (Y - 2.0 * v_n) ** 2 + 3.0 * _dot(v_t, v_t)
    q = p + np.sqrt(disc)
    safe_q = np.where(q > 0.0, q, 1.0)
    b = np.where(q > 0.0, np.clip(2.0 * c / safe_q, 0.0, Y), 0.0)
    return v - 0.5 * b[..., None] * Ng, b


def project_T_irradiance_hemisphere(L: T, N: np.ndarray, Ng: np.ndarray) -> np.ndarray:
    a_u, b = hemisphere_split(L.v_I[..., :3], L.v_I[..., 3], Ng)
    luma = np.maximum(_dot(a_u, N), 0.0) + 0.25 * b * (1.0 + _dot(Ng, N))
    return np.maximum(T_chroma(L) * luma[..., None], 0.0)


def hemisphere_ring_split(v: np.ndarray, Y: np.ndarray, Ng: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a*u, b, ring): hemisphere_split with u kept in Ng's hemisphere (ALGORITHM.md 4b)."""
    a_u, b = hemisphere_split(v, Y, Ng)
    below = _dot(a_u, Ng) < 0.0
    v_n = _dot(v, Ng)
    tangential = v - v_n[..., None] * Ng
    b = np.where(below, 2.0 * np.maximum(v_n, 0.0), b)
    ring = np.where(below, np.maximum(Y - _length(tangential) - b, 0.0), 0.0)
    return np.where(below[..., None], tangential, a_u), b, ring


def project_T_irradiance_hemisphere_ring(L: T, N: np.ndarray, Ng: np.ndarray) -> np.ndarray:
    a_u, b, ring = hemisphere_ring_split(L.v_I[..., :3], L.v_I[..., 3], Ng)
    sin_n = _length(np.cross(N, Ng))
    luma = (np.maximum(_dot(a_u, N), 0.0) + 0.25 * b * (1.0 + _dot(Ng, N))
            + ring * sin_n / np.pi)
    return np.maximum(T_chroma(L) * luma[..., None], 0.0)


def project_irradiance(L: T, N: np.ndarray, Ng: np.ndarray, projection: str) -> np.ndarray:
    if projection == "document":
        return project_T_irradiance(L, N)
    if projection == "quarter":
        return project_T_irradiance_quarter(L, N)
    if projection == "hemisphere":
        return project_T_irradiance_hemisphere(L, N, Ng)
    if projection == "document_scale_free":
        return project_T_irradiance_scale_free(L, N)
    if projection == "hemisphere_ring":
        return project_T_irradiance_hemisphere_ring(L, N, Ng)
    raise ValueError(f"projection: expected one of {PROJECTIONS}, got {projection!r}")


def project_SH_irradiance(L: T, N: np.ndarray, sh_irradiance: str) -> np.ndarray:
    """Mirror of project_SH_irradiance_<sh_irradiance> (shaders/include/signal.glsl), SH L1
    in T's units: linear, the clamped-cosine convolution E = (v.N)/2 + Y/4; nonlinear,
    Geomerics' reconstruction E = (Y/4) (a + (1 - a) (p + 1) q^p) (ALGORITHM.md section 4d)."""
    v, Y = L.v_I[..., :3], L.v_I[..., 3]
    if sh_irradiance == "linear":
        luma = np.maximum(0.5 * _dot(v, N) + 0.25 * Y, 0.0)
    elif sh_irradiance == "nonlinear":
        length_v = np.linalg.norm(v, axis=-1)
        band = (Y > 0.0) & (length_v > 0.0)
        r = np.where(band, np.minimum(length_v / np.where(band, Y, 1.0), 1.0), 0.0)
        q = np.clip(0.5 + 0.5 * _dot(v, N) / np.where(band, length_v, 1.0), 0.0, 1.0)
        p, a = 1.0 + 2.0 * r, (1.0 - r) / (1.0 + r)
        luma = np.where(band, 0.25 * Y * (a + (1.0 - a) * (p + 1.0) * q ** p),
                        np.maximum(0.25 * Y, 0.0))
    else:
        raise ValueError(f"sh_irradiance: expected one of {SH_IRRADIANCES}, got "
                         f"{sh_irradiance!r}")
    return np.maximum(T_chroma(L) * luma[..., None], 0.0)


def with_document_chroma(L: T, Ng: np.ndarray, chroma: str) -> T:
    """Mirror of with_document_chroma in shaders/include/signal.glsl: the irradiance
    chroma's CoCg / v.Ng, bounded, times Y (ALGORITHM.md section 4c)."""
    if chroma == "document":
        return L
    v_n = _dot(L.v_I[..., :3], Ng)[..., None]
    safe = np.where(v_n > 0.0, v_n, 1.0)
    ratio = np.where(v_n > 0.0, np.clip(L.CoCg / safe, [-4.0, -2.0], [4.0, 2.0]), 0.0)
    return T(L.v_I, ratio * L.v_I[..., 3:4])


def encode_chroma(CoCg: np.ndarray, direction: np.ndarray, Ng: np.ndarray,
                  chroma: str) -> np.ndarray:
    """A sample's CoCg as encode_sample (shaders/include/signal.glsl) stores it."""
    if chroma == "document":
        return CoCg
    return CoCg * np.maximum(_dot(direction, Ng), 0.0)[..., None]


def signal_irradiance(L: T, N: np.ndarray, Ng: np.ndarray, encoding: str,
                      projection: str, chroma: str, *, sh_irradiance: str) -> np.ndarray:
    """Mirror of signal_irradiance in shaders/include/signal.glsl."""
    if encoding == "rgb":
        return np.maximum(L.v_I[..., :3], 0.0)
    if encoding == "sh":
        return project_SH_irradiance(with_document_chroma(L, Ng, chroma), N, sh_irradiance)
    return project_irradiance(with_document_chroma(L, Ng, chroma), N, Ng, projection)


def storage_rounded(x: np.ndarray, fp32: bool) -> np.ndarray:
    """x as rgba16f (or rgba32f) storage holds it, back in float32."""
    return x.astype(np.float32) if fp32 else x.astype(np.float16).astype(np.float32)


def storable_T(t: T, fp32: bool = False, directional: bool = True) -> T:
    """Mirror of storable_T in shaders/include/t_storage.glsl, in float32."""
    v_I = np.array(t.v_I, np.float32)
    CoCg = np.array(t.CoCg, np.float32)
    bad = ~(np.isfinite(v_I).all(-1) & np.isfinite(CoCg).all(-1))
    v_I[bad], CoCg[bad] = 0.0, 0.0
    peak = np.maximum(np.abs(v_I).max(-1), np.abs(CoCg).max(-1))
    precision = "fp32" if fp32 else "fp16"
    limit = np.float32(shared.T_STORAGE_MAX[precision])
    with np.errstate(over="ignore"):  # peaks beyond float32 are scaled to exactly the limit
        scale = np.where(peak > limit, limit / np.maximum(peak, limit), 1).astype(np.float32)
    v_I = storage_rounded(v_I * scale[..., None], fp32)
    CoCg = storage_rounded(CoCg * scale[..., None], fp32)
    if directional:
        empty = ~(v_I[..., 3] > 0)
        v_I[empty], CoCg[empty] = 0.0, 0.0
        ulp = np.float32(shared.T_STORAGE_ULP[precision])
        limit = v_I[..., 3] * np.float32(1.0 - shared.T_LENGTH_MARGIN)
        for i in range(1, 5):
            length = np.sqrt(np.sum(v_I[..., :3] ** 2, axis=-1, dtype=np.float32))
            over = length > limit
            if not over.any():
                break
            shrink = limit[over] / length[over] * (np.float32(1.0) - 2 * ulp * i)
            v_I[over, :3] = storage_rounded(v_I[over, :3] * shrink[:, None], fp32)
        length = np.sqrt(np.sum(v_I[..., :3] ** 2, axis=-1, dtype=np.float32))
        v_I[length > limit, :3] = 0.0
    return T(v_I, CoCg)


def variance_estimate(mean: np.ndarray) -> np.ndarray:
    """The document's variance from T alone (ALGORITHM.md section 5), on the averaged
    stored T (..., 4): D = Y^2 - |v|^2, a lower bound on the trace of the covariance."""
    return np.maximum(mean[..., 3] ** 2 - np.sum(mean[..., :3] ** 2, axis=-1), 0.0)


def variance_as_written(total: np.ndarray, n: int) -> np.ndarray:
    """The document's formula read literally on the sum T(V) of n samples:
    (1/n) w(T(V))^2 - (1/n^2) |Lambda(T(V))|^2. Kept to show its normalisation is off."""
    return total[..., 3] ** 2 / n - np.sum(total[..., :3] ** 2, axis=-1) / n ** 2


# The model's operator on samples V_i = (v_i, ambient_i), ALGORITHM.md section 1.

def energy(V: np.ndarray) -> np.ndarray:
    """w(V) = |v| + ambient."""
    return _length(V[..., :3]) + V[..., 3]


def combine(V: np.ndarray) -> np.ndarray:
    """T(V) = (sum v_i, sum w(V_i) - |sum v_i|) over the first axis of V (n, 4)."""
    v = V[:, :3].sum(axis=0)
    return np.concatenate([v, [energy(V).sum() - _length(v)]])


def to_stored(V: np.ndarray) -> np.ndarray:
    """(v, ambient) -> the stored (v, Y) with Y = w(V)."""
    return np.concatenate([V[..., :3], energy(V)[..., None]], axis=-1)
