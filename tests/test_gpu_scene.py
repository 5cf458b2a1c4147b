"""The scene's storage buffers: what bounce rays and light sampling read."""

from __future__ import annotations

import numpy as np

from app.gl.shaders import ProgramCache
from app.gpu_scene import GpuScene, bvh_texture
from app.paths import SCENE_DIR
from app.scene import load_scene
from app.shared import BVH_TEXTURE_WIDTH, SSBO_BINDINGS
from tests.helpers import write_scene


def test_bvh_texture_holds_the_bytes_in_order(ctx) -> None:
    """16 bytes a texel, BVH_TEXTURE_WIDTH a row, the last row padded with zeros: bvh.glsl's
    texel i is at (i % width, i / width). Two rows and a part, and less than one row."""
    for texels in (2 * BVH_TEXTURE_WIDTH + 5, 3):
        words = np.arange(4 * texels, dtype=np.uint32) * 2654435761
        texture = bvh_texture(ctx, words.tobytes())
        rows = -(-texels // BVH_TEXTURE_WIDTH)
        assert texture.size == (BVH_TEXTURE_WIDTH, rows)
        back = np.frombuffer(texture.read(), np.uint32)
        assert np.array_equal(back[:len(words)], words)
        assert not back[len(words):].any()
        texture.release()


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


# A floor, a pillar, and a sphere light that moves from x = -2 to x = +2 behind it over one
# second; a quad light, overhead, that switches off at t = 0.5 s.
MOVING_LIGHT = """
[render]
size = [32, 32]
bounces = 0
[camera]
position = [0.0, 6.0, 0.01]
target = [0.0, 0.0, 0.0]
fov = 60.0
[materials.grey]
albedo = [0.5, 0.5, 0.5]
[[meshes]]
primitive = "plane"
size = [8.0, 8.0]
material = "grey"
[[meshes]]
primitive = "box"
size = [0.4, 1.5, 0.4]
translate = [0.0, 0.75, 0.0]
material = "grey"
[[lights]]
type = "sphere"
center = [-2.0, 1.0, 0.0]
radius = 0.1
radiance = [200.0, 200.0, 200.0]
[[lights.keyframes]]
time = 0.0
[[lights.keyframes]]
time = 1.0
center = [2.0, 1.0, 0.0]
[[lights]]
type = "quad"
corner = [2.5, 3.0, 2.5]
edge_u = [0.5, 0.0, 0.0]
edge_v = [0.0, 0.0, 0.5]
radiance = [50.0, 50.0, 50.0]
[[lights.keyframes]]
time = 0.0
[[lights.keyframes]]
time = 0.5
radiance = [0.0, 0.0, 0.0]
"""


def test_a_moving_light_moves_its_shadow_and_its_geometry(ctx, tmp_path) -> None:
    """The pillar's shadow lies on the side away from the light: right of it at t = 0,
    left of it at t = 1 (the lights buffer follows the keyframes), the light's triangles in
    the BVH move with it, and the switched-off quad's material row has zero radiance."""
    from tests.helpers import render_layers

    scene = load_scene(write_scene(tmp_path, MOVING_LIGHT))
    gpu = GpuScene(ctx, scene)
    try:
        (start, _), (end, _) = gpu.world_triangles(0.0), gpu.world_triangles(1.0)
        n_sphere = len(start) - len(scene.meshes[0].indices) - len(scene.meshes[1].indices) - 2
        sphere = slice(len(start) - n_sphere, len(start))  # quads first, then spheres
        np.testing.assert_allclose(end[sphere] - start[sphere], np.broadcast_to(
            [4.0, 0.0, 0.0], start[sphere].shape), atol=1e-5)
        rows = np.frombuffer(gpu.materials.read(), np.float32).reshape(-1, 8)
        assert rows[gpu.light_material(0), 4:7].min() > 0  # the quad: quads come first
        gpu.update_lights(0.75)
        rows = np.frombuffer(gpu.materials.read(), np.float32).reshape(-1, 8)
        np.testing.assert_array_equal(rows[gpu.light_material(0), 4:7], 0.0)
    finally:
        gpu.release()
    means = []
    for time in (0.0, 1.0):
        irradiance = render_layers(ctx, scene, accumulate=True, time=time, frames=16,
                                   denoise="none")["irradiance"][..., 1]
        row = irradiance[12:20]  # a band through the pillar (image x = world x)
        means.append((row[:, 2:12].mean(), row[:, 20:30].mean()))
    (left0, right0), (left1, right1) = means
    assert right0 < 0.6 * left0  # light at -x: the shadow falls to +x
    assert left1 < 0.6 * right1
