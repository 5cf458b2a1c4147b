"""The primary hit's hemisphere strategies (--sampling; shaders/include/primary_sampling.glsl,
ALGORITHM.md section 6), on the real shader through a test kernel: the numpy mirror
(app/sampling.py) is what it computes, each pdf integrates to 1 over the sphere, and the
directions it draws are distributed as its pdf says (chi-square); and the shipped scenes
converge to cosine's image with each strategy."""

from __future__ import annotations

import dataclasses
import math
from statistics import NormalDist

import numpy as np
import pytest

from app import sampling
from app.passes.gradient import ALPHA, strata
from app.passes.lighting import LightingPass
from app.paths import SCENE_DIR
from app.renderer import Renderer
from app.scene import load_scene
from app.shared import (
    ASVGF_ALPHA_MIN,
    GRADIENT_MIN_HISTORY,
    GUIDED_SAMPLINGS,
    LUMA,
    SAMPLING_DEFENSIVE,
    SAMPLING_GUIDE_PRIOR,
    SAMPLING_KAPPA_MAX,
    SAMPLING_UNIFORM_SHARE,
    SAMPLINGS,
)
from tests.helpers import write_scene
from tests.passes.test_gradient import SWITCH_OFF
from tests.passes.test_lighting import TEST_SCENES

NG = np.array([0.0, 0.0, 1.0])


def _tilted(degrees: float) -> np.ndarray:
    """A unit vector `degrees` from NG, towards +x and a little +y."""
    t = math.radians(degrees)
    d = np.array([math.sin(t) * 0.8, math.sin(t) * 0.6, math.cos(t)])
    return d / np.linalg.norm(d)


# Guides as the lighting pass fits them, from a mean (v, Y) of n samples with mean square
# m2: none (cosine), a weak lobe, a strong lobe 70 degrees from Ng (a part of it below the
# horizon), one whose kappa is clamped (R = 0.9999), and one whose |v| is all noise.
GUIDE_TS = {
    "none": (np.zeros(4), 0.0, 1.0),
    "weak": (np.array([*(0.3 * _tilted(40.0)), 1.0]), 0.0, 1.0),
    "tilted": (np.array([*(0.95 * _tilted(70.0)), 1.0]), 2.0, 20.0),  # R = 0.9
    "clamped": (np.array([*(0.9999 * _tilted(10.0)), 1.0]), 0.0, 1.0),
    "noise": (np.array([*(0.5 * _tilted(30.0)), 1.0]), 2.0, 8.0),  # |v|^2 = m2 / n
}
# Histograms as the lighting pass fits them, from bins' means (16) of n samples whose mean
# y^2 is m2, at a pixel of shading normal N: none (cosine), every sample in one bin of the
# outer ring with y = 3 (n_eff = n), one sample in 48 with y = 144 in it (the same mean,
# n_eff = 3: the prior's), a spread of every bin, one with negative means (next-event
# samples under the horizon with --sampling-guide all), which count as 0, and the last two
# where N leans 10 degrees from Ng (the uniform share mixed in; cosine with it).
_SPREAD = np.random.default_rng(5).random(sampling.GUIDE_BINS) ** 3
HISTOGRAM_TS = {
    "none": (np.zeros(sampling.GUIDE_BINS), 0.0, 1.0, NG),
    "one_bin": (np.eye(sampling.GUIDE_BINS)[13] * 3.0, 9.0, 144.0, NG),
    "one_bin_rare": (np.eye(sampling.GUIDE_BINS)[13] * 3.0, 3.0 * 144.0, 144.0, NG),
    "spread": (_SPREAD, 1.5 * _SPREAD.sum() ** 2, 60.0, NG),
    "negative": (_SPREAD - 0.3, 1.5 * _SPREAD.sum() ** 2, 60.0, NG),
    "spread_tilted": (_SPREAD, 1.5 * _SPREAD.sum() ** 2, 60.0, _tilted(10.0)),
    "none_tilted": (np.zeros(sampling.GUIDE_BINS), 0.0, 1.0, _tilted(10.0)),
}
CASES = [("cosine", "none"), ("uniform", "none"),
         *(("guided", name) for name in GUIDE_TS),
         *(("guided_histogram", name) for name in HISTOGRAM_TS)]


