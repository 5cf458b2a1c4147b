"""The packed formats (app/packing.py, include/octahedral.glsl, include/edges.glsl,
include/float_rounding.glsl): the octahedral normals' precision (the G-buffer's 16 bits, the
edges' 12), the small floats' rounding, and the shaders' encodings against the numpy mirror."""

from __future__ import annotations

import numpy as np
import pytest

from app import packing
from tests.kernels import run_packing


def _normals(n: int, seed: int) -> np.ndarray:
    """Random unit vectors, the axes and the octahedron's folds (z = 0, |x| = |y|)."""
    rng = np.random.default_rng(seed)
    random = rng.normal(size=(n, 3))
    special = np.array([[0, 0, 1], [0, 0, -1], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0],
                        [1, 1, 0], [-1, 1, 0], [1, -1, -1], [-1, -1, 1], [0.6, -0.8, 0]])
    both = np.concatenate([random, special], 0)
    return both / np.linalg.norm(both, axis=-1, keepdims=True)


def _angle_degrees(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Between unit vectors, from their chord (arccos of the dot loses small angles)."""
    chord = np.linalg.norm(np.asarray(a, np.float64) - np.asarray(b, np.float64), axis=-1)
    return np.degrees(2.0 * np.arcsin(np.minimum(chord / 2.0, 1.0)))


def test_octahedral_round_trip_is_exact_without_quantisation() -> None:
    normals = _normals(2000, 1)
    decoded = packing.octahedral_decode(packing.octahedral_encode(normals))
    assert _angle_degrees(decoded, normals).max() < 1e-4  # float32 rounding only


def test_edge_normal_error_is_at_most_0_06_degrees() -> None:
    """12 bits a coordinate: max 0.0586, mean 0.021 degrees over 200k random normals (the
    fp16 normal's own rounding is up to about 0.03)."""
    normals = _normals(200_000, 2)
    _, decoded, _ = packing.unpack_edges(packing.pack_edges(np.ones(len(normals)), normals,
                                                            np.ones(len(normals))))
    error = _angle_degrees(decoded, normals)
    assert error.max() < 0.06
    assert 0.015 < error.mean() < 0.025


def _depths(n: int, seed: int) -> np.ndarray:
    """Linear depths from fp16's subnormals to past its range, log-uniform, and its limits."""
    rng = np.random.default_rng(seed)
    special = np.array([0.0, 6e-8, 6.1e-5, 0.5, 1.0, 2047.5, 2048.0, 65504.0, 1e6])
    return np.concatenate([special, np.exp(rng.uniform(np.log(1e-4), np.log(6e4), n))])


def test_edge_depth_is_within_2_to_the_minus_21() -> None:
    """Two halves: the nearest fp16 value and the nearest of the rest (fp32 is 2^-24);
    clamped to fp16's 65504. Below 0.125 the rest is a subnormal half: 2^-25 at most."""
    depth = _depths(100_000, 10).astype(np.float32)
    up = np.tile([0.0, 0.0, 1.0], (len(depth), 1))
    decoded = packing.unpack_edges(packing.pack_edges(depth, up, np.ones(len(depth))))[0]
    expected = np.minimum(depth.astype(np.float64), 65504.0)
    normal = expected >= 0.125
    error = np.abs(decoded - expected)
    assert (error[normal] <= expected[normal] * 2.0 ** -21).all()
    assert (error[~normal] <= 2.0 ** -25 * (1 + 1e-6)).all()


def test_edge_halves_are_normal_finite_floats_and_keep_the_mesh_class() -> None:
    normals = _normals(1000, 3)
    mesh = np.resize(np.array([0.0, 1.0, 2.0, 15.0, 16.0, 224.0, 225.0, 226.0, 449.0, 70000.0]),
                     len(normals))
    texels = packing.pack_edges(np.full(len(normals), 2.5), normals, mesh)
    exponent = (texels[:, 2:].astype(np.float16).view(np.uint16) >> 10) & 0x1F
    assert exponent.min() >= 1 and exponent.max() <= 30  # no subnormal, infinity or NaN
    assert np.isfinite(texels).all()
    depth, _, classes = packing.unpack_edges(texels)
    np.testing.assert_array_equal(depth, 2.5)
    expected = np.where(mesh > 0, 1 + (mesh.astype(np.int64) - 1) % 224, 0)
    np.testing.assert_array_equal(classes, expected)
    assert set(classes[mesh == 225.0]) == {1}  # 224 apart: one class
    # a texel the G-buffer cleared (no surface) reads as depth 0, class 0, as unpack_edge
    cleared = packing.unpack_edges(np.zeros((1, 4), np.float32))
    assert cleared[0][0] == 0 and cleared[2][0] == 0


def test_shader_packs_edges_as_numpy_does(ctx, programs) -> None:
    normals = _normals(4000, 4).astype(np.float32)
    mesh = np.resize(np.array([0.0, 1.0, 7.0, 224.0, 225.0, 1000.0]), len(normals))
    depth = _depths(len(normals), 12)[:len(normals)].astype(np.float32)
    gpu = run_packing(ctx, programs, normals, mesh, np.zeros_like(normals), depth)
    np.testing.assert_allclose(gpu.encoded, packing.octahedral_encode(normals), atol=1e-6)
    texels = packing.pack_edges(depth, normals, mesh)
    np.testing.assert_array_equal(gpu.texels.view(np.uint32), texels.view(np.uint32))
    _, decoded, classes = packing.unpack_edges(texels)
    np.testing.assert_allclose(gpu.normals, decoded, atol=1e-6)
    np.testing.assert_array_equal(gpu.mesh, classes)
    np.testing.assert_array_equal(gpu.normal_texels, packing.normal_texels(normals))


def test_gbuffer_normal_error_is_at_most_0_004_degrees() -> None:
    """16 bits a coordinate: max 0.0037, mean 0.0013 degrees over 200k random normals, finer
    than the fp16 xyz it replaces (max 0.022, mean 0.006)."""
    normals = _normals(200_000, 5)
    error = _angle_degrees(packing.stored_normals(normals), normals)
    assert error.max() < 0.004
    assert 0.0008 < error.mean() < 0.002


def test_gbuffer_stores_the_level_the_shader_chose(ctx) -> None:
    """The texel plus a quarter level stores the level below it (the upload, like the
    G-buffer's output, converts float to 16-bit levels): read back, the levels are equal."""
    normals = _normals(500, 6)
    texels = packing.normal_texels(normals).reshape(1, -1, 2)
    texture = ctx.texture((texels.shape[1], 1), 2, texels.tobytes(), dtype="f4",
                          internal_format=0x822C)  # GL_RG16, the G-buffer's format
    try:
        stored = np.frombuffer(texture.read(), np.float32).reshape(texels.shape)
    finally:
        texture.release()
    np.testing.assert_array_equal(np.round(stored * 65535.0), np.floor(texels * 65535.0))


def _values(n: int, seed: int) -> np.ndarray:
    """Values >= 0 over fp16's range: log-uniform, zeros, subnormals, steps' midpoints."""
    rng = np.random.default_rng(seed)
    values = np.exp(rng.uniform(np.log(1e-7), np.log(6e4), (n, 3)))
    values[:8] = [[0.0, 1e-7, 3e-6], [1.0, 0.5, 2.0], [1.0 + 2.0 ** -11, 1.0 + 2.0 ** -7,
                  1.0 + 2.0 ** -6], [65000.0, 64000.0, 60000.0], [2.0 ** -24, 2.0 ** -20,
                  2.0 ** -19], [17.0, 12.0, 4.0], [0.999, 0.999, 0.999], [1e-5, 1e-5, 1e-5]]
    return values.astype(np.float32)


@pytest.mark.parametrize(("bits", "min_step"), [((10, 10, 10), (-24, -24, -24)),
                                                ((6, 6, 5), (-20, -20, -19))])
def test_nearest_float_is_within_half_a_step(bits, min_step) -> None:
    """The quarter step above the nearest value: truncated (as llvmpipe converts) it is the
    nearest value, at most half a step (2^-(bits+1) relative) from x."""
    x = _values(5000, 7).astype(np.float64)
    stored = packing.nearest_float(x, bits, min_step)
    e = np.frexp(x)[1]
    step = np.ldexp(1.0, np.maximum(e - np.array(bits) - 1, min_step))
    truncated = np.floor(stored / step) * step
    assert (np.abs(truncated - x) <= step / 2 * (1 + 1e-6)).all()
    assert (np.abs(np.round(stored / step) * step - truncated) == 0).all()  # rounding agrees


def test_shader_rounds_floats_as_numpy_does(ctx, programs) -> None:
    normals = _normals(5000, 8)[:5000]
    values = _values(len(normals), 9)
    gpu = run_packing(ctx, programs, normals, np.ones(len(normals)), values,
                      np.ones(len(normals)))
    np.testing.assert_array_equal(gpu.half, packing.nearest_float(values, (10, 10, 10),
                                                                  (-24, -24, -24)))
    np.testing.assert_array_equal(gpu.r11g11b10, packing.nearest_float(values, (6, 6, 5),
                                                                       (-20, -20, -19)))


def test_gbuffer_normals_keep_the_axes_exactly() -> None:
    """Walls and floors: a tangent frame on a normal a hair off an axis may flip."""
    axes = np.concatenate([np.eye(3), -np.eye(3)])
    np.testing.assert_array_equal(packing.stored_normals(axes), axes)


def test_fp16_moments_keep_a_small_variance_next_to_a_large_mean() -> None:
    """(mean, deviation) in fp16: the variance within 2^-10 relative (and the fp32
    arithmetic's own cancellation) down to 1e-3 of the squared mean, where E[l] and E[l^2]
    in fp16 would be off by about half (and E[l^2] overflows fp16 above l = 256)."""
    rng = np.random.default_rng(10)
    mean = np.exp(rng.uniform(np.log(1e-3), np.log(200.0), 1000))
    variance = mean ** 2 * np.exp(rng.uniform(np.log(1e-3), np.log(1.0), 1000))
    moments = np.stack([mean, mean ** 2 + variance], -1)
    stored = packing.stored_moments(moments, "fp16")
    np.testing.assert_allclose(stored[:, 0], mean, rtol=2.0 ** -11)
    np.testing.assert_allclose(stored[:, 1] - stored[:, 0] ** 2, variance, rtol=2e-3)
    small = (mean < 100.0) & (variance < 1e-2 * mean ** 2)  # E[l^2] within fp16's range
    naive = moments[small].astype(np.float16).astype(np.float64)
    assert (np.abs(naive[:, 1] - naive[:, 0] ** 2 - variance[small]) / variance[small]).max() > 0.3
