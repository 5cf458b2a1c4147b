"""A-SVGF's temporal gradients (app/passes/gradient.py) on a known change."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app import tmath
from app.passes.gradient import ALPHA, strata
from app.renderer import Renderer
from app.scene import load_scene
from app.shared import ASVGF_ALPHA_MIN, GRADIENT_MIN_HISTORY, GRADIENT_SCALE, GRADIENT_STRATUM
from tests.helpers import write_scene

# The first frame with gradient pixels: frame k reads the history length k that frame
# k - 1 left, and a gradient pixel needs GRADIENT_MIN_HISTORY of it.
FIRST_GRADIENT_FRAME = int(GRADIENT_MIN_HISTORY)

# A floor seen from above (image x = world x), split by a wall at x = 0; over each half a
# small downward quad light. The left one switches off at t = 0.1 s (frame 3 at 30 fps),
# the right one stays; nothing else moves. The wall keeps each light off the other half.
SWITCH_OFF = """
[render]
size = [120, 30]
bounces = 0
fps = 30.0
temporal = "asvgf"
[camera]
position = [0.0, 6.0, 0.001]
target = [0.0, 0.0, 0.0]
fov = 22.0
[materials.grey]
albedo = [0.5, 0.5, 0.5]
[[meshes]]
primitive = "plane"
size = [20.0, 20.0]
material = "grey"
[[meshes]]
primitive = "box"
size = [0.05, 3.0, 20.0]
translate = [0.0, 1.5, 0.0]
material = "grey"
[[lights]]
type = "quad"
corner = [-3.2, 0.6, -0.2]
edge_u = [0.4, 0.0, 0.0]
edge_v = [0.0, 0.0, 0.4]
radiance = [40.0, 40.0, 40.0]
[[lights.keyframes]]
time = 0.0
[[lights.keyframes]]
time = 0.1
radiance = [0.0, 0.0, 0.0]
[[lights]]
type = "quad"
corner = [2.8, 0.6, -0.2]
edge_u = [0.4, 0.0, 0.0]
edge_v = [0.0, 0.0, 0.4]
radiance = [40.0, 40.0, 40.0]
"""


def _alpha(renderer: Renderer) -> np.ndarray:
    """The gradient pass's alpha per stratum, top row first."""
    w, h = strata(renderer.size)
    return renderer.read(ALPHA)[::-1][:h, :w][::-1, :, 0]


def test_a_light_switched_off_gives_alpha_1_where_it_lit_and_the_floor_elsewhere(
        ctx, tmp_path) -> None:
    """Re-shading with last frame's random numbers makes the gradient exact where nothing
    changed: the right half (its light unchanged) gets exactly ASVGF_ALPHA_MIN, the left
    half, lit only by the light that went off, alpha 1; before and after the switch every
    stratum is at the floor (from FIRST_GRADIENT_FRAME on: before it no gradient pixel has
    the history it needs, alpha -1). The temporal pass then restarts the left half's
    history, so that the next frame has no gradient pixel there (alpha -1)."""
    scene = load_scene(write_scene(tmp_path, SWITCH_OFF))
    renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, frames=5), keep={ALPHA})
    try:
        alphas, lengths = [], []
        for frame in range(5):
            renderer.render(frame / 30.0)
            alphas.append(_alpha(renderer))
            lengths.append(renderer.read("history_length")[..., 0])
    finally:
        renderer.release()
    # strata more than the filter's reach (1 + 2 + 4 strata) from the wall at column 20
    left, right = np.s_[:, :12], np.s_[:, 28:]
    assert FIRST_GRADIENT_FRAME < 3
    for frame in range(3):  # no change
        np.testing.assert_array_equal(alphas[frame], ASVGF_ALPHA_MIN
                                      if frame >= FIRST_GRADIENT_FRAME else -1.0)
    switch = alphas[3]
    np.testing.assert_array_equal(switch[right], ASVGF_ALPHA_MIN)
    np.testing.assert_allclose(switch[left], 1.0, atol=1e-6)
    # the left half starts over (history length 1), the right half keeps its frames
    assert lengths[3][:, :30].max() == 1.0 and lengths[3][:, 90:].min() == 4.0
    # the next frame: no change; the left half's 1-frame history has no gradient pixel yet
    np.testing.assert_array_equal(alphas[4][right], ASVGF_ALPHA_MIN)
    np.testing.assert_array_equal(alphas[4][left], -1.0)



