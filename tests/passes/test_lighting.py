"""The lighting pass: seeded determinism, fp16 safety for bright light, and only the work
the scene calls for."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import moderngl
import numpy as np
import pytest

from app.paths import SCENE_DIR
from app.renderer import Renderer
from app.scene import load_scene
from app.settings import RenderSettings
from tests.helpers import render_layers, write_scene

CORNELL = SCENE_DIR / "cornell.toml"
TEST_SCENES = Path(__file__).parents[1] / "data" / "scenes"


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


# Fields that reach no shader as a define or uniform, and where each goes instead.
NOT_IN_SHADERS = {
    "width": "the texture sizes (TexturePool), and with them the dispatch sizes",
    "height": "as width",
    "frames": "the frame loop: how many frames run (each frame's index is u_frame)",
    "fps": "animation time = frame / fps, which moves meshes (u_model) from frame 1 on",
    "denoise": "which passes run (features.plan_frame): temporal, variance, a-trous or none",
    "atrous_iterations": "how many a-trous passes run (each one's u_step = 2^i)",
    "feedback": "which texture becomes next frame's history (the temporal pass's swaps)",
}
# The other fields, a value different from the scene's, and where it must show: (pass,
# define or uniform) of every program of that pass (a-trous steps count as one pass).
_SIGNAL_PASSES = ("lighting", "temporal", "variance", "atrous", "resolve")
_PROJECTING_PASSES = ("temporal", "variance", "atrous", "resolve")
REACHES = {
    "spp": (2, {("lighting", "SPP")}),
    "sampling": ("guided", {("lighting", "SAMPLING")}),
    "sampling_guide": ("all", {("lighting", "GUIDE_NEE")}),
    "bounces": (0, {("lighting", "BOUNCES")}),
    "seed": (9, {("lighting", "u_seed")}),
    "exposure": (1e-3, {("lighting", "u_exposure"), ("resolve", "u_inverse_exposure")}),
    "projection": ("hemisphere", {(p, "PROJECTION") for p in _PROJECTING_PASSES}),
    "chroma": ("document", {(p, "CHROMA") for p in ("lighting", *_PROJECTING_PASSES)}),
    "sh_irradiance": ("linear", {(p, "SH_IRRADIANCE") for p in _PROJECTING_PASSES}),
    "precision": ("fp32", {(p, "T_PRECISION_FP32") for p in _SIGNAL_PASSES}),
    "encoding": ("sh", {(p, "ENCODING") for p in _SIGNAL_PASSES}),
    "variance": ("t", {("variance", "VARIANCE_SOURCE")}),
    # (with asvgf, the default, the variance pass's floor is ASVGF_ALPHA_MIN: see temporal)
    "alpha": (0.5, {("temporal", "u_alpha")}),
    "variance_scale": ("sample", {("variance", "VARIANCE_SCALE")}),
    "variance_motion_scale": (0.5, {("variance", "u_motion_scale")}),
    "variance_fallback_radius": (3, {("variance", "u_fallback_radius")}),
    "moments_reprojection": ("bilinear", {("temporal", "u_moments_nearest")}),
    "history_resampling": ("catmull_rom", {("temporal", "CATMULL_ROM")}),
    "history_clamp": (3.5, {("temporal", "HISTORY_CLAMP"), ("temporal", "u_history_clamp")}),
    "firefly_clamp": (17.0, {("temporal", "FIREFLY_CLAMP"), ("temporal", "u_firefly_clamp")}),
    "alpha_moments": (0.5, {("temporal", "u_alpha_moments")}),
    "alpha_motion": (0.3, {("temporal", "u_alpha_motion"), ("variance", "u_alpha_motion")}),
    "history_rescale": ("none", {("temporal", "u_history_rescale")}),
    "variance_history_boost": (4.0, {("variance", "u_history_boost")}),
    "sigma_z": (2.0, {("variance", "u_sigma_z"), ("atrous", "u_sigma_z")}),
    "sigma_n": (64.0, {("variance", "u_sigma_n"), ("atrous", "NORMAL_SQUARINGS")}),
    "sigma_l": (8.0, {("atrous", "u_sigma_l")}),
    "luma_stop_own": (0.0, {("atrous", "u_luma_stop_own")}),
    "atrous_max_spacing": (16, {("atrous", "u_step")}),
    "atrous_kernel": ("3x3", {("atrous", "ATROUS_KERNEL")}),
    "atrous_staging": ("shared", {("atrous", "ATROUS_TILE")}),
    "poison": (0.5, {("lighting", "POISON"), ("lighting", "u_poison")}),
    "temporal": ("svgf", {("temporal", "ADAPTIVE_ALPHA"), ("lighting", "GRADIENT_SAMPLES"),
                          ("variance", "u_alpha")}),
    "environment_sampling": ("hemisphere", {("lighting", "ENVIRONMENT_NEE")}),
}
# Settings that act only on a scene with what they are for (the rest: normalmap.toml).
REACH_SCENES = {"environment_sampling": TEST_SCENES / "environment.toml",
                "sampling_guide": TEST_SCENES / "sunlit_plane.toml"}


def test_every_field_is_accounted_for() -> None:
    names = [f.name for f in dataclasses.fields(RenderSettings)]
    assert not set(NOT_IN_SHADERS) & set(REACHES)
    assert sorted(names) == sorted([*NOT_IN_SHADERS, *REACHES])


def _what_the_shaders_see(renderer: Renderer) -> dict[tuple[str, str], tuple]:
    """(pass, define or uniform) -> its value in each of that pass's programs, the
    uniforms read back from GL after a frame (samplers left out: units, not settings)."""
    seen: dict[tuple[str, str], list] = {}
    for p in renderer.passes:
        kind = p.name.split("[")[0]
        for program, _ in p.sampled():
            values = dict(program.extra.defines)
            values |= {name: program[name].value for name in program
                       if isinstance(program[name], moderngl.Uniform)
                       and program[name].gl_type not in SAMPLER_AND_IMAGE_TYPES}
            for name, value in values.items():
                seen.setdefault((kind, name), []).append(value)
    return {key: tuple(values) for key, values in seen.items()}


SAMPLER_AND_IMAGE_TYPES = {0x8B5E, 0x904D}  # GL_SAMPLER_2D, GL_IMAGE_2D


@pytest.mark.parametrize("name", sorted(REACHES))
def test_every_setting_reaches_the_shaders(ctx, name: str) -> None:
    """No setting is parsed and then ignored (Falcor's unused VarianceEpsilon): changing
    it changes a define or a uniform value that the programs of each pass it is meant for
    actually have."""
    scene = load_scene(REACH_SCENES.get(name, SCENE_DIR / "normalmap.toml"))
    value, places = REACHES[name]
    base = dataclasses.replace(scene.settings, width=8, height=8)
    assert getattr(base, name) != value
    seen = []
    for settings in (base, dataclasses.replace(base, **{name: value})):
        renderer = Renderer(ctx, scene, settings)
        try:
            renderer.run(1)
            seen.append(_what_the_shaders_see(renderer))
        finally:
            renderer.release()
    before, after = seen
    # Present in at least one of the two (poison compiles u_poison in).
    missing = sorted(place for place in places if place not in before and place not in after)
    assert not missing, f"{name}: no program has {missing}"
    unchanged = sorted(place for place in places if before.get(place) == after.get(place))
    assert not unchanged, f"{name}: changing it leaves {unchanged} as they were"
