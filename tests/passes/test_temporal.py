"""Temporal accumulation against the numpy reference; disocclusion, resets, non-finite input."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from app import packing
from app.gl.shaders import ProgramCache
from app.passes.temporal import TemporalPass, motion_floor
from app.renderer import Renderer
from app.scene import load_scene
from app.settings import RenderSettings
from app.shared import MAX_HISTORY
from tests import reference
from tests.passes import harness

SIZE = (12, 9)


def mean_and_square(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """Valid moments (E[l], E[l^2]): the variance E[l^2] - E[l]^2 >= 0."""
    mean = rng.uniform(0, 2, shape)
    return np.stack([mean, mean ** 2 + rng.uniform(0, 0.5, shape)], -1)


def _scene_images(rng: np.random.Generator) -> tuple[dict, dict]:
    w, h = SIZE
    normal = np.zeros((h, w, 3))
    normal[..., 2] = 1.0
    normal = packing.stored_normals(normal).astype(np.float64)  # as the G-buffer holds it
    position = np.zeros((h, w, 4))
    position[..., 3] = 1.0  # mesh id 0 everywhere ...
    position[:, 8:, 3] = 2.0  # ... but mesh 1 on the right
    depth = np.stack([np.full((h, w), 2.0), np.full((h, w), 0.01)], -1)
    previous = {"linear_depth": depth.copy(), "normal_geometric": normal.copy(),
                "position": position.copy()}
    previous["position"][1:6, 1:7, 3] = 2.0  # a patch that was another mesh: disoccluded
    previous["linear_depth"][4:9, 0:4, 0] = 3.0  # a region whose depth jumped: rejected
    Y = rng.uniform(0.1, 4.0, (h, w))
    v = rng.normal(size=(h, w, 3))
    v *= (Y * rng.uniform(0, 1, (h, w)) / np.linalg.norm(v, axis=-1))[..., None]
    history_Y = rng.uniform(0.1, 4.0, (h, w))
    current = {"v_I": np.concatenate([v, Y[..., None]], -1),
               "CoCg": rng.uniform(-0.2, 0.2, (h, w, 2)),
               "linear_depth": depth, "normal_geometric": normal, "position": position,
               # exact in fp16, the motion vectors' format
               "motion": np.stack([np.full((h, w), 0.25), np.full((h, w), -0.625)], -1)}
    history_v = rng.normal(size=(h, w, 3))
    history_v *= (history_Y * rng.uniform(0, 1, (h, w))
                  / np.linalg.norm(history_v, axis=-1))[..., None]  # valid T: |v| <= Y
    previous |= {"v_I": np.concatenate([history_v, history_Y[..., None]], -1),
                 "CoCg": rng.uniform(-0.2, 0.2, (h, w, 2)),
                 # E[l^2] >= E[l]^2, as the moments texture gives them back (fp32, _run's)
                 "moments": packing.stored_moments(mean_and_square(rng, (h, w)), "fp32"),
                 "history_length": rng.integers(1, 10, (h, w))[..., None].astype(float)}
    return current, previous


def _run(ctx, current: dict, previous: dict, reset: bool = False, **settings):
    s = dataclasses.replace(RenderSettings(), precision="fp32", **settings)
    temporal = TemporalPass(ctx, ProgramCache(ctx), s, "T_temporal")
    pool = harness.allocate(ctx, SIZE, temporal)
    temporal.begin_frame(pool, reset=True)  # no swap: the images below are the history
    temporal._reset = reset
    harness.run(pool, temporal, {
        "T_noisy.v_I": current["v_I"], "T_noisy.CoCg": current["CoCg"],
        "T_history.v_I": previous["v_I"], "T_history.CoCg": previous["CoCg"],
        "moments_history": previous["moments"],
        "history_length_history": previous["history_length"],
        **reference.gbuffer_textures(current), "motion": current["motion"],
        "previous_edges": reference.pack_edges(previous)})
    out = {name: harness.read(pool, f"T_temporal.{name}") for name in ("v_I", "CoCg")}
    out["moments"] = harness.read(pool, "moments")[..., :2]
    out["history_length"] = harness.read(pool, "history_length")[..., 0]
    pool.release()
    return out


@pytest.mark.parametrize(("reset", "history_clamp", "firefly_clamp", "moments"),
                         [(False, 0.0, 0.0, "nearest"), (True, 0.0, 0.0, "nearest"),
                          (False, 0.0, 0.0, "bilinear"), (False, 1.0, 0.0, "nearest"),
                          (False, 0.0, 1.5, "nearest"), (False, 0.5, 1.2, "bilinear")])
def test_temporal_blend_matches_numpy(ctx, reset: bool, history_clamp: float,
                                      firefly_clamp: float, moments: str) -> None:
    current, previous = _scene_images(np.random.default_rng(1))
    gpu = _run(ctx, current, previous, reset=reset, alpha=0.2, alpha_moments=0.3,
               history_clamp=history_clamp, firefly_clamp=firefly_clamp,
               moments_reprojection=moments)
    ref = reference.temporal_accumulate(current, previous, 0.2, 0.3, reset=reset,
                                        history_clamp=history_clamp,
                                        firefly_clamp=firefly_clamp,
                                        moments_nearest=moments == "nearest")
    if history_clamp or firefly_clamp:  # the clamps act on this data
        plain = reference.temporal_accumulate(current, previous, 0.2, 0.3)
        assert np.abs(plain["v_I"] - ref["v_I"]).max() > 1e-2
    for key in ("v_I", "CoCg", "moments", "history_length"):
        np.testing.assert_allclose(gpu[key], ref[key], rtol=1e-5, atol=1e-5, err_msg=key)


def test_catmull_rom_history_matches_numpy(ctx) -> None:
    """history_resampling = catmull_rom (include/history_resample.glsl): the 4x4 taps where
    all pass the tests, else bilinear; clamped to the bilinear taps' range with |v| <= Y."""
    current, previous = _scene_images(np.random.default_rng(3))
    gpu = _run(ctx, current, previous, alpha=0.2, alpha_moments=0.3,
               history_resampling="catmull_rom")
    ref = reference.temporal_accumulate(current, previous, 0.2, 0.3, catmull_rom=True)
    plain = reference.temporal_accumulate(current, previous, 0.2, 0.3)
    changed = np.abs(plain["v_I"] - ref["v_I"]).max(-1) > 1e-3
    assert changed.sum() >= 4, "the Catmull-Rom path must act on this data"
    assert (~changed).sum() >= 10, "and fall back to bilinear near invalid taps"
    for key in ("v_I", "CoCg", "moments", "history_length"):
        np.testing.assert_allclose(gpu[key], ref[key], rtol=1e-5, atol=1e-5, err_msg=key)
    assert (np.linalg.norm(gpu["v_I"][..., :3], axis=-1) <= gpu["v_I"][..., 3] * (1 + 1e-6)
            + 1e-7).all()


