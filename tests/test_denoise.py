"""What the denoiser buys, measured against the converged reference (--accumulate).

relMSE = mean((x - ref)^2 / (ref^2 + 0.01)) of the demodulated irradiance over covered
pixels, 48x48. Each encoding is scored against its own converged accumulation, which
isolates what the denoiser loses from what the encoding loses (ALGORITHM.md section 4);
t and sh store the same signal, so they share one accumulation projected two ways. The
references' own noise (256 frames) is about relMSE 0.004, well below the errors checked.
Measured here (llvmpipe, seed 0), relMSE noisy -> denoised after 32 frames, before
issue 12's fixes (older projection default for the first line):
  cornell:   t 0.42 -> 0.08, sh 0.54 -> 0.07, rgb 0.52 -> 0.08 (factors 5-8)
  normalmap: t 0.38 -> 0.51, sh 0.25 -> 0.25, rgb 0.40 -> 6.4
On the normal-mapped floor rgb filtered irradiance that already holds the bumps, and the
luminance stop, opened by one sample's variance, blurred them away. With issue 12's
fixes (variance of the blended mean, spacing 1): normalmap t 0.38 -> 0.070, sh 0.25 ->
0.049, rgb 0.40 -> 0.25.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.metrics import rel_mse
from app.paths import SCENE_DIR
from app.reference import irradiance_with_projection
from app.scene import load_scene
from app.shared import ENCODINGS
from tests.helpers import render_layers

SIZE = {"width": 48, "height": 48}
REFERENCE_FRAMES = 256


@pytest.fixture(scope="module")
def references(ctx) -> dict[str, dict[str, np.ndarray]]:
    """scene -> encoding -> converged irradiance, at pixel centres (jitter off) as the
    denoised frames sample them."""
    out = {}
    for name in ("cornell", "normalmap"):
        scene = load_scene(SCENE_DIR / f"{name}.toml")
        t = render_layers(ctx, scene, accumulate=True, frames=REFERENCE_FRAMES, encoding="t",
                          jitter=False, **SIZE)
        out[name] = {
            "t": t["irradiance"],
            "sh": irradiance_with_projection(t, "sh", "document", scene.settings.chroma),
            "rgb": render_layers(ctx, scene, accumulate=True, frames=REFERENCE_FRAMES,
                                 encoding="rgb", jitter=False, **SIZE)["irradiance"],
        }
    return out


def _errors(ctx, references, name: str, encoding: str) -> tuple[float, float]:
    layers = render_layers(ctx, SCENE_DIR / f"{name}.toml", frames=32, encoding=encoding,
                           **SIZE)
    covered = layers["mesh_id"][..., 0] >= 0
    ref = references[name][encoding][covered]
    return rel_mse(layers["noisy"][covered], ref), rel_mse(layers["irradiance"][covered], ref)


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_denoised_static_scene_is_closer_to_the_reference(ctx, references, encoding) -> None:
    noisy, denoised = _errors(ctx, references, "cornell", encoding)
    assert denoised < noisy / 4, f"{encoding}: noisy {noisy:.4f}, denoised {denoised:.4f}"


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_denoised_normal_mapped_scene_is_closer_to_the_reference(ctx, references,
                                                                 encoding) -> None:
    """Measured noisy -> denoised (32 frames, 48x48): before issue 12's fixes t 0.377 ->
    0.509, sh 0.247 -> 0.249, rgb 0.397 -> 6.38 (the a-trous blurred the bumps away: its
    luminance stop was opened by one sample's variance, not the blend's); now t 0.377 ->
    0.070, sh 0.247 -> 0.049, rgb 0.397 -> 0.247. t still beats rgb 3.5x (it was 12x,
    mostly from rgb's loose stop, and the old test asked for 4x)."""
    noisy, denoised = _errors(ctx, references, "normalmap", encoding)
    print(f"normalmap {encoding}: noisy {noisy:.3f}, denoised {denoised:.3f}")
    assert denoised < 0.75 * noisy, f"{encoding}: noisy {noisy:.3f}, denoised {denoised:.3f}"


def test_directional_encoding_keeps_normal_map_detail(ctx, references) -> None:
    """rgb filters irradiance that holds the bumps, which its edge stops (on geometric
    normals) blur; t filters the direction and projects it on the shading normal.
    Measured (32 frames, 48x48): t 0.029, rgb 0.042 (1.47x). Before luma_stop_own (stop 20)
    t 0.031, rgb 0.092 (2.97x, when this asked for 2.5x): the bound keeps rgb's dark bump
    sides out of their bright neighbours' blur, so rgb gained far more than t did."""
    _, t_error = _errors(ctx, references, "normalmap", "t")
    _, rgb_error = _errors(ctx, references, "normalmap", "rgb")
    assert t_error < rgb_error / 1.25, f"t {t_error:.3f} vs rgb {rgb_error:.3f}"


def test_camera_cut_resets_history(ctx) -> None:
    import dataclasses

    from app.renderer import Renderer

    scene = load_scene(SCENE_DIR / "cornell.toml")
    renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, **SIZE))
    try:
        renderer.run(3)
        assert renderer.read("history_length").max() == 3.0
        renderer.reset_history()
        renderer.render(0.0)
        assert renderer.read("history_length").max() == 1.0
    finally:
        renderer.release()


