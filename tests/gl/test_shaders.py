"""Shader composition: includes once, defines after #version, errors at shaders/<file>:<line>."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.gl import shaders
from app.gl.shaders import ProgramCache, ShaderError, compose

DATA = Path(__file__).parent.parent / "data" / "shaders"


def test_defines_follow_version_and_includes_are_entered_once() -> None:
    source = compose("defines.comp", {"ANSWER": 42, "SCALE": 0.5, "FLAG": True}, root=DATA)
    lines = source.text.splitlines()
    assert lines[0] == "#version 430"
    assert lines[1:4] == ["#define ANSWER 42", "#define FLAG 1", "#define SCALE 0.5"]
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
