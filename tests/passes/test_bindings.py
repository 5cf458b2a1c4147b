"""Bind by name: for every pass and every permutation the shipped scenes compile, the
samplers a pass declares are exactly the samplers its program uses (read back from the GL
program), and each declared input is read through one of them."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import moderngl
import pytest
from PIL import Image

from app.passes.base import condition_holds
from app.passes.project import ProjectPass
from app.paths import SCENE_DIR
from app.renderer import Renderer, RenderError
from app.scene import load_scene
from app.shared import (
    ENCODINGS,
    PRECISIONS,
    PROJECTIONS,
    SAMPLINGS,
    TEMPORAL_FILTERS,
    VARIANCE_SOURCES,
)
from app.viewer.display import VIEWS, Display

# and the test scene with an environment sky (its own permutations: HAS_ENVIRONMENT)
SCENES = [*sorted(SCENE_DIR.glob("*.toml")),
          Path(__file__).parents[1] / "data" / "scenes" / "environment.toml"]
# GL_SAMPLER_2D, and GL_SAMPLER_2D_ARRAY (the lighting pass's albedo textures for bounces):
# the sampler types the shaders declare
SAMPLER_TYPES = {0x8B5E, 0x8DC1}
IMAGE_TYPES = {0x904D}    # GL_IMAGE_2D


def _active(program: moderngl.ComputeShader | moderngl.Program, types: set[int]) -> set[str]:
    return {name for name in program
            if isinstance(program[name], moderngl.Uniform) and program[name].gl_type in types}


def _settings(scene):
    """Every encoding, precision, variance source and projection on a tiny image."""
    for encoding, precision, variance, projection in itertools.product(
            ENCODINGS, PRECISIONS, VARIANCE_SOURCES, PROJECTIONS):
        yield dataclasses.replace(scene.settings, width=8, height=8, encoding=encoding,
                                  precision=precision, variance=variance,
                                  projection=projection)
    # The hemisphere strategies (guided reads and writes its guide), with and without
    # A-SVGF's gradient samples, per encoding.
    for sampling, temporal, encoding in itertools.product(SAMPLINGS[1:], TEMPORAL_FILTERS,
                                                          ENCODINGS):
        yield dataclasses.replace(scene.settings, width=8, height=8, sampling=sampling,
                                  temporal=temporal, encoding=encoding)


def _check_pass(p) -> list[str]:
    problems = []
    for program, declared in p.sampled():
        # What the pass says a permutation compiles out is what the program lacks.
        for name, condition in p.compiled_out.items():
            absent = name not in program
            if condition_holds(condition, program.extra.defines) != absent:
                state = "absent" if absent else "present"
                problems.append(f"{p.name}: {name} is {state}, compiled_out says {condition!r}")
        used = _active(program, SAMPLER_TYPES)
        if used != declared:
            problems.append(f"{p.name}: samplers used but not declared {sorted(used - declared)}"
                            f", declared but not used {sorted(declared - used)}")
    if hasattr(p, "shader"):
        images = _active(p.shader, IMAGE_TYPES)
        if images != set(p.images):
            problems.append(f"{p.name}: images used {sorted(images)}, declared "
                            f"{sorted(p.images)}")
    read = set(p.samplers.values())
    unread = set(p.inputs) - read
    if unread:
        problems.append(f"{p.name}: inputs no sampler reads {sorted(unread)}")
    undeclared = read - set(p.inputs) - set(p.history)
    if undeclared:
        problems.append(f"{p.name}: samplers read textures it does not declare "
                        f"{sorted(undeclared)}")
    return problems


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_declared_samplers_are_the_used_ones(ctx, path) -> None:
    scene = load_scene(path)
    renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, width=8, height=8))
    problems: set[str] = set()
    try:
        for settings in _settings(scene):
            try:
                renderer.configure(settings)
            except RenderError:
                continue  # a combination the settings reject (t variance of rgb)
            where = f"{settings.encoding}/{settings.precision}/{settings.variance}/" \
                    f"{settings.projection}/{settings.sampling}/{settings.temporal}"
            # the frame's passes, and the projection pass the EXR's stage layers run
            passes = list(renderer.passes)
            if renderer.t_source is not None:
                precision = renderer.pool.formats[f"{renderer.t_source}.v_I"]
                passes.append(ProjectPass(ctx, renderer.programs, settings, 1.0,
                                          renderer.t_source,
                                          "fp32" if precision == "rgba32f" else "fp16"))
            problems.update(f"{where}: {problem}" for p in passes
                            for problem in _check_pass(p))
    finally:
        renderer.release()
    assert not problems, "\n".join(sorted(problems))


def test_display_views_declare_the_samplers_they_use(ctx) -> None:
    """Every view, every encoding and projection; also what each compiles out."""
    scene = load_scene(SCENE_DIR / "cornell.toml")
    renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, width=8, height=8),
                        interactive=True)
    display = Display(ctx, renderer.programs)
    problems = []
    try:
        for encoding, projection in itertools.product(ENCODINGS, PROJECTIONS):
            renderer.configure(dataclasses.replace(renderer.settings, encoding=encoding,
                                                   projection=projection))
            for view in VIEWS:
                if not display.available(view, renderer):
                    continue
                declared = set(display.samplers(view, renderer))
                program = display.program(view, renderer)
                used = _active(program, SAMPLER_TYPES)
                for name, condition in display.compiled_out.items():
                    if condition_holds(condition, program.extra.defines) != (
                            name not in program):
                        problems.append(f"{view.name}: {name} vs compiled_out {condition!r}")
                if used != declared:
                    problems.append(f"{encoding} {projection} {view.name}: used "
                                    f"{sorted(used)}, declared {sorted(declared)}")
    finally:
        display.release()
        renderer.release()
    assert not problems, "\n".join(problems)


def test_lighting_declares_the_bounce_textures_it_reads(ctx, tmp_path) -> None:
    """A scene with an albedo texture at one bounce compiles BOUNCE_TEXTURES in, with its
    texture array; at zero bounces it is compiled out, and not declared."""
    from tests.helpers import write_scene
    from tests.passes.test_textures import BOUNCE_SCENE

    Image.new("RGB", (4, 4)).save(tmp_path / "halves.png")
    scene = load_scene(write_scene(tmp_path, BOUNCE_SCENE))
    for bounces, compiled in ((1, True), (0, False)):
        renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, width=8, height=8,
                                                            bounces=bounces))
        try:
            lighting = renderer.lighting
            assert lighting.shader.extra.defines["BOUNCE_TEXTURES"] == int(compiled)
            assert ("u_albedo_layers" in lighting.sampled()[0][1]) == compiled
            assert not _check_pass(lighting)
        finally:
            renderer.release()
