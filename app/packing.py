"""numpy mirrors of the packed formats: include/octahedral.glsl's unit-vector encoding and
include/edges.glsl's edge texel (the depth in two halves, octahedral normal and mesh class in two).
Computed in float32 in the shaders' order of operations, so the bits match theirs."""

from __future__ import annotations

import numpy as np

from app.shared import FP16_MAX

EDGE_NORMAL_LEVELS = np.float32(4095.0)  # 12 bits a coordinate
EDGE_MESH_CLASSES = 224
EDGE_MAX_DEPTH = np.float32(FP16_MAX)
EDGE_HALF_POSITIVE = 30720  # the normal positive halves, 0x0400..0x7BFF


def _sign_not_zero(v: np.ndarray) -> np.ndarray:
    return np.where(v >= 0, np.float32(1.0), np.float32(-1.0))


def octahedral_encode(n: np.ndarray) -> np.ndarray:
    """(..., 3) unit vectors -> (..., 2) in [-1, 1]; the zero vector encodes as +z."""
    n = np.asarray(n, np.float32)
    p = n[..., :2] / np.maximum(np.abs(n).sum(-1, dtype=np.float32), np.float32(1e-20))[..., None]
    folded = (np.float32(1.0) - np.abs(p[..., ::-1])) * _sign_not_zero(p)
    return np.where(n[..., 2:3] < 0, folded, p).astype(np.float32)


def octahedral_decode(e: np.ndarray) -> np.ndarray:
    """(..., 2) -> (..., 3) unit vectors."""
    e = np.asarray(e, np.float32)
    z = np.float32(1.0) - np.abs(e[..., 0]) - np.abs(e[..., 1])
    folded = (np.float32(1.0) - np.abs(e[..., ::-1])) * _sign_not_zero(e)
    xy = np.where(z[..., None] < 0, folded, e)
    n = np.concatenate([xy, z[..., None]], -1)
    return (n / np.linalg.norm(n, axis=-1, keepdims=True)).astype(np.float32)


def edge_mesh(mesh: np.ndarray) -> np.ndarray:
    """The class of a mesh id + 1 (position.w; 0: no surface): 1 + (id mod 224), or 0."""
    ids = np.asarray(mesh).astype(np.int64)
    return np.where(ids > 0, 1 + (ids - 1) % EDGE_MESH_CLASSES, 0)


def _integer_halves(k: np.ndarray) -> np.ndarray:
    """integer_half: integers k < 61440 as normal, finite halves (float32 values)."""
    k = np.asarray(k, np.uint32)
    bits = np.where(k < EDGE_HALF_POSITIVE, 0x0400 + k, 0x8400 + (k - EDGE_HALF_POSITIVE))
    return bits.astype(np.uint16).view(np.float16).astype(np.float32)


def _half_integers(halves: np.ndarray) -> np.ndarray:
    """half_integer of halves stored as float32 values: the integers back (0 for 0)."""
    bits = np.asarray(halves, np.float32).astype(np.float16).view(np.uint16).astype(np.int64)
    return np.maximum((bits & 0x7FFF) - 0x0400, 0) + (bits >> 15) * EDGE_HALF_POSITIVE


