"""One GL context for the whole session, a shader cache, and GL error checks per test."""

from __future__ import annotations

import os

import moderngl
import pytest

from app.gl.context import ContextError, create_context
from app.gl.shaders import ProgramCache


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--backend", default="egl", choices=["egl", "osmesa", "auto"],
                     help="GL backend for the suite (default egl)")
    parser.addoption("--regenerate-goldens", action="store_true",
                     help="rewrite tests/golden/*.exr from the current renderer")


@pytest.fixture(scope="session", autouse=True)
def mesh_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """The session's own mesh cache (app/mesh_cache.py), empty at its start: no test sees
    entries of earlier runs, and subprocesses (tlight render) inherit it."""
    folder = tmp_path_factory.mktemp("mesh_cache")
    previous = os.environ.get("TLIGHT_MESH_CACHE")
    os.environ["TLIGHT_MESH_CACHE"] = str(folder)
    yield
    if previous is None:
        del os.environ["TLIGHT_MESH_CACHE"]
    else:
        os.environ["TLIGHT_MESH_CACHE"] = previous


@pytest.fixture(scope="session")
def backend(request: pytest.FixtureRequest) -> str:
    return request.config.getoption("--backend")


@pytest.fixture(scope="session")
def ctx(backend: str) -> moderngl.Context:
    try:
        context = create_context(backend)
    except ContextError as exc:
        pytest.fail(str(exc))
    yield context
    context.release()


@pytest.fixture(scope="session")
def programs(ctx: moderngl.Context) -> ProgramCache:
    return ProgramCache(ctx)


@pytest.fixture(autouse=True)
def no_gl_error_left(request: pytest.FixtureRequest) -> None:
    """The session context is made current before each test that uses it (a test that runs
    `tlight render` in-process creates and releases a context of its own, after which no
    context is current and the session's objects cannot be used), and no GL error may be
    left pending after it."""
    if "ctx" in request.fixturenames:
        request.getfixturevalue("ctx").__enter__()
    yield
    if "ctx" in request.fixturenames:
        context: moderngl.Context = request.getfixturevalue("ctx")
        context.__enter__()
        assert context.error == "GL_NO_ERROR", f"GL error left pending: {context.error}"