# The animated scene (camera orbiting, issue 12): 16 denoised frames at 64x64, scored at
# frame 15 (t = 0.5 s) against an rgb fp32 accumulation at that time (2 x 64 frames x 4
# spp). Measured (llvmpipe) noisy -> temporal -> denoised: t 0.153 -> 0.084 -> 0.058, rgb
# 0.153 -> 0.084 -> 0.058 (0.38x; alpha_motion and variance_motion_scale, docs/denoiser.md
# "Motion (this session)"; without them 0.108, 0.70x); before issue 12's fixes the
# denoised image was 1.7x WORSE than its noisy input (t 0.259, rgb 0.263).
ANIMATED = {"width": 64, "height": 64}
ANIMATED_MARGIN = 0.5  # the denoised relMSE must be below 0.5 x the noisy input's


@pytest.fixture(scope="module")
def animated_truth(ctx) -> np.ndarray:
    scene = load_scene(SCENE_DIR / "animated.toml")
    halves = [render_layers(ctx, scene, accumulate=True, time=15 / scene.settings.fps,
                            frames=64, spp=4, encoding="rgb", precision="fp32", seed=seed,
                            **ANIMATED)["irradiance"] for seed in (101, 202)]
    return 0.5 * (halves[0] + halves[1])


@pytest.mark.parametrize("encoding", ["t", "rgb"])
def test_denoised_moving_camera_beats_its_noisy_input(ctx, animated_truth, encoding) -> None:
    layers = render_layers(ctx, SCENE_DIR / "animated.toml", frames=16, encoding=encoding,
                           **ANIMATED)
    covered = layers["mesh_id"][..., 0] >= 0
    ref = animated_truth[covered]
    noisy = rel_mse(layers["noisy"][covered], ref)
    denoised = rel_mse(layers["irradiance"][covered], ref)
    print(f"animated 64x64 {encoding}: noisy {noisy:.4f}, temporal "
          f"{rel_mse(layers['temporal'][covered], ref):.4f}, denoised {denoised:.4f}")
    assert denoised < ANIMATED_MARGIN * noisy, \
        f"{encoding}: noisy {noisy:.4f}, denoised {denoised:.4f}"


def test_clamps_act_on_the_denoiser_never_on_accumulate(ctx) -> None:
    """The firefly clamp and the history clamp live in the temporal pass, which
    --accumulate does not run: its image (and T) is bit-identical with them on, so it stays
    unbiased. On the denoised path they do change the image."""
    scene = load_scene(SCENE_DIR / "cornell.toml")
    small = {"width": 16, "height": 16, "frames": 4}
    on = {"firefly_clamp": 1.0, "history_clamp": 0.5}
    plain = render_layers(ctx, scene, accumulate=True, **small)
    clamped = render_layers(ctx, scene, accumulate=True, **small, **on)
    for layer in ("beauty", "irradiance", "T.v_I", "T.CoCg"):
        np.testing.assert_array_equal(plain[layer], clamped[layer], err_msg=layer)
    plain = render_layers(ctx, scene, **small)
    clamped = render_layers(ctx, scene, **small, **on)
    assert np.abs(plain["irradiance"] - clamped["irradiance"]).max() > 1e-3


@pytest.mark.parametrize("temporal, accumulate", [("asvgf", False), ("svgf", False),
                                                  ("svgf", True)])
def test_reset_renderer_renders_as_a_fresh_one(ctx, temporal: str, accumulate: bool) -> None:
    """After frames at another time and reset_history, the frames are those of a fresh
    renderer (the bench's warm-up): the RNG stream, every history (signal, moments, edges,
    gradients, the lighting's guide) and the running means restart. The dynamic scene moves
    a light and an object, so stale state would show."""
    import dataclasses

    from app.renderer import Renderer

    scene = load_scene(SCENE_DIR / "dynamic.toml")
    settings = dataclasses.replace(scene.settings, width=24, height=24, temporal=temporal)
    names = ("beauty", "irradiance", "history_length", "variance")

    def frames(warmup: int) -> list[dict[str, np.ndarray]]:
        renderer = Renderer(ctx, scene, settings, accumulate=accumulate, jitter=False)
        try:
            renderer.run(warmup, time=0.9)
            renderer.reset_history()
            out = []
            for index in range(3):
                renderer.render(0.5 + index / 30.0)
                layers = renderer.layers()
                out.append({k: layers[k][0] for k in names if k in layers})
            return out
        finally:
            renderer.release()

    fresh, reset = frames(0), frames(2)
    assert len(fresh[0]) == (2 if accumulate else 4)
    for a, b in zip(fresh, reset, strict=True):
        for name in a:
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
