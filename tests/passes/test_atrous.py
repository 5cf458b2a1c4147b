"""The a-trous step and the variance estimate against their numpy references."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app import packing, tmath
from app.gl.shaders import ProgramCache
from app.passes.atrous import AtrousStep, normal_squarings
from app.passes.variance import VariancePass
from app.settings import RenderSettings
from app.shared import LUMA_STOP_MIN_HISTORY
from tests import reference
from tests.passes import harness

SIZE = (13, 11)  # not a multiple of the 8x8 workgroup
# The variance tests below check one factor each; the short-history boost (default 16) is
# off there and checked by test_short_history_boosts_the_variance.
NO_BOOST = dataclasses.replace(RenderSettings(), variance_history_boost=0.0)


def _gbuffer(rng: np.random.Generator) -> dict[str, np.ndarray]:
    w, h = SIZE
    normal = rng.normal(size=(h, w, 3)) * 0.2 + [0.0, 0.0, 1.0]
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    normal = packing.stored_normals(normal).astype(np.float64)  # its storage format
    position = np.zeros((h, w, 4))
    position[..., 3] = 1.0
    position[0, :4, 3] = 0.0  # a few sky pixels
    depth = np.stack([rng.uniform(1.0, 1.2, (h, w)), rng.uniform(0.005, 0.02, (h, w))], -1)
    return {"normal_geometric": normal, "position": position, "linear_depth": depth}


def _signal(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    w, h = SIZE
    Y = rng.uniform(0.1, 3.0, (h, w))
    v = rng.normal(size=(h, w, 3))
    v *= (Y * rng.uniform(0, 1, (h, w)) / np.linalg.norm(v, axis=-1))[..., None]
    return np.concatenate([v, Y[..., None]], -1), rng.uniform(-0.3, 0.3, (h, w, 2))


@pytest.mark.parametrize(("encoding", "projection", "step", "kernel", "sigma_n", "staging"),
                         [("t", "document", 1, "5x5", 128.0, "textures"),
                          ("t", "document", 1, "5x5", 128.0, "shared"),
                          ("t", "hemisphere", 2, "5x5", 100.0, "shared"),
                          ("sh", "document", 4, "5x5", 128.0, "textures"),
                          ("t", "hemisphere_ring", 1, "3x3", 128.0, "shared"),
                          ("t", "document", 2, "3x3", 128.0, "textures"),
                          ("t", "document", 4, "3x3", 100.0, "shared"),
                          ("t", "document", 3, "3x3", 128.0, "textures"),
                          ("sh", "document", 8, "3x3", 128.0, "textures")])
def test_atrous_step_matches_numpy(ctx, encoding: str, projection: str, step: int,
                                   kernel: str, sigma_n: float, staging: str) -> None:
    """Both kernels, 2x2 pixels per invocation (taps within 4 pixels and a spacing dividing
    the workgroup), from textures or a tile in shared memory, and one pixel (from textures);
    sigma_n a power of two (the normal weight by squarings) and not (pow)."""
    rng = np.random.default_rng(step)
    gbuffer = _gbuffer(rng)
    v_I, CoCg = _signal(rng)
    variance = rng.uniform(0.0, 0.5, SIZE[::-1])
    s = dataclasses.replace(RenderSettings(), precision="fp32", encoding=encoding,
                            projection=projection, sigma_z=1.0, sigma_n=sigma_n, sigma_l=4.0,
                            atrous_max_spacing=step, atrous_kernel=kernel,
                            atrous_staging=staging)
    iteration = step.bit_length()  # min(2^iteration, step) = step
    atrous = AtrousStep(ctx, ProgramCache(ctx), s, iteration, "in", "out", "var_in", "var_out")
    pool = harness.allocate(ctx, SIZE, atrous)
    # The taps' depth, normal and mesh come packed (the G-buffer's edges); the centre's
    # depth derivative from its own target.
    # The history length (luma_stop_own's) only at the centre: short and long ones here.
    assert set(atrous.inputs) == {"in.v_I", "in.CoCg", "var_in", "depth_derivative", "edges",
                                  "history_length"}
    history = rng.integers(1, 17, SIZE[::-1]).astype(np.float64)
    harness.run(pool, atrous, {"in.v_I": v_I, "in.CoCg": CoCg, "var_in": variance[..., None],
                               **reference.gbuffer_textures(gbuffer, atrous.inputs),
                               "history_length": history[..., None]})
    ref_v, ref_c, ref_var = reference.atrous_step(v_I, CoCg, variance, gbuffer, step, 1.0,
                                                  sigma_n, 4.0, encoding, projection,
                                                  kernel=kernel, luma_stop_own=s.luma_stop_own,
                                                  history_length=history)
    # llvmpipe's pow() goes through approximate exp2/log2, and sigma_n = 100 amplifies that
    # error 100x in the normal weight: 2e-3 absolute on values of order 1 (with sigma_n = 1
    # the match is 3e-6); exp2 is approximate too.
    np.testing.assert_allclose(harness.read(pool, "out.v_I"), ref_v, rtol=1e-3, atol=2e-3)
    np.testing.assert_allclose(harness.read(pool, "out.CoCg"), ref_c, rtol=1e-3, atol=2e-3)
    np.testing.assert_allclose(harness.read(pool, "var_out")[..., 0], ref_var, rtol=1e-3,
                               atol=1e-3)
    # Non-negative weights: the blend of valid T keeps |v| <= Y.
    out = harness.read(pool, "out.v_I")
    assert (np.linalg.norm(out[..., :3], axis=-1) <= out[..., 3] * (1 + 1e-5)).all()
    pool.release()


def _run_atrous(ctx, s: RenderSettings, step: int, gbuffer: dict[str, np.ndarray],
                v_I: np.ndarray, CoCg: np.ndarray, variance: np.ndarray,
                history: np.ndarray) -> np.ndarray:
    """One a-trous step on the GPU: its v_I."""
    atrous = AtrousStep(ctx, ProgramCache(ctx), s, step.bit_length(), "in", "out", "var_in",
                        "var_out")
    pool = harness.allocate(ctx, SIZE, atrous)
    harness.run(pool, atrous, {"in.v_I": v_I, "in.CoCg": CoCg, "var_in": variance[..., None],
                               **reference.gbuffer_textures(gbuffer, atrous.inputs),
                               "history_length": history[..., None]})
    out = harness.read(pool, "out.v_I")
    pool.release()
    return out


@pytest.mark.parametrize("step", [1, 4])  # tiled (shared memory) and not
def test_luma_stop_bound_by_the_centres_own_variance(ctx, step: int) -> None:
    """luma_stop_own (stop 20): a dark centre whose own variance is small next to its
    neighbours' keeps their light out; the bound matches the numpy reference, changes the
    output where it binds, and leaves a centre of variance 0 or of a history shorter than
    LUMA_STOP_MIN_HISTORY (no reliable measure of its noise) to the blurred variance, as
    without it."""
    rng = np.random.default_rng(20)
    gbuffer = _gbuffer(rng)
    # One plane facing the light: the luminance stop alone decides.
    w, h = SIZE
    up = np.broadcast_to([0.0, 0.0, 1.0], (h, w, 3))
    gbuffer["normal_geometric"] = packing.stored_normals(up).astype(np.float64)
    gbuffer["linear_depth"][..., 0] = 1.0
    Y = rng.uniform(0.5, 3.0, (h, w))
    v_I = np.concatenate([up * 0.5 * Y[..., None], Y[..., None]], -1)
    CoCg = np.zeros((h, w, 2))
    variance = rng.uniform(0.0, 0.5, (h, w))
    dark = np.zeros((h, w), bool)
    dark[1::3, 1::3] = True  # certain and 100x darker than their neighbours
    v_I[dark] *= 0.01
    luma = reference.signal_luma(v_I, CoCg, reference.edge_normals(gbuffer), "t",
                                 reference.DEFAULT_PROJECTION)
    variance[dark] = (0.2 * luma[dark]) ** 2  # a deviation of 20% of the mean
    unknown = np.zeros_like(dark)
    unknown[2::4, ::3] = True
    unknown &= ~dark
    variance[unknown] = 0.0
    history = np.full((h, w), 16.0)
    short = dark.copy()
    short[1::6] = False  # every other row of dark pixels: a history of 7 frames
    history[short] = LUMA_STOP_MIN_HISTORY - 1
    dark &= ~short
    outputs = {}
    shipped = RenderSettings().luma_stop_own
    for own in (0.0, shipped):
        s = dataclasses.replace(RenderSettings(), precision="fp32", sigma_z=1.0, sigma_n=128.0,
                                sigma_l=4.0, atrous_max_spacing=step, luma_stop_own=own)
        outputs[own] = _run_atrous(ctx, s, step, gbuffer, v_I, CoCg, variance, history)
        ref_v = reference.atrous_step(v_I, CoCg, variance, gbuffer, step, 1.0, 128.0, 4.0,
                                      s.encoding, s.projection, luma_stop_own=own,
                                      history_length=history)[0]
        np.testing.assert_allclose(outputs[own], ref_v, rtol=1e-3, atol=2e-3)
    surface = gbuffer["position"][..., 3] > 0
    # The blur lets the neighbours in (the dark Y grows several-fold); the bound keeps them out.
    blur, bound = outputs[0.0][..., 3], outputs[shipped][..., 3]
    assert (blur[dark & surface] > 2 * v_I[dark & surface, 3]).all()
    assert (bound[dark & surface] < 1.2 * v_I[dark & surface, 3]).all()
    for unbounded in (unknown, short):
        np.testing.assert_allclose(bound[unbounded & surface], blur[unbounded & surface],
                                   rtol=1e-5)


def test_normal_squarings_only_for_exact_powers_of_two() -> None:
    assert [normal_squarings(s) for s in (128.0, 2.0, 1024.0)] == [7, 1, 10]
    assert [normal_squarings(s) for s in (0.0, 1.0, 100.0, 128.5, 2048.0)] == [0] * 5


def test_max_spacing_caps_the_step(ctx) -> None:
    """atrous_max_spacing (default 1, issue 12): step i spaces its taps min(2^i, it)."""
    s = RenderSettings()
    programs = ProgramCache(ctx)
    steps = [AtrousStep(ctx, programs, s, i, "in", "out", "a", "b")._uniforms["u_step"]
             for i in range(5)]
    assert steps == [min(1 << i, s.atrous_max_spacing) for i in range(5)] == [1] * 5
    s = dataclasses.replace(s, atrous_max_spacing=4)
    assert [AtrousStep(ctx, programs, s, i, "in", "out", "a", "b")._uniforms["u_step"]
            for i in range(5)] == [1, 2, 4, 4, 4]


def test_document_variance_pass_matches_numpy(ctx) -> None:
    rng = np.random.default_rng(7)
    gbuffer = _gbuffer(rng)
    v_I, CoCg = _signal(rng)
    s = dataclasses.replace(NO_BOOST, precision="fp32", variance="t",
                            variance_scale="sample")
    variance = VariancePass(ctx, ProgramCache(ctx), s)
    pool = harness.allocate(ctx, SIZE, variance)
    # The document's estimate of one sample reads only v_I, the mesh id, the motion (for
    # variance_motion_scale) and the history length (variance_history_boost).
    assert set(variance.inputs) == {"T_temporal.v_I", "position", "motion", "history_length"}
    harness.run(pool, variance, {"T_temporal.v_I": v_I, "position": gbuffer["position"],
                                 "history_length": np.full((*SIZE[::-1], 1), 8.0)})
    expected = np.where(gbuffer["position"][..., 3] > 0, tmath.variance_estimate(v_I), 0)
    np.testing.assert_allclose(harness.read(pool, "variance")[..., 0], expected, rtol=1e-5,
                               atol=1e-6)
    pool.release()


def _moment_variance(ctx, s: RenderSettings, moments: np.ndarray, gbuffer: dict,
                     history: float) -> np.ndarray:
    """The variance pass's output (H, W) from these moments on a history of `history`
    frames everywhere, nothing moving."""
    variance = VariancePass(ctx, ProgramCache(ctx), s)
    pool = harness.allocate(ctx, SIZE, variance)
    try:
        inputs = {"moments": moments, "history_length": np.full((*SIZE[::-1], 1), history),
                  "motion": np.zeros((*SIZE[::-1], 2)), **reference.gbuffer_textures(gbuffer)}
        harness.run(pool, variance, {k: inputs[k] for k in variance.inputs})
        return harness.read(pool, "variance")[..., 0]
    finally:
        pool.release()


@pytest.mark.parametrize(("scale", "history", "factor", "temporal"),
                         [("sample", 8.0, 1.0, "svgf"),
                          ("mean", 4.0, 1 / 4, "svgf"),           # n < 1/alpha: the mean of n
                          ("mean", 8.0, 0.2 / (2 - 0.2), "svgf"),  # the EMA's alpha / (2 - alpha)
                          ("mean", 64.0, 0.2 / (2 - 0.2), "svgf"),
                          # asvgf caps the history at 1 / alpha: the mean of n up to 64
                          ("mean", 8.0, 1 / 8, "asvgf"),
                          ("mean", 64.0, 1 / 64, "asvgf")])
def test_moment_variance_uses_temporal_moments_once_history_is_long(
        ctx, scale: str, history: float, factor: float, temporal: str) -> None:
    """After 4 frames, E[l^2] - E[l]^2 of the moments: one sample's variance ("sample"),
    or that of the blended mean (svgf: alpha = 0.2; asvgf: ASVGF_ALPHA_MIN) the a-trous
    filters ("mean")."""
    rng = np.random.default_rng(8)
    gbuffer = _gbuffer(rng)
    v_I, CoCg = _signal(rng)
    m1 = rng.uniform(0.5, 1.0, SIZE[::-1])
    moments = np.stack([m1, m1 ** 2 + rng.uniform(0.0, 0.3, m1.shape)], -1)
    s = dataclasses.replace(NO_BOOST, precision="fp32", variance="moments",
                            variance_scale=scale, alpha=0.2, temporal=temporal)
    variance = VariancePass(ctx, ProgramCache(ctx), s)
    pool = harness.allocate(ctx, SIZE, variance)
    assert "T_temporal.v_I" not in variance.inputs  # the moments stand for the signal
    harness.run(pool, variance, {"moments": moments,
                                 "history_length": np.full((*SIZE[::-1], 1), history),
                                 **reference.gbuffer_textures(gbuffer, variance.inputs)})
    expected = np.where(gbuffer["position"][..., 3] > 0,
                        (moments[..., 1] - m1 ** 2) * factor, 0)
    np.testing.assert_allclose(harness.read(pool, "variance")[..., 0], expected, rtol=1e-4,
                               atol=1e-6)
    pool.release()


@pytest.mark.parametrize(("boost", "history"), [(16.0, 4.0), (16.0, 10.0), (16.0, 16.0),
                                                 (16.0, 40.0), (0.0, 4.0), (8.0, 10.0)])
def test_short_history_boosts_the_variance(ctx, boost: float, history: float) -> None:
    """variance_history_boost B: on an n-frame history the estimate times max(1, B / n), so
    a short history (a restart, a light that changes every frame) filters harder; none
    from B frames on, and none at B = 0."""
    rng = np.random.default_rng(12)
    gbuffer = _gbuffer(rng)
    m1 = rng.uniform(0.5, 1.0, SIZE[::-1])
    moments = np.stack([m1, m1 ** 2 + rng.uniform(0.0, 0.3, m1.shape)], -1)
    s = dataclasses.replace(RenderSettings(), precision="fp32", variance="moments",
                            variance_scale="sample", variance_history_boost=boost)
    result = _moment_variance(ctx, s, moments, gbuffer, history)
    expected = np.where(gbuffer["position"][..., 3] > 0,
                        (moments[..., 1] - m1 ** 2) * max(1.0, boost / history), 0)
    np.testing.assert_allclose(result, expected, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("variance_source", ["moments", "t"])
def test_variance_is_scaled_where_the_pixel_moved(ctx, variance_source: str) -> None:
    """variance_motion_scale: the estimate times the scale where the motion vector is not
    zero (a sub-pixel reprojection), as it was elsewhere."""
    rng = np.random.default_rng(9)
    gbuffer = _gbuffer(rng)
    v_I, CoCg = _signal(rng)
    m1 = rng.uniform(0.5, 1.0, SIZE[::-1])
    moments = np.stack([m1, m1 ** 2 + rng.uniform(0.0, 0.3, m1.shape)], -1)
    motion = np.zeros((*SIZE[::-1], 2))
    motion[:, : SIZE[0] // 2] = [0.25, -0.125]  # exact in rg16f
    inputs = {"T_temporal.v_I": v_I, "moments": moments,
              "history_length": np.full((*SIZE[::-1], 1), 8.0),
              **reference.gbuffer_textures(gbuffer)}
    out = []
    for scale, frame_motion in ((1.0, motion), (0.3, motion), (0.3, 0.0 * motion)):
        s = dataclasses.replace(NO_BOOST, precision="fp32", variance=variance_source,
                                variance_motion_scale=scale, alpha_motion=0.0)
        variance = VariancePass(ctx, ProgramCache(ctx), s)
        pool = harness.allocate(ctx, SIZE, variance)
        harness.run(pool, variance, {**{k: inputs[k] for k in variance.inputs
                                        if k != "motion"}, "motion": frame_motion})
        out.append(harness.read(pool, "variance")[..., 0])
        pool.release()
    moved = np.zeros(SIZE[::-1], bool)
    moved[:, : SIZE[0] // 2] = True
    assert (out[0][moved] > 1e-3).sum() > 10
    np.testing.assert_allclose(out[1][moved], 0.3 * out[0][moved], rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(out[1][~moved], out[0][~moved])
    np.testing.assert_array_equal(out[2], out[0])


def test_moment_variance_of_the_mean_uses_alpha_motion_where_the_pixel_moved(ctx) -> None:
    """variance_scale = mean: a moving pixel's blend floor is alpha_motion, so its mean's
    variance is alpha_motion / (2 - alpha_motion) of one sample's once the history is long."""
    rng = np.random.default_rng(10)
    gbuffer = _gbuffer(rng)
    m1 = rng.uniform(0.5, 1.0, SIZE[::-1])
    moments = np.stack([m1, m1 ** 2 + rng.uniform(0.0, 0.3, m1.shape)], -1)
    motion = np.zeros((*SIZE[::-1], 2))
    motion[:, : SIZE[0] // 2] = [0.25, -0.125]
    s = dataclasses.replace(NO_BOOST, precision="fp32", variance="moments",
                            variance_scale="mean", alpha=0.2, alpha_motion=0.6,
                            variance_motion_scale=1.0, temporal="svgf")
    variance = VariancePass(ctx, ProgramCache(ctx), s)
    pool = harness.allocate(ctx, SIZE, variance)
    inputs = {"moments": moments, "motion": motion,
              "history_length": np.full((*SIZE[::-1], 1), 8.0),
              **reference.gbuffer_textures(gbuffer)}
    harness.run(pool, variance, {k: inputs[k] for k in variance.inputs})
    factor = np.where(np.abs(motion).sum(-1) > 0, 0.6 / (2 - 0.6), 0.2 / (2 - 0.2))
    expected = np.where(gbuffer["position"][..., 3] > 0,
                        (moments[..., 1] - m1 ** 2) * factor, 0)
    np.testing.assert_allclose(harness.read(pool, "variance")[..., 0], expected, rtol=1e-4,
                               atol=1e-6)
    pool.release()


@pytest.mark.parametrize("radius", [1, 3])
def test_short_history_uses_the_spatial_estimate_over_its_window(ctx, radius: int) -> None:
    """History < 4 frames: the moments' edge-aware spatial variance over a (2r + 1)^2
    window (variance_fallback_radius; SVGF's 7x7 at 3), boosted by 4 / n; its taps' depth,
    normal and mesh come from the packed edges."""
    rng = np.random.default_rng(11)
    gbuffer = _gbuffer(rng)
    gbuffer["position"][:, 7:, 3] = 2.0  # a second mesh: its taps are left out
    m1 = rng.uniform(0.2, 1.0, SIZE[::-1])
    moments = np.stack([m1, m1 ** 2 + rng.uniform(0.0, 0.3, m1.shape)], -1)
    history = 2.0
    s = dataclasses.replace(NO_BOOST, precision="fp32", variance="moments",
                            variance_scale="sample", variance_fallback_radius=radius)
    result = _moment_variance(ctx, s, moments, gbuffer, history)
    expected = reference.spatial_moment_variance(moments, gbuffer, s.sigma_z, s.sigma_n,
                                                 radius) * (4.0 / history)
    expected = np.where(gbuffer["position"][..., 3] > 0, expected, 0)
    # llvmpipe's pow() and exp() are approximate (test_atrous_step_matches_numpy)
    np.testing.assert_allclose(result, expected, rtol=2e-3, atol=1e-5)


def test_fp16_variance_keeps_its_range_and_precision(ctx) -> None:
    """At fp16 the moments are (mean, deviation) and the variance texture holds the variance's
    fourth root (include/moments.glsl): a variance of 1e6 (past fp16's 65504) and one of 1e-2
    next to a mean of 50 (E[l^2] - E[l]^2 of fp16 values would be all rounding) both come
    through, within 6 x fp16's 2^-10 (the moments' deviation squared, the stored fourth root
    to the fourth power; a conversion to fp16 may truncate)."""
    rng = np.random.default_rng(11)
    gbuffer = _gbuffer(rng)
    h, w = SIZE[::-1]
    mean = np.where(np.arange(w) < w // 2, 50.0, 2000.0) * np.ones((h, 1))
    variance = np.where(np.arange(w) < w // 2, 1e-2, 1e6) * rng.uniform(0.5, 1.0, (h, w))
    s = dataclasses.replace(NO_BOOST, precision="fp16", variance="moments",
                            variance_scale="sample")
    variance_pass = VariancePass(ctx, ProgramCache(ctx), s)
    pool = harness.allocate(ctx, SIZE, variance_pass)
    assert pool.formats["moments"] == "rg16f" and pool.formats["variance"] == "r16f"
    harness.run(pool, variance_pass, {
        "moments": np.stack([mean, mean ** 2 + variance], -1),
        "history_length": np.full((h, w, 1), 8.0), "motion": np.zeros((h, w, 2)),
        **reference.gbuffer_textures(gbuffer, variance_pass.inputs)})
    stored = packing.decode_variance(harness.read(pool, "variance")[..., 0], "fp16")
    pool.release()
    surface = gbuffer["position"][..., 3] > 0
    np.testing.assert_allclose(stored[surface], variance[surface], rtol=6 * 2.0 ** -10)