def numpy_guide(which: str, name: str) -> sampling.Guide | sampling.HistogramGuide:
    """The numpy mirror's guide for a case."""
    if which == "guided_histogram":
        bins, m2, n, shading = HISTOGRAM_TS[name]
        return dataclasses.replace(sampling.guide_from_bins(bins, m2, n),
                                   uniform_share=sampling.guide_uniform_share(shading, NG))
    return sampling.guide_from_mean(*GUIDE_TS[name])


def _axis(g: sampling.Guide | sampling.HistogramGuide) -> np.ndarray:
    """Where a case's density is concentrated: the lobe's axis, else Ng."""
    return g.axis if isinstance(g, sampling.Guide) and g.lobe > 0 else NG


def run_kernel(ctx, programs, which: str, name: str, u: np.ndarray,
               dirs: np.ndarray) -> dict[str, np.ndarray]:
    """The shader's directions for u (n, 3), their pdf, the pdf at dirs (n, 3), and the
    guide it fitted to case `name`: guided's (mean, m2, samples) lobe, guided_histogram's
    (means, samples) bin probabilities (n >= 16) and the bin of each of dirs."""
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
        if which == "guided_histogram":
            bins, program["u_moment"], program["u_samples"], shading = HISTOGRAM_TS[name]
            program["u_bins"] = tuple(float(x) for x in bins)  # column-major: bin order
            program["u_shading"] = tuple(float(x) for x in shading)
        elif which == "guided":
            t = GUIDE_TS[name]
            program["u_T"] = tuple(float(x) for x in t[0])
            program["u_moment"], program["u_samples"] = t[1], t[2]
        program.run((n + 63) // 64)
        ctx.memory_barrier()
        out = np.frombuffer(result.read(), np.float32).reshape(n, 3, 4).astype(np.float64)
    finally:
        source.release()
        result.release()
    common = {"dir": out[:, 0, :3], "pdf": out[:, 0, 3], "pdf_at": out[:, 1, 0]}
    if which == "guided_histogram":
        return {**common, "p": out[:sampling.GUIDE_BINS, 1, 1], "bin_at": out[:, 2, 0]}
    return {**common, "lobe": out[0, 1, 1], "axis": out[0, 2, :3], "kappa": out[0, 2, 3]}


def _sphere_grid(axis: np.ndarray, nz: int, nphi: int) -> tuple[np.ndarray, float]:
    """Midpoints of a (cos, phi) grid around `axis`: directions and each cell's solid angle."""
    z = -1.0 + (np.arange(nz) + 0.5) * (2.0 / nz)
    phi = (np.arange(nphi) + 0.5) * (2 * np.pi / nphi)
    zz, pp = np.meshgrid(z, phi, indexing="ij")
    s = np.sqrt(1 - zz ** 2)
    local = np.stack([s * np.cos(pp), s * np.sin(pp), zz], -1).reshape(-1, 3)
    return local @ sampling.basis_around(axis).T, (2.0 / nz) * (2 * np.pi / nphi)


def test_guide_fit_is_the_stated_estimator(ctx, programs) -> None:
    """R = sqrt(|v|^2 - m2/n) / Y, kappa = R (3 - R^2) / (1 - R^2) clamped, lobe weight
    R (1 - defensive), axis v/|v|; no lobe where |v| is noise alone."""
    u = np.full((1, 3), 0.5)
    for name, t in GUIDE_TS.items():
        out = run_kernel(ctx, programs, "guided", name, u, np.array([NG]))
        expected = sampling.guide_from_mean(*t)
        assert out["lobe"] == pytest.approx(expected.lobe, rel=1e-5, abs=1e-7), name
        assert out["kappa"] == pytest.approx(expected.kappa, rel=1e-4, abs=1e-7), name
        if expected.lobe > 0:
            np.testing.assert_allclose(out["axis"], expected.axis, atol=1e-6)
    r = math.sqrt(0.95 ** 2 - 2.0 / 20.0)
    assert sampling.guide_from_mean(*GUIDE_TS["tilted"]).kappa == pytest.approx(
        r * (3 - r * r) / (1 - r * r))
    assert sampling.guide_from_mean(*GUIDE_TS["clamped"]).kappa == SAMPLING_KAPPA_MAX
    assert sampling.guide_from_mean(*GUIDE_TS["noise"]).lobe == 0.0


def test_histogram_fit_is_the_stated_estimator(ctx, programs) -> None:
    """The bins' probabilities: the shares max(mean, 0) / sum weighted by n_eff / (n_eff +
    prior) of 1 - defensive, the rest even (cosine), n_eff = min(n Y^2 / m2, n); cosine's
    1/16 without a positive mean; and the shader's bin of a direction is numpy's."""
    rng = np.random.default_rng(4)
    dirs = rng.normal(size=(4000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    dirs = dirs[dirs @ NG > 1e-3]
    for name in HISTOGRAM_TS:
        out = run_kernel(ctx, programs, "guided_histogram", name, np.full((len(dirs), 3), 0.5),
                         dirs)
        expected = numpy_guide("guided_histogram", name).p
        np.testing.assert_allclose(out["p"], expected, rtol=1e-5, atol=1e-7, err_msg=name)
        assert expected.sum() == pytest.approx(1.0)
        assert (expected >= SAMPLING_DEFENSIVE / sampling.GUIDE_BINS - 1e-12).all()
        np.testing.assert_array_equal(out["bin_at"], sampling.guide_bin(dirs, NG))
    np.testing.assert_allclose(numpy_guide("guided_histogram", "none").p, 1 / 16)
    assert numpy_guide("guided_histogram", "spread").uniform_share == 0.0
    assert numpy_guide("guided_histogram", "spread_tilted").uniform_share == \
        SAMPLING_UNIFORM_SHARE
    for name, evidence in (("one_bin", 144.0), ("one_bin_rare", 3.0)):
        learned = (1 - SAMPLING_DEFENSIVE) * evidence / (evidence + SAMPLING_GUIDE_PRIOR)
        p = numpy_guide("guided_histogram", name).p
        assert p[13] == pytest.approx(learned + (1 - learned) / 16), name
        assert p[0] == pytest.approx((1 - learned) / 16), name


@pytest.mark.parametrize(("which", "guide"), CASES)
def test_shader_is_its_numpy_mirror(ctx, programs, which, guide) -> None:
    """Directions for the same uniform numbers, and pdfs, agree to fp32 rounding."""
    rng = np.random.default_rng(3)
    u = rng.random((4000, 3))
    dirs = rng.normal(size=(4000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    out = run_kernel(ctx, programs, which, guide, u, dirs)
    g = numpy_guide(which, guide)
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
    g = numpy_guide(which, guide)
    dirs, cell = _sphere_grid(_axis(g), 2048, 128)
    out = run_kernel(ctx, programs, which, guide, np.zeros((len(dirs), 3)), dirs)
    assert float(out["pdf_at"].sum() * cell) == pytest.approx(1.0, abs=1e-3)
    below = dirs @ NG < 0
    if not isinstance(g, sampling.Guide) or g.lobe == 0.0:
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
    g = numpy_guide(which, guide)
    axis = _axis(g)
    out = run_kernel(ctx, programs, which, guide,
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


# --- Unbiasedness: every strategy converges to cosine's image -------------------------
UNBIASED_SCENES = ("cornell", "animated", "sponza")  # area light + 2 bounces; sun + sky
UNBIASED = {"width": 32, "height": 32, "spp": 2, "precision": "fp32"}
# Frames of the per-pixel test (rgb) and of the converged image's mean (t).
PIXEL_FRAMES, MEAN_FRAMES = 512, 128
# Every strategy, and guided with the guide of all of T's samples (--sampling-guide all):
# (sampling, sampling_guide) -> its seed (independent renders).
VARIANTS = {**{(which, "hemisphere"): seed for seed, which in enumerate(SAMPLINGS, 1)},
            ("guided", "all"): len(SAMPLINGS) + 1}
COSINE = ("cosine", "hemisphere")


def _accumulate(ctx, scene, variant: tuple[str, str], encoding: str, frames_count: int
                ) -> tuple[np.ndarray, dict]:
    """Each frame's noisy signal (frames, H, W, 4), physical units, and the converged
    layers of --accumulate (pixel centres)."""
    which, guide = variant
    settings = dataclasses.replace(scene.settings, **UNBIASED, sampling=which,
                                   sampling_guide=guide, encoding=encoding,
                                   seed=VARIANTS[variant], frames=frames_count)
    renderer = Renderer(ctx, scene, settings, accumulate=True, jitter=False)
    frames: list[np.ndarray] = []
    try:
        renderer.run(settings.frames, time=0.0, on_frame=lambda _: frames.append(
            renderer.read("T_noisy.v_I") / renderer.exposure))
        return np.array(frames, np.float64), {k: v for k, (v, _) in renderer.layers().items()}
    finally:
        renderer.release()


@pytest.mark.parametrize("name", UNBIASED_SCENES)
def test_every_sampling_converges_to_cosines_image(ctx, name) -> None:
    """Per pixel (rgb, whose per-frame signal is the irradiance estimate itself, linear):
    the difference of the frames' mean luma to cosine's over its standard error (Welch) has
    mean 0 within 4 / sqrt(pixels), and no pixel is significant at alpha = 0.01 after
    Sidak's correction for the pixel count (as mitsuba3's tests do). For t: the converged
    image (--accumulate's irradiance, the projection of the mean T) has a mean within 0.5%
    of cosine's. Measured (32x32, 2 spp): max |z| 3.3-3.8 at 512 frames, image means within
    0.12%. At 256 frames one Sponza pixel reached |z| = 4.74 (guided, seed 3) against a limit
    of 4.42, and 3.78 at 512: a fluctuation (a bias's z grows with the frames), from the
    heavy tail of sunlit bounce samples, which makes the z's tails heavier than normal
    while the frames are few."""
    scene = load_scene(SCENE_DIR / f"{name}.toml")
    runs = {variant: _accumulate(ctx, scene, variant, "rgb", PIXEL_FRAMES)
            for variant in VARIANTS}
    surface = runs[COSINE][1]["mesh_id"][..., 0] >= 0
    luma = {variant: frames[..., :3][:, surface] @ np.asarray(LUMA)
            for variant, (frames, _) in runs.items()}
    n = len(luma[COSINE])
    others = [variant for variant in VARIANTS if variant != COSINE]
    for which in others:
        a, b = luma[which], luma[COSINE]
        error = np.sqrt(a.var(0, ddof=1) / n + b.var(0, ddof=1) / n)
        assert (error > 0).mean() > 0.9, which  # lit pixels
        z = (a.mean(0) - b.mean(0))[error > 0] / error[error > 0]
        assert abs(z.mean()) < 4 / math.sqrt(z.size), (which, z.mean())
        alpha = 1 - (1 - 0.01) ** (1 / z.size)
        limit = NormalDist().inv_cdf(1 - alpha / 2)
        assert np.abs(z).max() < limit, (which, np.abs(z).max(), limit)
    means = {variant: _accumulate(ctx, scene, variant, "t", MEAN_FRAMES)[1]["irradiance"][
        surface].mean() for variant in VARIANTS}
    for which in others:
        assert means[which] == pytest.approx(means[COSINE], rel=5e-3), which


@pytest.mark.parametrize("which", GUIDED_SAMPLINGS)
@pytest.mark.parametrize("guide", ("hemisphere", "all"))
def test_the_guide_holds_next_event_estimation_only_with_sampling_guide_all(
        ctx, which, guide) -> None:
    """A plane under a constant sky and a sun 53 degrees from its normal: the hemisphere
    rays see the sky alone, so guided's guide of their samples has the mean of a cosine
    lobe, Y = pi L and v = (2/3) Y along the normal, and guided_histogram's bins pi L / 16
    each (the bins' cosine measures are equal); with --sampling-guide all the sun's
    next-event samples join it, adding E cos to Y and E cos along the sun (the shadow ray
    always reaches it), or to the sun's bin."""
    scene = load_scene(TEST_SCENES / "sunlit_plane.toml")
    settings = dataclasses.replace(scene.settings, sampling=which, sampling_guide=guide,
                                   spp=4)
    renderer = Renderer(ctx, scene, settings)
    try:
        assert renderer.plan.lighting_defines["GUIDE_NEE"] == (guide == "all")
        renderer.run(32)
        surface = renderer.read("position")[..., 3] > 0
        if which == "guided":
            mean = renderer.read("sampling_guide")[surface]
        else:
            mean = np.concatenate([renderer.read(f"sampling_guide_bins{i}")[surface]
                                   for i in range(4)], -1)
        exposure = renderer.exposure
    finally:
        renderer.release()
    sky = math.pi * 0.2 * exposure
    sun_direction = np.array([0.8, 0.6, 0.0])
    ng = np.array([0.0, 1.0, 0.0])
    sun = 5.0 * sun_direction @ ng * exposure if guide == "all" else 0.0
    if which == "guided":
        wanted = np.array([0.0, 2.0 / 3.0 * sky, 0.0, sky]) + sun * np.array([*sun_direction,
                                                                               1.0])
        atol = 0.02 * wanted[3]
    else:
        # The sun's disc lies on the edge of two sectors: its share goes to the bins of
        # the directions within its angular radius, the others hold the sky's alone.
        radius = math.radians(scene.sun.angular_radius_deg)
        phi = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
        edge = np.stack([math.sin(radius) * np.cos(phi), math.sin(radius) * np.sin(phi),
                         np.full(64, math.cos(radius))], -1) @ sampling.basis_around(
            sun_direction).T
        sun_bins = np.unique(sampling.guide_bin(np.vstack([edge, sun_direction]), ng))
        found = mean.mean(axis=0)
        assert found.sum() == pytest.approx(sky + sun, rel=0.02)
        assert found[sun_bins].sum() == pytest.approx(
            sun + sky * len(sun_bins) / sampling.GUIDE_BINS, rel=0.02)
        others = np.setdiff1d(np.arange(sampling.GUIDE_BINS), sun_bins)
        mean, wanted = found[None, others], np.full(len(others), sky / sampling.GUIDE_BINS)
        # a bin's samples are a binomial share of 32 x 4 x 256 (2.2% deviation)
        atol = 0.1 * sky / sampling.GUIDE_BINS
    # 32 frames x 4 samples per pixel, averaged over the pixels
    np.testing.assert_allclose(mean.mean(axis=0), wanted, atol=atol)


@pytest.mark.parametrize("which", GUIDED_SAMPLINGS)
def test_guided_keeps_asvgf_gradients_exact_where_nothing_changed(ctx, tmp_path, which
                                                                  ) -> None:
    """A-SVGF's gradient pixels re-shade with last frame's random numbers; under a guide they
    and next frame's gradient pixels sample unguided, so on a still scene the re-shade is
    last frame's sample exactly and every stratum's alpha is the floor (a guide that moved
    between the two frames would move their directions). The switch-off scene of
    tests/passes/test_gradient.py with a sky, so that there are hemisphere rays, before the
    switch (five frames at 60 fps, from the third on: before it no gradient pixel has the
    history of GRADIENT_MIN_HISTORY frames it needs)."""
    text = SWITCH_OFF + '[sky]\ntype = "constant"\nradiance = [0.3, 0.3, 0.3]\n'
    scene = load_scene(write_scene(tmp_path, text))
    renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, sampling=which),
                        keep={ALPHA})  # read after each frame
    try:
        assert renderer.plan.lighting_defines["SAMPLING"] == SAMPLINGS.index(which)
        alphas = []
        for frame in range(5):
            renderer.render(frame / 60.0)
            w, h = strata(renderer.size)
            alphas.append(renderer.read(ALPHA)[::-1][:h, :w, 0])
        guide_frames = renderer.read("sampling_guide_surface")[..., 3]
    finally:
        renderer.release()
    assert guide_frames.max() == 5.0  # the guide was there to be used
    for alpha in alphas[int(GRADIENT_MIN_HISTORY):]:
        np.testing.assert_array_equal(alpha, ASVGF_ALPHA_MIN)


@pytest.mark.parametrize("which", GUIDED_SAMPLINGS)
def test_guided_in_chunks_keeps_its_guide_and_mean(ctx, monkeypatch, which) -> None:
    """Where a frame's samples take several dispatches (llvmpipe's loop budget; forced here:
    chunks of 3 of 16), every dispatch is guided by last frame's guide and the first one's
    samples extend it: the guide keeps its frames, and the last frame's mean irradiance is
    the single dispatch's within noise (3%, as tests/passes/test_sample_budget.py)."""
    scene = load_scene(SCENE_DIR / "cornell.toml")
    settings = dict(width=32, height=32, spp=16, frames=4, denoise="none", encoding="rgb",
                    sampling=which)

    def last_frame() -> tuple[np.ndarray, np.ndarray, int]:
        renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, **settings))
        try:
            renderer.run(settings["frames"])
            return (renderer.irradiance()[..., :3],
                    renderer.read("sampling_guide_surface")[..., 3], renderer.lighting.chunks)
        finally:
            renderer.release()

    single, single_frames, chunks = last_frame()
    assert chunks == 1
    original = LightingPass.__init__

    def small_chunks(self, *args, **kwargs) -> None:
        original(self, *args, **kwargs)
        self.chunk_samples = 3

    monkeypatch.setattr(LightingPass, "__init__", small_chunks)
    chunked, chunked_frames, chunks = last_frame()
    assert chunks == 6
    np.testing.assert_array_equal(chunked_frames, single_frames)
    assert single_frames.max() == 4.0
    assert chunked.mean() == pytest.approx(single.mean(), rel=0.03)
    assert np.mean(chunked != single) > 0.5
