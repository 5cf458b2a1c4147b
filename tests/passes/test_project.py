"""The projection pass: the EXR's per-stage layers (noisy, temporal, denoised) come from
the GPU and agree with the numpy mirror (tmath.signal_irradiance) for every encoding and
projection; the pass runs when the layers are read, not in the frame."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app import tmath
from app.passes.project import ProjectPass
from app.paths import SCENE_DIR
from app.renderer import Renderer
from app.scene import load_scene
from app.shared import PROJECTIONS

# The normal-mapped scene: shading and geometric normals differ, which the hemisphere
# projection tells apart; an area light and a sky.
SCENE = SCENE_DIR / "normalmap.toml"
CASES = ([("t", projection, "fp16") for projection in PROJECTIONS]
         + [("sh", "document", "fp16"), ("rgb", "document", "fp16"), ("t", "hemisphere", "fp32")])


def _mirror(renderer: Renderer, name: str, encoding: str, projection: str) -> np.ndarray:
    """The numpy projection of a stored signal in physical units, in float64."""
    v_I = renderer.read(f"{name}.v_I").astype(np.float64) / renderer.exposure
    h, w = v_I.shape[:2]
    CoCg = (renderer.read(f"{name}.CoCg").astype(np.float64) / renderer.exposure
            if encoding != "rgb" else np.zeros((h, w, 2)))
    normal, geometric = renderer.read("normal_shading")[..., :3], renderer.read(
        "normal_geometric")[..., :3]
    return tmath.signal_irradiance(tmath.T(v_I, CoCg), normal, geometric, encoding,
                                   projection, renderer.settings.chroma,
                                   sh_irradiance=renderer.settings.sh_irradiance)


@pytest.mark.parametrize(("encoding", "projection", "precision"), CASES)
def test_stage_layers_agree_with_the_numpy_mirror(ctx, encoding: str, projection: str,
                                                   precision: str) -> None:
    """Both project the same stored (fp16 or fp32) values; the shader evaluates in fp32
    what numpy evaluates in fp64, so they agree to fp32 rounding (measured: 6e-8
    relative)."""
    scene = load_scene(SCENE)
    settings = dataclasses.replace(scene.settings, width=32, height=32, frames=2,
                                   encoding=encoding, projection=projection,
                                   precision=precision)
    renderer = Renderer(ctx, scene, settings)
    try:
        renderer.run(settings.frames)
        layers = {name: pixels for name, (pixels, _) in renderer.layers().items()}
        assert not any(isinstance(p, ProjectPass) for p in renderer.passes)
        assert "project" not in renderer.timers.median_ms()
        stages = {"noisy": "T_noisy", "temporal": "T_temporal", "denoised": renderer.t_source}
        for layer, name in stages.items():
            mirror = _mirror(renderer, name, encoding, projection)
            assert mirror.max() > 0.0, layer
            np.testing.assert_allclose(layers[layer], mirror, rtol=1e-6,
                                       atol=1e-6 * mirror.max(), err_msg=layer)
        # The resolve projects in physical units too: its beauty is albedo / pi times the
        # irradiance layer (the denoised signal's projection) plus emission.
        covered = layers["mesh_id"][..., 0] >= 0
        expected = (layers["albedo"] / np.pi * layers["irradiance"]
                    + renderer.read("emission")[..., :3])
        # (the beauty is stored in the signal's precision: fp16 rounds to the nearest)
        rtol = 2.0 ** -11 if precision == "fp16" else 1e-5
        np.testing.assert_allclose(layers["beauty"][covered], expected[covered], rtol=rtol,
                                   atol=1e-6 * expected.max())
    finally:
        renderer.release()


@pytest.mark.parametrize("projection", ["document", "hemisphere_ring"])
def test_the_image_does_not_depend_on_the_pre_exposure(ctx, projection: str) -> None:
    """The pre-exposure only keeps fp16 in range: the resolve divides it out before it
    projects, so even the document's +1e-3 acts on physical light (fp32 storage, so that
    only float rounding differs)."""
    scene = load_scene(SCENE)
    images = []
    for exposure in (None, 1.0, 1e-3):
        settings = dataclasses.replace(scene.settings, width=32, height=32, frames=1,
                                       denoise="none", precision="fp32",
                                       projection=projection, exposure=exposure)
        renderer = Renderer(ctx, scene, settings)
        try:
            renderer.run(1)
            images.append(renderer.irradiance())
        finally:
            renderer.release()
    for image in images[1:]:
        np.testing.assert_allclose(image, images[0], rtol=1e-4, atol=1e-6 * images[0].max())
