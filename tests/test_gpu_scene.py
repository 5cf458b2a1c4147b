"""The scene's storage buffers: what bounce rays and light sampling read."""

from __future__ import annotations

import numpy as np

from app.gpu_scene import GpuScene
from app.paths import SCENE_DIR
from app.scene import load_scene


def test_material_rows_follow_material_indices(ctx) -> None:
    """Row i is material i (bounce albedo, emission), whatever order the meshes use them in:
    the Cornell box's seven meshes use its three materials out of order."""
    scene = load_scene(SCENE_DIR / "cornell.toml")
    gpu = GpuScene(ctx, scene)
    try:
        rows = np.frombuffer(gpu.materials.read(), np.float32).reshape(-1, 8)
    finally:
        gpu.release()
    assert len(rows) == len(scene.materials)
    for row, material in zip(rows, scene.materials, strict=True):
        np.testing.assert_allclose(row[:3], material.albedo, rtol=1e-6)
        np.testing.assert_allclose(row[4:7], material.emission, rtol=1e-6)


def test_light_sampling_cdf_by_power(ctx) -> None:
    scene = load_scene(SCENE_DIR / "normalmap.toml")
    gpu = GpuScene(ctx, scene)
    try:
        rows = np.frombuffer(gpu.lights.read(), np.float32).reshape(-1, 16)
    finally:
        gpu.release()
    assert rows[-1, 15] == 1.0  # the last light closes the CDF
