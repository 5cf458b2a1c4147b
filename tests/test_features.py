"""The plan follows the scene: effects, lighting defines and passes for each shipped scene,
and the --explain text that tells users so."""

from __future__ import annotations

import dataclasses

import pytest

from app.cli import main
from app.features import PlanError, plan_frame
from app.paths import SCENE_DIR
from app.scene import load_scene
from tests.helpers import write_scene

# scene -> effects that must be on (all others off), and lighting defines that must hold
EXPECTED = {
    "cornell": ({"area lights", "indirect bounces"},
                {"NUM_QUAD_LIGHTS": 1, "HAS_SUN": 0, "HAS_SKY": 0, "BOUNCES": 2}),
    "sponza": ({"sun", "sky", "indirect bounces"},
               {"NUM_AREA_LIGHTS": 0, "HAS_SUN": 1, "HAS_SKY": 1, "BOUNCES": 1}),
    "normalmap": ({"area lights", "sky", "indirect bounces", "normal maps"},
                  {"NUM_AREA_LIGHTS": 1, "NUM_QUAD_LIGHTS": 0, "HAS_SUN": 0, "HAS_SKY": 1}),
    "animated": ({"sun", "sky", "motion vectors"},
                 {"HAS_SUN": 1, "HAS_SKY": 1, "BOUNCES": 0}),
}
SVGF_FRAME = ("gbuffer", "lighting", "temporal", "variance",
              *(f"atrous[{i}]" for i in range(5)), "resolve")
ALL_EFFECTS = {"area lights", "sun", "sky", "emissive meshes", "indirect bounces",
               "normal maps", "motion vectors"}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_plan_of_each_shipped_scene(name: str, capsys) -> None:
    scene = load_scene(SCENE_DIR / f"{name}.toml")
    plan = plan_frame(scene, scene.settings)
    on, defines = EXPECTED[name]
    assert {e.name for e in plan.effects} == ALL_EFFECTS
    assert {e.name for e in plan.effects if e.on} == on
    for key, value in defines.items():
        assert plan.lighting_defines[key] == value, key
    assert plan.passes == SVGF_FRAME
    assert plan.motion_vectors == ("motion vectors" in on)
    # --explain prints the same decisions.
    assert main(["render", str(SCENE_DIR / f"{name}.toml"), "--explain"]) == 0
    text = capsys.readouterr().out
    for effect in plan.effects:
        assert any(line.split()[:len(effect.name.split())] == effect.name.split()
                   and ("on " if effect.on else "off") in line for line in text.splitlines())
    assert f"passes: {' -> '.join(SVGF_FRAME)}" in text


def test_zero_bounces_and_no_sky_compile_out_hemisphere_rays() -> None:
    scene = load_scene(SCENE_DIR / "cornell.toml")
    plan = plan_frame(scene, dataclasses.replace(scene.settings, bounces=0))
    assert plan.lighting_defines["HEMISPHERE_RAYS"] == 0
    assert plan.lighting_defines["BOUNCES"] == 0
    assert not plan.effect("indirect bounces").on


def test_denoise_none_and_iterations() -> None:
    scene = load_scene(SCENE_DIR / "cornell.toml")
    plan = plan_frame(scene, dataclasses.replace(scene.settings, denoise="none"))
    assert plan.passes == ("gbuffer", "lighting", "resolve")
    plan = plan_frame(scene, dataclasses.replace(scene.settings, atrous_iterations=2))
    assert plan.passes[-4:] == ("variance", "atrous[0]", "atrous[1]", "resolve")


def test_variance_from_t_needs_a_directional_encoding() -> None:
    scene = load_scene(SCENE_DIR / "cornell.toml")
    with pytest.raises(PlanError, match="--variance t"):
        plan_frame(scene, dataclasses.replace(scene.settings, variance="t", encoding="rgb"))


def test_accumulate_adds_its_pass() -> None:
    scene = load_scene(SCENE_DIR / "cornell.toml")
    assert plan_frame(scene, scene.settings, accumulate=True).passes == (
        "gbuffer", "lighting", "accumulate", "resolve")


def test_no_stochastic_light_skips_lighting(tmp_path) -> None:
    """Only a non-emissive mesh and no lights: nothing to sample, nothing to denoise."""
    scene = load_scene(write_scene(tmp_path, """
[camera]
position = [0, 1, 3]
target = [0, 0, 0]
fov = 40
[materials.grey]
albedo = [0.5, 0.5, 0.5]
[[meshes]]
primitive = "box"
size = [1, 1, 1]
material = "grey"
"""))
    plan = plan_frame(scene, scene.settings)
    assert not plan.stochastic
    assert plan.passes == ("gbuffer", "resolve")
    assert not plan.effect("indirect bounces").on
