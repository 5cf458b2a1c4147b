"""Both headless backends give a GL 4.3+ core context; a bad choice is one clear line."""

from __future__ import annotations

import pytest

from app.gl.context import REQUIRED_GL, ContextError, create_context


@pytest.mark.parametrize("backend", ["egl", "osmesa"])
def test_backend_gives_core_43(backend: str) -> None:
    # A separate context per backend; the session's ctx fixture stays current afterwards
    # because moderngl contexts are made current on use.
    context = create_context(backend)
    try:
        assert context.version_code >= REQUIRED_GL
        texture = context.texture((4, 4), 4, dtype="f2")  # rgba16f, the T storage format
        texture.release()
    finally:
        context.release()


def test_unknown_backend_is_one_line() -> None:
    with pytest.raises(ContextError, match=r"^--backend: expected egl, osmesa or auto"):
        create_context("vulkan")  # type: ignore[arg-type]