def test_alpha_motion_is_the_floor_where_the_pixel_moved(ctx) -> None:
    """alpha_motion: the blend floor of moving pixels only; a still pixel keeps alpha."""
    current, previous = _scene_images(np.random.default_rng(4))
    current["motion"][:, :4] = 0.0  # the left columns did not move
    gpu = _run(ctx, current, previous, alpha=0.2, alpha_moments=0.3, alpha_motion=0.6)
    ref = reference.temporal_accumulate(current, previous, 0.2, 0.3, alpha_motion=0.6)
    plain = reference.temporal_accumulate(current, previous, 0.2, 0.3, alpha_motion=0.0)
    changed = np.abs(plain["v_I"] - ref["v_I"]).max(-1) > 1e-3
    assert changed[:, 4:].sum() >= 10 and not changed[:, :4].any()
    for key in ("v_I", "CoCg", "moments", "history_length"):
        np.testing.assert_allclose(gpu[key], ref[key], rtol=1e-5, atol=1e-5, err_msg=key)


def test_motion_floor_is_alpha_motion_up_to_128_pixels_high_then_falls_as_sqrt() -> None:
    assert [motion_floor(0.5, h) for h in (9, 64, 128)] == [0.5, 0.5, 0.5]
    np.testing.assert_allclose([motion_floor(0.5, h) for h in (256, 512, 720)],
                               [0.5 / 2 ** 0.5, 0.25, 0.5 * (128 / 720) ** 0.5])


def test_the_moving_pixels_floor_follows_the_image_height_through_a_resize(ctx) -> None:
    """The temporal and variance passes' u_alpha_motion is motion_floor of the image they
    run on: a renderer resized from 64 to 512 pixels high halves it."""
    scene = load_scene(Path(__file__).parents[1] / "data" / "scenes" / "sunlit_plane.toml")
    settings = dataclasses.replace(scene.settings, width=16, height=64, alpha_motion=0.6)
    renderer = Renderer(ctx, scene, settings)
    try:
        seen = []
        for height in (64, 512):
            if height != renderer.size[1]:
                renderer.resize(16, height)
            renderer.render(0.0)
            seen.append({p.name: p.shader["u_alpha_motion"].value for p in renderer.passes
                         if p.name in ("temporal", "variance")})
    finally:
        renderer.release()
    assert seen[0] == pytest.approx({"temporal": 0.6, "variance": 0.6})
    assert seen[1] == pytest.approx({"temporal": 0.3, "variance": 0.3})


