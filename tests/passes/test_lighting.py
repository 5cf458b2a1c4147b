"""The lighting pass: seeded determinism, fp16 safety for bright light, and only the work
the scene calls for."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from app.paths import SCENE_DIR
from app.renderer import Renderer
from app.scene import load_scene
from tests.helpers import render_layers, write_scene

CORNELL = SCENE_DIR / "cornell.toml"


def test_same_seed_same_image_other_seed_other_image(ctx) -> None:
    a = render_layers(ctx, CORNELL, width=32, height=32, seed=3)["T.v_I"]
    b = render_layers(ctx, CORNELL, width=32, height=32, seed=3)["T.v_I"]
    c = render_layers(ctx, CORNELL, width=32, height=32, seed=4)["T.v_I"]
    np.testing.assert_array_equal(a, b)
    assert np.mean(a != c) > 0.5


def _sun_scene(tmp_path, irradiance: float) -> str:
    return write_scene(tmp_path, f"""
[render]
size = [16, 16]
bounces = 0
[camera]
position = [0.0, 3.0, 0.001]
target = [0.0, 0.0, 0.0]
fov = 30.0
[materials.grey]
albedo = [0.5, 0.5, 0.5]
[[meshes]]
primitive = "plane"
size = [6.0, 6.0]
material = "grey"
[sun]
direction = [0.0, 1.0, 0.0]
irradiance = [{irradiance}, {irradiance}, {irradiance}]
""")


@pytest.mark.parametrize("precision", ["fp16", "fp32"])
def test_sun_of_1e5_stays_finite_and_unclipped(ctx, tmp_path, precision: str) -> None:
    layers = render_layers(ctx, _sun_scene(tmp_path, 1e5), precision=precision)
    for name in ("T.v_I", "T.CoCg", "irradiance", "beauty"):
        assert np.isfinite(layers[name]).all(), name
    # Straight overhead sun on a plane: E = 1e5 * cos(<= 0.27 deg) for every pixel.
    expected = 1e5 * math.cos(math.radians(0.27))
    np.testing.assert_allclose(layers["irradiance"], expected, rtol=2e-3)


def test_pixels_without_surface_hold_zero_T(ctx, tmp_path) -> None:
    path = _sun_scene(tmp_path, 1.0)
    path.write_text(path.read_text().replace("size = [6.0, 6.0]", "size = [0.5, 0.5]"))
    layers = render_layers(ctx, path)
    empty = layers["mesh_id"][..., 0] < 0
    assert 0.2 < empty.mean() < 0.95
    assert (layers["T.v_I"][empty] == 0).all() and (layers["T.CoCg"][empty] == 0).all()


def _rays(ctx, scene, **changes) -> int:
    settings = dataclasses.replace(scene.settings, width=32, height=32, **changes)
    renderer = Renderer(ctx, scene, settings)
    try:
        renderer.run(1)
        return renderer.stats.rays
    finally:
        renderer.release()


def test_bounces_cost_rays_only_when_asked_for(ctx) -> None:
    """bounces = 0 compiles out the hemisphere rays: one shadow ray per covered pixel."""
    scene = load_scene(CORNELL)
    direct = _rays(ctx, scene, bounces=0)
    assert direct <= 32 * 32
    one, two = _rays(ctx, scene, bounces=1), _rays(ctx, scene, bounces=2)
    assert direct < one < two


SETTINGS_THAT_CHANGE_THE_IMAGE = {"spp": 2, "bounces": 0, "seed": 9, "projection": "hemisphere",
                                  "precision": "fp32", "exposure": 1e-6}


@pytest.mark.parametrize("name", sorted(SETTINGS_THAT_CHANGE_THE_IMAGE))
def test_every_setting_reaches_the_shaders(ctx, name: str) -> None:
    """No setting is parsed and then ignored (Falcor's unused VarianceEpsilon)."""
    scene = load_scene(SCENE_DIR / "normalmap.toml")
    base = render_layers(ctx, scene, width=24, height=24)
    changed = render_layers(ctx, scene, width=24, height=24,
                            **{name: SETTINGS_THAT_CHANGE_THE_IMAGE[name]})
    assert not np.array_equal(base["beauty"], changed["beauty"]), name