def pack_edges(depth: np.ndarray, normal: np.ndarray, mesh: np.ndarray) -> np.ndarray:
    """pack_edge per pixel: (..., 4) float32 texels (each channel an fp16 value, as stored)
    from the linear depth (...), the geometric normal (..., 3) and position.w (...)."""
    d = np.clip(np.asarray(depth, np.float32), 0.0, EDGE_MAX_DEPTH)
    high = d.astype(np.float16).astype(np.float32)  # nearest, ties to even: nearest_half
    low = (d - high).astype(np.float16).astype(np.float32)
    e = octahedral_encode(normal) * np.float32(0.5) + np.float32(0.5)
    q = np.floor(e * EDGE_NORMAL_LEVELS + np.float32(0.5)).astype(np.uint32)
    c = edge_mesh(mesh).astype(np.uint32)
    return np.stack([high, low, _integer_halves(q[..., 0] + 4096 * (c % 15)),
                     _integer_halves(q[..., 1] + 4096 * (c // 15))], -1)


def edge_depths(edges: np.ndarray) -> np.ndarray:
    """edge_depth: the linear depth (...) of edge texels (..., 4)."""
    edges = np.asarray(edges, np.float32)
    return edges[..., 0] + edges[..., 1]


def unpack_edges(edges: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """unpack_edge per pixel: (depth, normal (..., 3), mesh class) from (..., 4) texels."""
    z, w = _half_integers(edges[..., 2]), _half_integers(edges[..., 3])
    q = np.stack([z & 0xFFF, w & 0xFFF], -1).astype(np.float32)
    normal = octahedral_decode(q / EDGE_NORMAL_LEVELS * np.float32(2.0) - np.float32(1.0))
    return edge_depths(edges), normal, (z >> 12) + 15 * (w >> 12)


NORMAL_HALF_LEVELS = np.float32(32767.0)  # the G-buffer's rg16 normal targets: level 32767
NORMAL_LEVELS = np.float32(65535.0)  # (1 + e), of the unsigned normalised 65535


def normal_texels(n: np.ndarray) -> np.ndarray:
    """include/octahedral.glsl normal_texel: (..., 3) unit vectors -> (..., 2) in [0, 1], the
    16-bit level plus a quarter (what the G-buffer writes; stored as the level)."""
    level = np.round(octahedral_encode(n) * NORMAL_HALF_LEVELS) + NORMAL_HALF_LEVELS
    return ((level + np.float32(0.25)) / NORMAL_LEVELS).astype(np.float32)


def decode_normal_texels(texels: np.ndarray) -> np.ndarray:
    """fetch_normal: (..., 2) stored texels in [0, 1] (levels / 65535) -> (..., 3)."""
    level = np.round(np.asarray(texels, np.float32) * NORMAL_LEVELS)
    return octahedral_decode(level / NORMAL_HALF_LEVELS - np.float32(1.0))


def stored_normals(n: np.ndarray) -> np.ndarray:
    """Unit vectors as the G-buffer's normal targets give them back (16-bit levels)."""
    levels = np.floor(normal_texels(n) * NORMAL_LEVELS)
    return decode_normal_texels(levels / NORMAL_LEVELS)


def nearest_float(x: np.ndarray, bits: tuple[int, int, int],
                  min_step: tuple[int, int, int]) -> np.ndarray:
    """include/float_rounding.glsl nearest_float: x >= 0 (..., 3) rounded to the nearest
    value of a float format with `bits` mantissa bits (subnormals 2^min_step apart), plus a
    quarter step, float32."""
    x = np.asarray(x, np.float32)
    e = np.frexp(x)[1]
    exponent = np.maximum(e - np.array(bits) - 1, min_step)
    step = np.ldexp(np.float32(1.0), exponent).astype(np.float32)
    rounded = ((np.round(x / step) + np.float32(0.25)) * step).astype(np.float32)
    return np.where(x == 0, x, rounded)


def moments_texels(m: np.ndarray) -> np.ndarray:
    """include/moments.glsl moments_texel: (E[l], E[l^2]) (..., 2) -> (mean, standard
    deviation) (..., 2), float32 (the storage's range limit left out: tests stay within).
    In float64, unlike the shader's float32: a test's moments then reach the texture with
    no cancellation of their own."""
    m = np.asarray(m, np.float64)
    deviation = np.sqrt(np.maximum(m[..., 1] - m[..., 0] * m[..., 0], 0.0))
    return np.stack([m[..., 0], deviation], -1).astype(np.float32)


def decode_variance(texels: np.ndarray, precision: str) -> np.ndarray:
    """include/moments.glsl fetch_variance: a variance texture's texels as the variance
    (fp16 stores its fourth root, fp32 the variance)."""
    t = np.asarray(texels, np.float32)
    return t ** 4 if precision == "fp16" else t


def decode_moments(texels: np.ndarray) -> np.ndarray:
    """fetch_moments: (mean, deviation) (..., 2) -> (E[l], E[l^2])."""
    t = np.asarray(texels, np.float64)
    return np.stack([t[..., 0], t[..., 1] ** 2 + t[..., 0] ** 2], -1)


def stored_moments(m: np.ndarray, precision: str) -> np.ndarray:
    """(E[l], E[l^2]) as a moments texture of `precision` gives them back."""
    dtype = np.float16 if precision == "fp16" else np.float32
    return decode_moments(moments_texels(m).astype(dtype))
