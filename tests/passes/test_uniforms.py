"""Strict uniforms: a uniform the program lacks is an error unless the permutation is
declared to compile it out."""

from __future__ import annotations

import pytest

from app.gl.shaders import ProgramCache
from app.passes.base import UniformError, condition_holds, set_uniforms
from app.passes.signal import signal_defines


@pytest.fixture(scope="module")
def resolve(ctx):
    cache = ProgramCache(ctx)
    yield cache.compute("resolve/resolve.comp", {**signal_defines("t", "fp16", chroma="document",
                                                                projection="document",
                                                                sh_irradiance="nonlinear"),
                                                 "STOCHASTIC": 1, "HAS_SKY": 0})
    cache.release()


def test_a_uniform_the_program_lacks_is_an_error(resolve) -> None:
    with pytest.raises(UniformError, match=r"shaders/resolve/resolve.comp: .*u_renamed"):
        set_uniforms(resolve, {"u_renamed": 1.0})


def test_compiled_out_only_where_the_defines_say_so(resolve) -> None:
    set_uniforms(resolve, {"u_inverse_exposure": 2.0, "u_inverse_view_projection": bytes(64)},
                 {"u_inverse_view_projection": "HAS_SKY == 0"})
    assert resolve["u_inverse_exposure"].value == 2.0
    with pytest.raises(UniformError, match="u_inverse_view_projection"):
        set_uniforms(resolve, {"u_inverse_view_projection": bytes(64)},
                     {"u_inverse_view_projection": "HAS_SKY == 1"})


def test_conditions_read_defines_and_shared_names() -> None:
    defines = {"DISPLAY_MODE": 6, "DISPLAY_MODE_SIGNAL": 1, "DISPLAY_MODE_VARIANCE": 6,
               "HAS_SKY": 0}
    assert condition_holds("HAS_SKY == 0", defines)
    assert condition_holds("DISPLAY_MODE in (DISPLAY_MODE_SIGNAL, DISPLAY_MODE_VARIANCE)",
                           defines)
    assert not condition_holds("DISPLAY_MODE == DISPLAY_MODE_SIGNAL or HAS_SKY != 0", defines)
    with pytest.raises(ValueError, match="NOPE"):
        condition_holds("NOPE == 1", defines)
