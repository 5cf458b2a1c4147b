"""No silent truncation of samples: llvmpipe ends every loop of a shader invocation once
their iterations together reach about 65535, so the lighting pass splits a pixel's samples
over dispatches (partial sums in fp32), sees an invocation whose sample loop ended early,
halves the dispatch and lights the frame again, and refuses where one sample is too much."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.passes.base import FrameState
from app.passes.lighting import LightingPass
from app.paths import SCENE_DIR
from app.renderer import Renderer, RenderError
from app.scene import load_scene
from tests.helpers import render_layers

SPONZA = SCENE_DIR / "sponza.toml"
CORNELL = SCENE_DIR / "cornell.toml"


def _sponza_settings(scene, **changes):
    return dataclasses.replace(scene.settings, width=16, height=16, frames=1, denoise="none",
                               precision="fp32", **changes)


def _means(layers) -> tuple[float, float]:
    """Mean irradiance, and the mean of T's Y (linear in the samples for any encoding)."""
    return float(layers["irradiance"].mean()), float(layers["T.v_I"][..., 3].mean())


@pytest.mark.parametrize("encoding", ["rgb", "t"])
def test_sponza_at_spp_1024_has_the_mean_of_spp_4(ctx, encoding: str) -> None:
    """The issue's Done-when. The reference is spp 4 over 32 seeds (its standard error is
    about 0.3%). rgb's irradiance is linear in the samples; t's projection is not (its mean
    grows with spp as v cancels), so for t the linear part, Y, is compared."""
    scene = load_scene(SPONZA)
    base = _sponza_settings(scene, spp=4, encoding=encoding)
    renderer = Renderer(ctx, scene, base)
    try:
        reference = []
        for seed in range(32):
            renderer.configure(dataclasses.replace(base, seed=seed))
            renderer.run(1)
            reference.append(_means({k: v for k, (v, _) in renderer.layers().items()}))
        renderer.configure(dataclasses.replace(base, spp=1024))
        renderer.run(1)
        irradiance, Y = _means({k: v for k, (v, _) in renderer.layers().items()})
        if "llvmpipe" in ctx.info["GL_RENDERER"]:
            assert renderer.lighting.chunks > 1  # else this test tests nothing here
    finally:
        renderer.release()
    want_irradiance, want_Y = np.mean(reference, axis=0)
    if encoding == "rgb":
        assert irradiance == pytest.approx(want_irradiance, rel=0.01)
    else:
        assert Y == pytest.approx(want_Y, rel=0.01)


def _one_dispatch(renderer: Renderer, samples: int) -> int:
    """Light the current frame in dispatches of `samples`, without reacting; the count of
    invocations that ended their sample loop early."""
    renderer.lighting.chunk_samples = samples
    frame = FrameState(0, 0.0, 0.0, renderer.camera_at(0.0), None)
    return renderer.lighting._dispatch(renderer.pool, frame)


def test_a_sample_loop_cut_short_is_counted(ctx) -> None:
    """Sponza at spp 1024 in one dispatch: nearly every covered pixel's loop ends early on
    llvmpipe (and none on a GPU driver); at spp 4, and in the chunks the pass settles on,
    none does."""
    scene = load_scene(SPONZA)
    renderer = Renderer(ctx, scene, _sponza_settings(scene, spp=1024))
    try:
        renderer.run(1)
        settled = renderer.lighting.chunk_samples
        assert _one_dispatch(renderer, settled) == 0
        cut_short = _one_dispatch(renderer, 1024)
        if "llvmpipe" in ctx.info["GL_RENDERER"]:
            assert settled < 1024
            covered = int((renderer.read("position")[..., 3] > 0).sum())
            assert cut_short > covered // 2
        else:
            assert cut_short == 0
        renderer.configure(_sponza_settings(scene, spp=4))
        assert _one_dispatch(renderer, 4) == 0
    finally:
        renderer.release()


@pytest.mark.parametrize("precision", ["fp16", "fp32"])
def test_forced_small_chunks_give_the_same_mean_from_other_samples(ctx, monkeypatch,
                                                                   precision: str) -> None:
    """A debug hook: chunks of 3 samples of 16 (six dispatches, the last one short). The
    mean is the single dispatch's within noise; the samples are other ones (each chunk has
    a random stream of its own, the first one's being the single dispatch's)."""
    scene = load_scene(CORNELL)
    settings = dict(width=32, height=32, spp=16, frames=1, denoise="none", encoding="rgb",
                    precision=precision)
    single = render_layers(ctx, scene, **settings)["irradiance"]
    original = LightingPass.__init__

    def small_chunks(self, *args, **kwargs) -> None:
        original(self, *args, **kwargs)
        self.chunk_samples = 3

    monkeypatch.setattr(LightingPass, "__init__", small_chunks)
    chunked = render_layers(ctx, scene, **settings)["irradiance"]
    assert np.isfinite(chunked).all()
    assert chunked.mean() == pytest.approx(single.mean(), rel=0.03)
    assert np.mean(chunked != single) > 0.5


def test_one_sample_too_many_for_the_loop_budget_is_refused(ctx, monkeypatch) -> None:
    """Where even one sample per dispatch ends early, the render stops with one line that
    names the setting, after halving the dispatch down to one sample."""
    tries = []

    def always_cut_short(self, pool, frame) -> int:
        tries.append(self.chunk_samples)
        return 7

    monkeypatch.setattr(LightingPass, "_dispatch", always_cut_short)
    scene = load_scene(CORNELL)
    with pytest.raises(RenderError, match="--bounces") as caught:
        render_layers(ctx, scene, width=8, height=8, spp=8, frames=1)
    assert "\n" not in str(caught.value)
    assert tries == [8, 4, 2, 1]
