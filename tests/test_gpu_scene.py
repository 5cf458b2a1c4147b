"""The scene's storage buffers: what bounce rays and light sampling read."""

from __future__ import annotations

import numpy as np

from app.gl.shaders import ProgramCache
from app.gpu_scene import GpuScene
from app.paths import SCENE_DIR
from app.scene import load_scene
from app.shared import SSBO_BINDINGS
from tests.helpers import write_scene


def test_material_rows_follow_material_indices(ctx) -> None:
    """Row i is material i (albedo, emission), whatever order the meshes use them in:
    the Cornell box's seven meshes use its three materials out of order."""
    scene = load_scene(SCENE_DIR / "cornell.toml")
    gpu = GpuScene(ctx, scene)
    try:
        rows = np.frombuffer(gpu.materials.read(), np.float32).reshape(-1, 8)
    finally:
        gpu.release()
    n_lights = len(scene.quad_lights) + len(scene.sphere_lights)
    assert len(rows) == len(scene.materials) + n_lights  # then one row per light
    for row, material in zip(rows, scene.materials, strict=False):
        np.testing.assert_allclose(row[:3], material.albedo, rtol=1e-6)
        np.testing.assert_allclose(row[4:7], material.emission, rtol=1e-6)


# Three area lights of different power (luma x area): 1 x 0.25, 4 x 0.25, and a sphere of
# luma 1 and area 4 pi 0.1^2, so power shares of about 0.155, 0.62 and 0.195.
THREE_LIGHTS = """
[camera]
position = [0.0, 3.0, 3.0]
target = [0.0, 0.0, 0.0]
fov = 40.0
[materials.grey]
albedo = [0.5, 0.5, 0.5]
[[meshes]]
primitive = "plane"
size = [4.0, 4.0]
material = "grey"
[[lights]]
type = "quad"
corner = [-1.0, 2.0, -1.0]
edge_u = [0.5, 0.0, 0.0]
edge_v = [0.0, 0.0, 0.5]
radiance = [1.0, 1.0, 1.0]
[[lights]]
type = "quad"
corner = [0.5, 2.0, 0.5]
edge_u = [0.5, 0.0, 0.0]
edge_v = [0.0, 0.0, 0.5]
radiance = [4.0, 4.0, 4.0]
[[lights]]
type = "sphere"
center = [0.0, 1.0, 0.0]
radius = 0.1
radiance = [1.0, 1.0, 1.0]
"""


def test_light_sampling_picks_lights_by_power(ctx, tmp_path) -> None:
    """The lighting shader's own pick (include/lights.glsl, through a test kernel) on 20000
    random numbers: each light's frequency matches its power share (chi-square, 2 degrees
    of freedom, below 13.8: p = 0.001), and the probability it reports is that share."""
    scene = load_scene(write_scene(tmp_path, THREE_LIGHTS))
    gpu = GpuScene(ctx, scene)
    power = gpu.area_light_power()
    share = power / power.sum()
    assert len(share) == 3 and share.max() / share.min() > 3  # distinct, unequal powers
    n = 20000
    randoms = np.random.default_rng(7).random(n, dtype=np.float32)
    program = ProgramCache(ctx).compute("tests/light_pick.comp", {
        "NUM_AREA_LIGHTS": 3, "NUM_QUAD_LIGHTS": 2})
    source, result = ctx.buffer(randoms.tobytes()), ctx.buffer(reserve=n * 8)
    try:
        gpu.lights.bind_to_storage_buffer(SSBO_BINDINGS["LIGHTS"])
        source.bind_to_storage_buffer(0)
        result.bind_to_storage_buffer(1)
        program["count"] = n
        program.run((n + 63) // 64)
        ctx.memory_barrier()
        picks = np.frombuffer(result.read(), np.float32).reshape(n, 2)
    finally:
        for obj in (gpu, source, result, program):
            obj.release()
    index = picks[:, 0].astype(int)
    counts = np.bincount(index, minlength=3)
    expected = share * n
    chi_square = float(np.sum((counts - expected) ** 2 / expected))
    assert chi_square < 13.8, (counts, expected)
    np.testing.assert_allclose(picks[:, 1], share[index], rtol=1e-5)