def test_disocclusion_restarts_history(ctx) -> None:
    current, previous = _scene_images(np.random.default_rng(2))
    gpu = _run(ctx, current, previous)
    # Moving by (+0.25, -0.625) px, pixel (3, 3)'s bilinear taps and the 3x3 search around
    # them all lie in the patch that was another mesh.
    assert gpu["history_length"][3, 3] == 1.0
    np.testing.assert_allclose(gpu["v_I"][3, 3], current["v_I"][3, 3], rtol=1e-6)
    assert gpu["history_length"][6, 1] == 1.0, "a depth jump must reject history"
    assert (gpu["history_length"][0, 0] > 1.0)


@pytest.mark.parametrize("clamps", [0.0, 1.0])
def test_non_finite_input_never_enters_history(ctx, clamps: float) -> None:
    """Also with both clamps on: a non-finite neighbour is left out of the 3x3."""
    current, previous = _scene_images(np.random.default_rng(3))
    current["v_I"][1, 1] = [np.nan, 0, 0, 1]
    current["v_I"][4, 6] = [0, 0, 0, np.inf]
    current["CoCg"][7, 9] = [-np.inf, 0]
    gpu = _run(ctx, current, previous, history_clamp=clamps, firefly_clamp=clamps)
    for key in ("v_I", "CoCg", "moments"):
        assert np.isfinite(gpu[key]).all(), key
    assert (gpu["v_I"][1, 1] == 0).all() and (gpu["v_I"][4, 6] == 0).all()


def _gbuffer_at(ctx, renderer, time: float) -> dict[str, np.ndarray]:
    renderer.render(time)
    names = ("edges", "depth_derivative", "normal_geometric", "position", "motion")
    return {name: harness.read(renderer.pool, name) for name in names}


def test_reprojection_follows_a_known_camera_motion(ctx) -> None:
    """History holding each pixel's own coordinates comes back as the coordinates the
    motion vectors point to, wherever the surface was visible in both frames."""
    from app.paths import SCENE_DIR
    from app.renderer import Renderer
    from app.scene import load_scene

    scene = load_scene(SCENE_DIR / "animated.toml")
    size = (40, 30)
    renderer = Renderer(ctx, scene, dataclasses.replace(
        scene.settings, width=size[0], height=size[1], denoise="none"))
    try:
        previous = _gbuffer_at(ctx, renderer, 0.5)
        current = _gbuffer_at(ctx, renderer, 0.6)
    finally:
        renderer.release()
    h, w = size[1], size[0]
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    Y = 1e4
    history = np.stack([xs, ys, np.zeros_like(xs), np.full_like(xs, Y)], -1)
    # (alpha_motion 0: the history alone, though every pixel moved)
    s = dataclasses.replace(RenderSettings(), precision="fp32", alpha=1e-3, alpha_moments=1e-3,
                            alpha_motion=0.0)
    temporal = TemporalPass(ctx, ProgramCache(ctx), s, "T_temporal")
    pool = harness.allocate(ctx, size, temporal)
    temporal.begin_frame(pool, reset=True)
    temporal._reset = False
    harness.run(pool, temporal, {
        "T_noisy.v_I": np.zeros((h, w, 4)), "T_noisy.CoCg": np.zeros((h, w, 2)),
        "T_history.v_I": history, "T_history.CoCg": np.zeros((h, w, 2)),
        "moments_history": np.zeros((h, w, 2)),
        "history_length_history": np.full((h, w, 1), 63.0),
        **current, "previous_edges": previous["edges"]})
    out = harness.read(pool, "T_temporal.v_I")
    length = harness.read(pool, "history_length")[..., 0]
    pool.release()
    kept = length > 1.0
    assert kept.mean() > 0.5
    coords = out[..., :2] / (1.0 - 1.0 / MAX_HISTORY)  # alpha = max(1/64, 1e-3)
    expected = np.stack([xs, ys], -1) + current["motion"]
    error = np.abs(coords - expected).max(-1)[kept]
    # Bilinear taps reproduce a linear ramp exactly where all four taps are valid (measured:
    # 78% of the kept pixels here); where some are rejected the rest renormalise, and the
    # 3x3 fallback stays within 1.5 pixels.
    assert np.mean(error < 0.05) > 0.7
    assert error.max() < 1.5
