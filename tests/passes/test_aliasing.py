"""Texture aliasing over a frame's lifetimes (app/passes/lifetimes.py): textures alive at
the same time never share memory, a texture read next frame never shares it, and every
EXR layer is the same with aliasing on as with every texture its own."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import app.renderer
from app.bench.scaling import memory_per_pixel
from app.passes.base import Pass, Resource, scaled_size
from app.passes.lifetimes import aliases, in_place
from app.paths import shipped_scene
from app.renderer import Renderer
from app.scene import load_scene

SIZE = 24
CHANGES = {"t_fp16": {}, "sh_fp32": {"encoding": "sh", "precision": "fp32"},
           "rgb": {"encoding": "rgb"}, "feedback_atrous": {"feedback": "atrous"},
           "asvgf": {"temporal": "asvgf"}, "one_step": {"atrous_iterations": 1},
           "guided": {"sampling": "guided"}, "guided_histogram": {"sampling": "guided_histogram"}}
# What the temporal, gradient and lighting (--sampling guided, guided_histogram) passes read
# next frame, whatever the settings.
READ_NEXT_FRAME = ("moments", "history_length", "edges", "gradient_luma", "sampling_guide",
                   "sampling_guide_moment", "sampling_guide_surface",
                   *(f"sampling_guide_bins{i}" for i in range(4)))


def _renderer(ctx, changes: dict, stage_layers: bool, accumulate: bool = False) -> Renderer:
    scene = load_scene(shipped_scene("cornell"))
    settings = dataclasses.replace(scene.settings, width=SIZE, height=SIZE, spp=1, **changes)
    return Renderer(ctx, scene, settings, accumulate=accumulate, stage_layers=stage_layers)


def _uses(renderer: Renderer) -> dict[str, set[int]]:
    """Per texture the indices of the passes that read or write it; -1 stands for last
    frame (history), len(passes) for after the frame (read next frame or by layers())."""
    uses: dict[str, set[int]] = {}
    end = len(renderer.passes)
    for index, p in enumerate(renderer.passes):
        for name in (*p.inputs, *p.outputs, *p.samplers.values(), *p.images.values()):
            uses.setdefault(name, set()).add(index)
        for name in p.history:
            uses.setdefault(name, set()).update((-1, index))
    for name in renderer.kept() | _read_next_frame(renderer):
        uses.setdefault(name, set()).update((-1, end) if name in _read_next_frame(renderer)
                                            else (end,))
    return {name: indices for name, indices in uses.items() if name in renderer.pool}


def _read_next_frame(renderer: Renderer) -> set[str]:
    feedback = renderer.plan.history_source
    signals = ([f"{feedback}.v_I", f"{feedback}.CoCg"] if feedback else []) + (
        [f"T_mean.{part}" for part in ("v_I", "CoCg")] + ["T_mean_frames"]
        if renderer.plan.has("accumulate") else [])
    return {n for n in (*READ_NEXT_FRAME, *signals) if n in renderer.pool}


def _written_in_place(renderer: Renderer, a: str, b: str, uses: dict[str, set[int]]) -> bool:
    """Whether a and b are an in-place pair (Pass.in_place, applied): then the output's
    first use in the frame is the pass that declares it, the input's last."""
    pairs = in_place(renderer.passes, renderer.kept())
    if pairs.get(a) != b and pairs.get(b) != a:
        return False
    output, source = (a, b) if pairs.get(a) == b else (b, a)
    index = next(i for i, p in enumerate(renderer.passes) if output in p.in_place)
    assert max(uses[source]) == index == min(i for i in uses[output] if i >= 0), (a, b)
    return True


def _sharing(renderer: Renderer) -> list[tuple[str, str]]:
    pool = renderer.pool
    names = pool.names
    return [(a, b) for i, a in enumerate(names) for b in names[i + 1:]
            if pool[a].glo == pool[b].glo]


@pytest.mark.parametrize("stage_layers", [True, False])
@pytest.mark.parametrize("case", [*CHANGES, "accumulate"])
def test_textures_alive_together_never_share(ctx, case, stage_layers) -> None:
    renderer = _renderer(ctx, CHANGES.get(case, {}), stage_layers, accumulate=case == "accumulate")
    try:
        for frame in range(3):  # the swaps move textures between names: check after each
            uses, carried = _uses(renderer), _read_next_frame(renderer)
            shared = _sharing(renderer)
            for p in renderer.passes:  # every name, aliases too, at its declared size
                for name, resource in {**p.outputs, **p.history}.items():
                    assert renderer.pool[name].size == scaled_size(renderer.size,
                                                                   resource.scale), name
            for a, b in shared:
                if _written_in_place(renderer, a, b, uses):
                    continue
                assert a not in carried and b not in carried, (frame, a, b)
                assert max(uses[a]) < min(uses[b]) or max(uses[b]) < min(uses[a]), (frame, a, b)
            renderer.render(frame / 24.0)
        if case in ("t_fp16", "sh_fp32") and not stage_layers:
            assert shared, "nothing aliased: the test would pass without aliasing"
    finally:
        renderer.release()


