"""Shader composition: includes once, defines after #version, errors at shaders/<file>:<line>."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.gl import shaders
from app.gl.shaders import ProgramCache, ShaderError, compose
from app.shared import (
    ATROUS_KERNELS,
    BVH_MAX_DEPTH,
    CHROMAS,
    DISPLAY_MODES,
    ENCODINGS,
    ENUMS,
    MAX_HISTORY,
    NORMAL_MAP_KINDS,
    PROJECTIONS,
    SAMPLINGS,
    SH_IRRADIANCES,
    VARIANCE_SCALES,
    VARIANCE_SOURCES,
    WORKGROUP_SIZE,
)

DATA = Path(__file__).parent.parent / "data" / "shaders"


def test_defines_follow_version_and_includes_are_entered_once() -> None:
    """The shared table (app/shared.py) first, then the permutation's defines, sorted."""
    source = compose("defines.comp", {"ANSWER": 42, "SCALE": 0.5, "FLAG": True}, root=DATA)
    lines = source.text.splitlines()
    assert lines[0] == "#version 430"
    n = len(shaders.SHARED_DEFINES)
    assert lines[1:n + 1] == [f"#define {k} {shaders._format_define(v)}"
                              for k, v in shaders.SHARED_DEFINES.items()]
    assert lines[n + 1:n + 4] == ["#define ANSWER 42", "#define FLAG 1", "#define SCALE 0.5"]
    assert source.text.count("float helper_ok()") == 1
    assert source.files == ("defines.comp", "include/helper_ok.glsl")


def test_defines_reach_the_program(ctx) -> None:
    cache = ProgramCache(ctx, root=DATA)
    out = ctx.buffer(reserve=12)
    out.bind_to_storage_buffer(0)
    for flag, expected in ((True, [42.0, 1.0, 1.0]), (False, [7.0, 6.0, -1.0])):
        program = cache.compute("defines.comp", {"ANSWER": 42 if flag else 7,
                                                 "SCALE": 0.5 if flag else 3.0, "FLAG": flag})
        program.run(1)
        np.testing.assert_array_equal(np.frombuffer(out.read(), np.float32), expected)
    assert cache.compute("defines.comp", {"ANSWER": 7, "SCALE": 3.0, "FLAG": False}) is program
    out.release()
    cache.release()


def test_compile_errors_point_at_file_and_line(ctx) -> None:
    with pytest.raises(ShaderError) as error:
        ProgramCache(ctx, root=DATA).compute("broken.comp")
    message = str(error.value)
    assert "shaders/include/helper.glsl:4:" in message
    assert "undeclared_in_helper" in message
    assert "shaders/broken.comp:6:" in message


def test_missing_include_is_named(tmp_path) -> None:
    (tmp_path / "a.comp").write_text('#version 430\n#include "include/nope.glsl"\n')
    with pytest.raises(ShaderError, match=r"shaders/include/nope.glsl: no such shader file"):
        compose("a.comp", root=tmp_path)


def test_every_production_shader_composes() -> None:
    for path in sorted(shaders.SHADER_DIR.rglob("*")):
        if path.suffix in (".comp", ".vert", ".frag"):
            rel = path.relative_to(shaders.SHADER_DIR).as_posix()
            assert compose(rel).text.startswith("#version 430")


def test_shared_table_reaches_every_program() -> None:
    text = compose("lighting/lighting.comp").text
    for name, value in (("ENCODING_RGB", 2), ("PROJECTION_HEMISPHERE", 2),
                        ("VARIANCE_SOURCE_T", 1), ("NORMAL_MAP_TEXTURE", 2),
                        ("DISPLAY_MODE_FINAL", 0), ("WORKGROUP_SIZE", WORKGROUP_SIZE),
                        ("BVH_MAX_DEPTH", BVH_MAX_DEPTH), ("MAX_HISTORY", MAX_HISTORY)):
        assert f"#define {name} {shaders._format_define(value)}\n" in text, name


