"""The plan follows the scene: effects, lighting defines and passes for each shipped scene,
and the --explain text that tells users so."""

from __future__ import annotations

import dataclasses
import functools

import pytest

from app.cli import main
from app.features import PlanError, plan_frame
from app.paths import SCENE_DIR
from app.scene import Scene, load_scene
from tests.helpers import write_scene

# scene -> effects that must be on (all others off), and lighting defines that must hold
EXPECTED = {
    "cornell": ({"area lights", "indirect bounces", "hemisphere sampling"},
                {"NUM_QUAD_LIGHTS": 1, "HAS_SUN": 0, "HAS_SKY": 0, "BOUNCES": 2}),
    "sponza": ({"sun", "sky", "indirect bounces", "hemisphere sampling"},
               {"NUM_AREA_LIGHTS": 0, "HAS_SUN": 1, "HAS_SKY": 1, "BOUNCES": 1}),
    "normalmap": ({"area lights", "sky", "indirect bounces", "normal maps",
                   "hemisphere sampling"},
                  {"NUM_AREA_LIGHTS": 1, "NUM_QUAD_LIGHTS": 0, "HAS_SUN": 0, "HAS_SKY": 1}),
    "animated": ({"sun", "sky", "motion vectors", "hemisphere sampling"},
                 {"HAS_SUN": 1, "HAS_SKY": 1, "BOUNCES": 0}),
    # only lights and a mesh move (the camera is static): motion vectors all the same
    "dynamic": ({"area lights", "sky", "motion vectors", "hemisphere sampling"},
                {"NUM_AREA_LIGHTS": 2, "NUM_QUAD_LIGHTS": 1, "HAS_SUN": 0, "BOUNCES": 0}),
    # glTF materials: textures, the helmet's normal map and (mean) emissive texture; an
    # environment sky alone (helmet), or with a sun (truck)
    "helmet": ({"sky", "emissive meshes", "indirect bounces", "bounce textures",
                "normal maps", "hemisphere sampling"},
               {"HAS_EMISSIVE_MESHES": 1, "BOUNCE_TEXTURES": 1, "HAS_SUN": 0,
                "HAS_ENVIRONMENT": 1, "ENVIRONMENT_NEE": 1}),
    "truck": ({"sun", "sky", "indirect bounces", "bounce textures", "hemisphere sampling"},
              {"NUM_AREA_LIGHTS": 0, "BOUNCES": 1, "BOUNCE_TEXTURES": 1, "HAS_ENVIRONMENT": 1}),
    "spot": ({"area lights", "indirect bounces", "bounce textures", "hemisphere sampling"},
             {"NUM_QUAD_LIGHTS": 1, "HAS_SKY": 0, "BOUNCES": 2}),
}
SVGF_FRAME = ("gbuffer", "lighting", "gradient", "temporal", "variance",
              *(f"atrous[{i}]" for i in range(5)), "resolve")
ALL_EFFECTS = {"area lights", "sun", "sky", "emissive meshes", "indirect bounces",
               "bounce textures", "alpha masks", "normal maps", "motion vectors",
               "hemisphere sampling"}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_plan_of_each_shipped_scene(name: str, capsys) -> None:
    scene = load_scene(SCENE_DIR / f"{name}.toml")
    plan = plan_frame(scene, scene.settings)
    on, defines = EXPECTED[name]
    assert {e.name for e in plan.effects} == ALL_EFFECTS
    assert {e.name for e in plan.effects if e.on} == on
    for key, value in defines.items():
        assert plan.lighting_defines[key] == value, key
    assert plan.pass_names == SVGF_FRAME
    assert plan.motion_vectors == ("motion vectors" in on)
    # --explain prints the same decisions.
    assert main(["render", str(SCENE_DIR / f"{name}.toml"), "--explain"]) == 0
    text = capsys.readouterr().out
    for effect in plan.effects:
        assert any(line.split()[:len(effect.name.split())] == effect.name.split()
                   and ("on " if effect.on else "off") in line for line in text.splitlines())
    assert f"passes: {' -> '.join(SVGF_FRAME)}" in text
    assert _explained_passes(text) == [(spec.name, spec.describe()) for spec in plan.passes]