@pytest.mark.parametrize("stage_layers", [True, False])
@pytest.mark.parametrize("case", ["t_fp16", "feedback_atrous", "asvgf"])
def test_layers_are_the_same_with_aliasing(ctx, monkeypatch, case, stage_layers) -> None:
    """Three frames (history read, swapped and aliased) give the same layers as a pool
    where every texture has memory of its own."""
    def render() -> dict[str, np.ndarray]:
        renderer = _renderer(ctx, CHANGES[case], stage_layers)
        try:
            renderer.run(3)
            return {k: v for k, (v, _) in renderer.layers().items()}
        finally:
            renderer.release()

    aliased = render()
    monkeypatch.setattr(app.renderer, "aliases", lambda passes, keep: {})
    separate = render()
    assert aliased.keys() == separate.keys()
    assert {"noisy", "temporal", "variance"} <= aliased.keys() or not stage_layers
    for layer, pixels in separate.items():
        np.testing.assert_array_equal(aliased[layer], pixels, err_msg=layer)


@pytest.mark.parametrize(("changes", "stage_layers", "in_place_expected"), [
    ({}, False, True), ({"encoding": "rgb"}, False, True), ({}, True, False),
    ({"firefly_clamp": 4.0}, False, False), ({"history_clamp": 2.0}, False, False)])
def test_temporal_blend_takes_the_noisy_signals_memory_only_where_it_may(
        ctx, changes, stage_layers, in_place_expected) -> None:
    """The temporal blend writes over this frame's noisy signal (12 bytes a pixel at
    t/fp16) where nothing reads that after it: not with the EXR's stage layers (the noisy
    layer), nor with a clamp (its 3x3 of the signal)."""
    renderer = _renderer(ctx, changes, stage_layers)
    try:
        shared = renderer.pool["T_temporal.v_I"].glo == renderer.pool["T_noisy.v_I"].glo
        assert shared == in_place_expected
        renderer.run(2)  # the swaps keep the pair on one texture
        assert (renderer.pool["T_temporal.v_I"].glo
                == renderer.pool["T_noisy.v_I"].glo) == in_place_expected
    finally:
        renderer.release()


def _pass(name: str, outputs: dict[str, Resource], reads: tuple[str, ...] = ()) -> Pass:
    p = Pass()
    p.name, p.outputs, p.samplers = name, outputs, {f"u_{t}": t for t in reads}
    return p


def test_only_textures_of_one_format_and_size_share() -> None:
    """Disjoint lifetimes share memory only at the same format and Resource.scale: a
    full-size texture never takes a stratum grid's (nor the reverse)."""
    full, coarse = Resource("rg16f", "full size"), Resource("rg16f", "a third a side", 3)
    passes = [_pass("a", {"x": full, "g": coarse}), _pass("b", {}, ("x", "g")),
              _pass("c", {"y": coarse, "z": full, "w": Resource("rg16f", "", 2)}),
              _pass("d", {}, ("y", "z", "w"))]
    assert aliases(passes) == {"y": "g", "z": "x"}


def test_t_fp16_frame_within_issue_15s_memory_target(ctx) -> None:
    """Issue 15's memory targets in the bench's table (docs/memory.md): with either temporal
    filter (A-SVGF's gradients on the stratum grid), a t/fp16 frame at most 120 bytes per
    pixel and the signal and the denoiser's own textures at most 53 (96 and 46 with SVGF,
    100.2 and 48.2 with A-SVGF: the a-trous ping-pong's second signal in previous_edges'
    memory, docs/memory.md "Edges in half floats")."""
    memory = memory_per_pixel(ctx, load_scene(shipped_scene("cornell")))
    for key in ("t/fp16/svgf", "t/fp16/asvgf"):
        assert memory[key]["all_bytes"] <= 120, (key, memory[key])
        assert memory[key]["denoiser_bytes"] <= 53, (key, memory[key])
