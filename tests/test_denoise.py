"""What the denoiser buys, measured against the converged reference (--accumulate).

relMSE = mean((x - ref)^2 / (ref^2 + 0.01)) of the demodulated irradiance over covered
pixels, 48x48. Each encoding is scored against its own converged accumulation, which
isolates what the denoiser loses from what the encoding loses (ALGORITHM.md section 4);
t and sh store the same signal, so they share one accumulation projected two ways. The
references' own noise (256 frames) is about relMSE 0.004, well below the errors checked.
Measured here (llvmpipe, seed 0), relMSE noisy -> denoised after 32 frames:
  cornell:   t 0.42 -> 0.08, sh 0.54 -> 0.07, rgb 0.52 -> 0.08 (factors 5-8)
  normalmap: t 0.94 -> 0.57, sh 0.25 -> 0.26, rgb 0.43 -> 6.1
On the normal-mapped floor rgb filters irradiance that already holds the bumps, so the
edge-stopping (on geometric normals) blurs them away; t and sh filter the directional
signal and re-project it on the shading normal at resolve.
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
            "sh": irradiance_with_projection(t, "sh", "document"),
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


def test_directional_encoding_keeps_normal_map_detail(ctx, references) -> None:
    _, t_error = _errors(ctx, references, "normalmap", "t")
    rgb_noisy, rgb_error = _errors(ctx, references, "normalmap", "rgb")
    assert t_error < rgb_error / 4, f"t {t_error:.3f} vs rgb {rgb_error:.3f}"
    assert rgb_error > rgb_noisy, "rgb's blur of the bumps costs more than its noise"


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