def _explained_passes(text: str) -> list[tuple[str, str]]:
    """The per-pass lines of --explain (after the "passes:" line) as (name, description)."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("passes: ")) + 1
    return [tuple(line.strip().split(None, 1)) for line in lines[start:]]


@functools.cache
def _shipped(name: str) -> Scene:
    return load_scene(SCENE_DIR / f"{name}.toml")


# Every way the frame can be wired: denoiser, a-trous steps, where history comes from.
WIRINGS = [(denoise, accumulate, iterations, feedback)
           for denoise, accumulate in (("svgf", False), ("none", False), ("svgf", True))
           for iterations in (0, 1, 5) for feedback in ("atrous", "temporal")]


@pytest.mark.parametrize("name", sorted(EXPECTED))
@pytest.mark.parametrize(("denoise", "accumulate", "iterations", "feedback"), WIRINGS)
def test_every_wiring_is_a_consistent_chain(name: str, denoise: str, accumulate: bool,
                                            iterations: int, feedback: str) -> None:
    """Each pass reads only what an earlier pass wrote and never its own output; the
    resolve projects the last signal written; next frame's history is written once, by
    the temporal pass or after it, so the a-trous ping-pong cannot overwrite it."""
    scene = _shipped(name)
    settings = dataclasses.replace(scene.settings, denoise=denoise,
                                   atrous_iterations=iterations, feedback=feedback)
    plan = plan_frame(scene, settings, accumulate=accumulate)
    assert len(set(plan.pass_names)) == len(plan.passes)
    produced: list[str] = []
    for spec in plan.passes:
        assert set(spec.reads) <= set(produced), (spec.name, spec.reads, produced)
        assert not set(spec.reads) & set(spec.writes), spec.name
        produced += spec.writes
    signals = [spec.target for spec in plan.passes if spec.target is not None]
    assert plan.signal_source == signals[-1]
    assert plan.passes[0].kind == "gbuffer" and plan.passes[-1].kind == "resolve"
    svgf = denoise == "svgf" and not accumulate
    assert plan.has("temporal") == svgf
    assert plan.has("accumulate") == accumulate
    assert sum(spec.kind == "atrous" for spec in plan.passes) == (iterations if svgf else 0)
    if not svgf:
        assert plan.history_source is None
        return
    temporal = plan.pass_names.index("temporal")
    later = [w for spec in plan.passes[temporal:] for w in spec.writes]
    assert later.count(plan.history_source) == 1
    expected = "T_feedback" if feedback == "atrous" and iterations > 0 else "T_temporal"
    assert plan.history_source == expected
    if expected == "T_feedback":  # SVGF feeds back its first a-trous output
        assert plan.passes[temporal + 2].target == "T_feedback"


def test_explain_prints_the_wiring(capsys) -> None:
    """--explain lists the plan's passes, each with its input and output signal."""
    path = str(SCENE_DIR / "cornell.toml")
    assert main(["render", path, "--explain", "--atrous-iterations", "2",
                 "--feedback", "temporal"]) == 0
    passes = dict(_explained_passes(capsys.readouterr().out))
    assert list(passes) == ["gbuffer", "lighting", "gradient", "temporal", "variance",
                            "atrous[0]", "atrous[1]", "resolve"]
    assert passes["temporal"].startswith("T_noisy -> T_temporal; next frame's history "
                                         "T_history <- T_temporal")
    assert passes["atrous[1]"].startswith("T_atrous0, variance_atrous0 -> T_atrous1")
    assert passes["resolve"].startswith("T_atrous1 -> beauty (and irradiance as a running mean)")


def test_zero_bounces_and_no_sky_compile_out_hemisphere_rays() -> None:
    scene = load_scene(SCENE_DIR / "cornell.toml")
    plan = plan_frame(scene, dataclasses.replace(scene.settings, bounces=0))
    assert plan.lighting_defines["HEMISPHERE_RAYS"] == 0
    assert plan.lighting_defines["BOUNCES"] == 0
    assert not plan.effect("indirect bounces").on
    # --sampling then has nothing to choose: the shader compiles cosine, and says so
    plan = plan_frame(scene, dataclasses.replace(scene.settings, bounces=0, sampling="guided"))
    assert plan.lighting_defines["SAMPLING"] == 0 and not plan.effect("hemisphere sampling").on


def test_denoise_none_and_iterations() -> None:
    scene = load_scene(SCENE_DIR / "cornell.toml")
    plan = plan_frame(scene, dataclasses.replace(scene.settings, denoise="none"))
    assert plan.pass_names == ("gbuffer", "lighting", "resolve")
    plan = plan_frame(scene, dataclasses.replace(scene.settings, atrous_iterations=2))
    assert plan.pass_names[-4:] == ("variance", "atrous[0]", "atrous[1]", "resolve")


def test_variance_from_t_needs_a_directional_encoding() -> None:
    scene = load_scene(SCENE_DIR / "cornell.toml")
    with pytest.raises(PlanError, match="--variance t"):
        plan_frame(scene, dataclasses.replace(scene.settings, variance="t", encoding="rgb"))


def test_accumulate_adds_its_pass() -> None:
    scene = load_scene(SCENE_DIR / "cornell.toml")
    assert plan_frame(scene, scene.settings, accumulate=True).pass_names == (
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
    assert plan.pass_names == ("gbuffer", "resolve")
    assert not plan.effect("indirect bounces").on


def test_asvgf_adds_the_gradient_pass_and_its_samples() -> None:
    """--temporal asvgf (the default): the gradient pass runs before the temporal pass and
    the lighting pass writes gradient samples; svgf, --accumulate and --denoise none have
    neither."""
    scene = load_scene(SCENE_DIR / "dynamic.toml")
    asvgf = scene.settings
    assert asvgf.temporal == "asvgf"
    plan = plan_frame(scene, asvgf)
    assert plan.pass_names == SVGF_FRAME
    assert plan.lighting_defines["GRADIENT_SAMPLES"] == 1
    svgf = dataclasses.replace(asvgf, temporal="svgf")
    for other in (plan_frame(scene, svgf), plan_frame(scene, asvgf, accumulate=True),
                  plan_frame(scene, dataclasses.replace(asvgf, denoise="none"))):
        assert not other.has("gradient") and other.lighting_defines["GRADIENT_SAMPLES"] == 0
