"""Ray origins off a surface: shaders/include/ray_offset.glsl's offset_ray_origin in numpy,
bit for bit, and the floor the lighting pass gives it (docs/ray_offset.md)."""

from __future__ import annotations

import math

import numpy as np

from app.shared import RAY_OFFSET_FLOOR, RAY_OFFSET_ULPS


def ray_offset_floor(extent: float) -> float:
    """The offset near 0: RAY_OFFSET_FLOOR of the scene's extent, rounded to a power of two
    (so that its products are exact). There a point's error is that of the coordinates it
    was computed from, which the extent bounds."""
    return 2.0 ** round(math.log2(RAY_OFFSET_FLOOR * extent))


def offset_ray_origin(p: np.ndarray, n: np.ndarray, floor_offset: float | np.ndarray,
                      ulps: int = RAY_OFFSET_ULPS) -> np.ndarray:
    """(..., 3) points p moved towards the side of the normals n, float32: each coordinate
    by ulps x n_i of its own float steps, or by floor_offset x n_i (a power of two, or
    (..., 1) of them) where those are less; ulps = 0 moves by the floor alone."""
    p = np.asarray(p, np.float32)
    n = np.asarray(n, np.float32)
    floor_offset = np.asarray(floor_offset, np.float32)
    steps = (np.sign(p) * (np.float32(ulps) * n)).astype(np.int32)  # truncated towards 0
    stepped = (p.view(np.int32) + steps).view(np.float32)
    near_zero = floor_offset * np.float32(2.0 ** 23 / ulps) if ulps else np.float32(np.inf)
    return np.where(np.abs(p) < near_zero, p + floor_offset * n, stepped).astype(np.float32)