def test_a_permutation_cannot_redefine_a_shared_name() -> None:
    with pytest.raises(ShaderError, match="WORKGROUP_SIZE"):
        compose("lighting/lighting.comp", {"WORKGROUP_SIZE": 4})


# An out-of-range value of each enumeration, in a shader that uses it: (program, defines,
# the file whose #error fires).
_SIGNAL = {"T_PRECISION_FP32": 0, "PROJECTION": 0, "CHROMA": 0, "SH_IRRADIANCE": 0}
_UNKNOWN_ENUM_VALUES = {
    "ENCODING": (("resolve/resolve.comp",), {**_SIGNAL, "ENCODING": len(ENCODINGS), "STOCHASTIC": 1,
                                             "HAS_SKY": 0}, "include/encoding_defines.glsl"),
    "PROJECTION": (("resolve/resolve.comp",), {**_SIGNAL, "ENCODING": 0, "STOCHASTIC": 1,
                                               "PROJECTION": len(PROJECTIONS), "HAS_SKY": 0},
                   "include/t_projection.glsl"),
    "CHROMA": (("resolve/resolve.comp",), {**_SIGNAL, "ENCODING": 0, "STOCHASTIC": 1,
                                           "CHROMA": len(CHROMAS), "HAS_SKY": 0},
               "include/signal.glsl"),
    "SH_IRRADIANCE": (("resolve/resolve.comp",),
                      {**_SIGNAL, "ENCODING": 1, "STOCHASTIC": 1,
                       "SH_IRRADIANCE": len(SH_IRRADIANCES), "HAS_SKY": 0},
                      "include/signal.glsl"),
    "SAMPLING": (("tests/primary_sampling.comp",), {"SAMPLING": len(SAMPLINGS)},
                 "include/primary_sampling.glsl"),
    "VARIANCE_SOURCE": (("variance/variance_estimate.comp",),
                        {**_SIGNAL, "ENCODING": 0, "VARIANCE_SOURCE": len(VARIANCE_SOURCES)},
                        "variance/variance_estimate.comp"),
    "VARIANCE_SCALE": (("variance/variance_estimate.comp",),
                       {**_SIGNAL, "ENCODING": 0, "VARIANCE_SOURCE": 0,
                        "VARIANCE_SCALE": len(VARIANCE_SCALES)},
                       "variance/variance_estimate.comp"),
    "ATROUS_KERNEL": (("atrous/atrous_step.comp",),
                      {**_SIGNAL, "ENCODING": 0, "ATROUS_KERNEL": len(ATROUS_KERNELS),
                       "NORMAL_SQUARINGS": 7, "ATROUS_BLOCK": 0, "ATROUS_TILE": 0},
                      "atrous/atrous_step.comp"),
    "NORMAL_MAP": (("gbuffer/gbuffer.vert", "gbuffer/gbuffer.frag"),
                   {"MOTION_VECTORS": 0, "ALBEDO_TEXTURE": 0, "NORMAL_MAP": len(NORMAL_MAP_KINDS)},
                   "gbuffer/gbuffer.frag"),
    "DISPLAY_MODE": (("viewer/fullscreen.vert", "viewer/display.frag"),
                     {**_SIGNAL, "ENCODING": 0, "DISPLAY_MODE": len(DISPLAY_MODES)},
                     "viewer/display.frag"),
}


def test_every_enumeration_is_checked() -> None:
    assert set(_UNKNOWN_ENUM_VALUES) == set(ENUMS)


@pytest.mark.parametrize("enum", sorted(_UNKNOWN_ENUM_VALUES))
def test_unknown_enumeration_value_is_a_compile_error(ctx, enum: str) -> None:
    files, defines, culprit = _UNKNOWN_ENUM_VALUES[enum]
    assert defines[enum] >= len(ENUMS[enum])
    cache = ProgramCache(ctx)
    with pytest.raises(ShaderError) as error:
        if len(files) == 1:
            cache.compute(files[0], defines)
        else:
            cache.program(*files, defines)
    message = str(error.value)
    assert f"shaders/{culprit}:" in message and f"unknown {enum}" in message, message
    cache.release()