def test_gradient_luma_is_the_signals_luma_signed_at_one_pixel_per_stratum(ctx, tmp_path) -> None:
    """The lighting pass's gradient_luma (include/gradient_luma.glsl): its magnitude is the
    luma of the pixel's noisy signal on the geometric normal (tmath.signal_irradiance; that
    signal is stored in fp16, hence the tolerance), its sign bit set at exactly one pixel of
    each stratum whose pixels have GRADIENT_MIN_HISTORY frames, never the same pixel on
    consecutive frames. At the switch the left half goes black: its gradient pixels are -0.0,
    still flagged; the next frame it has none (the switch restarted its history)."""
    scene = load_scene(write_scene(tmp_path, SWITCH_OFF))
    settings = dataclasses.replace(scene.settings, frames=5)
    renderer = Renderer(ctx, scene, settings, keep={"gradient_luma"})
    w, h = strata(renderer.size)
    flagged = []
    history = np.zeros(renderer.size[::-1])  # last frame's history length, as strata
    try:
        for frame in range(5):
            renderer.render(frame / 30.0)
            luma = renderer.read("gradient_luma")[::-1, :, 0]  # bottom row first, as strata
            normal = renderer.read("normal_geometric")[::-1]
            signal = tmath.T(renderer.read("T_noisy.v_I")[::-1],
                             renderer.read("T_noisy.CoCg")[::-1, :, :2])
            expected = tmath.signal_irradiance(
                signal, normal, normal, settings.encoding, settings.projection, settings.chroma,
                sh_irradiance=settings.sh_irradiance) @ tmath.LUMA
            np.testing.assert_allclose(np.abs(luma), expected, rtol=4e-3, atol=1e-4)
            signs = np.signbit(luma)
            per_stratum = signs.reshape(h, GRADIENT_STRATUM, w, GRADIENT_STRATUM).sum(axis=(1, 3))
            # one where the stratum's pixels all had the history (a still camera: their own),
            # none where none had
            enough = (history >= GRADIENT_MIN_HISTORY).reshape(
                h, GRADIENT_STRATUM, w, GRADIENT_STRATUM)
            assert frame > 0 or not enough.any()
            np.testing.assert_array_equal(per_stratum[enough.all(axis=(1, 3))], 1)
            np.testing.assert_array_equal(per_stratum[~enough.any(axis=(1, 3))], 0)
            assert (history[signs] >= GRADIENT_MIN_HISTORY).all()
            history = renderer.read("history_length")[::-1, :, 0]
            flagged.append(signs)
            if frame == 3:  # the switch
                assert (luma[:, :30] == 0.0).all() and signs[:, :30].sum() == 10 * h
    finally:
        renderer.release()
    assert not any((a & b).any() for a, b in zip(flagged, flagged[1:], strict=False))
    # the switch (frame 3) restarted the left half's history: no gradient pixel there at 4
    assert (luma[:, :30] == 0.0).all() and signs[:, :30].sum() == 0
    assert sum(f[:, 90:].sum() for f in flagged) == 3 * 10 * h  # frames 2-4, 10 strata wide


# SWITCH_OFF's left light dims by 2.5% at t = 0.2 s (frame 6) instead of switching off.
DIMMED = SWITCH_OFF.replace("time = 0.1\nradiance = [0.0, 0.0, 0.0]",
                            "time = 0.2\nradiance = [39.0, 39.0, 39.0]")


@pytest.mark.parametrize("rescale", ["gradient", "none"])
def test_a_dimmed_light_rescales_the_history_by_its_ratio(ctx, tmp_path, rescale: str) -> None:
    """history_rescale: the gradient pass's second channel is the strata's luma ratio now /
    before, 39/40 where only the dimmed light lit (the same random numbers: the re-shade is
    exactly 0.975 of last frame's sample) and exactly 1 where nothing changed; its alpha is
    GRADIENT_SCALE x 0.025. The temporal pass then blends the history times that ratio
    (gradient) or as it is (none): mix(r x history, sample, max(1/n, alpha))."""
    assert "time = 0.2" in DIMMED
    scene = load_scene(write_scene(tmp_path, DIMMED))
    settings = dataclasses.replace(scene.settings, frames=7, history_rescale=rescale)
    renderer = Renderer(ctx, scene, settings, keep={ALPHA})
    try:
        for frame in range(7):
            renderer.render(frame / 30.0)
            if frame == 5:
                history = renderer.read("T_temporal.v_I")
                length = renderer.read("history_length")[..., 0]
        w, h = strata(renderer.size)
        alpha_ratio = renderer.read(ALPHA)[::-1][:h, :w][::-1]
        sample = renderer.read("T_noisy.v_I")
        blended = renderer.read("T_temporal.v_I")
    finally:
        renderer.release()
    left, right = np.s_[:, :12], np.s_[:, 28:]  # strata beyond the filter's reach of the wall
    alpha, ratio = alpha_ratio[..., 0], alpha_ratio[..., 1]
    np.testing.assert_allclose(ratio[left], 39.0 / 40.0, atol=2e-3)  # fp16 lumas
    np.testing.assert_array_equal(ratio[right], 1.0)
    # fp16 lumas: 2^-12 of each, 2% of a 2.5% change
    np.testing.assert_allclose(alpha[left], GRADIENT_SCALE * (1.0 - 39.0 / 40.0), rtol=0.05)
    np.testing.assert_array_equal(alpha[right], ASVGF_ALPHA_MIN)
    # per pixel (the strata tile the 120x30 image exactly), on a still camera: each pixel's
    # history is its own; the left strata's pixels
    def per_pixel(strata_map: np.ndarray) -> np.ndarray:
        return np.repeat(np.repeat(strata_map, GRADIENT_STRATUM, 0), GRADIENT_STRATUM, 1)

    pixels = np.s_[:, :12 * GRADIENT_STRATUM]
    assert (length[pixels] == 6.0).all()
    a = np.maximum(1.0 / (length + 1.0), per_pixel(alpha))[pixels][..., None]
    r = per_pixel(ratio)[pixels][..., None] if rescale == "gradient" else 1.0
    expected = (1.0 - a) * r * history[pixels] + a * sample[pixels]
    np.testing.assert_allclose(blended[pixels], expected, rtol=2e-3, atol=1e-3)  # fp16 T
