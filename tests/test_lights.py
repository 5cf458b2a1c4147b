"""Area lights are geometry for rays: rays that hit one stop there, and their bodies shadow
what lies behind them, like any opaque surface."""

from __future__ import annotations

import numpy as np

from app.bvh import build_bvh
from app.gl.shaders import ProgramCache
from app.gpu_scene import GpuScene
from app.scene import load_scene
from app.shared import MATERIAL_KINDS
from tests.helpers import render_layers, write_scene
from tests.test_bvh import _trace_gpu
from tests.test_gpu_scene import THREE_LIGHTS


def test_a_ray_toward_a_light_hits_it(ctx, tmp_path) -> None:
    """Through the BVH test kernel, on the triangles GpuScene traces: rays from below at
    each light's centre hit that light's triangles, at its distance, with the light's
    material row (kind light, its radiance); a ray past the lights hits the floor.
    (A cache of its own, not the session's `programs`: in the whole suite, a program that
    test_bvh compiled there was no longer valid here, GL_INVALID_VALUE on its uniform.)"""
    scene = load_scene(write_scene(tmp_path, THREE_LIGHTS))
    gpu = GpuScene(ctx, scene)
    try:
        triangles, materials = gpu.world_triangles(0.0)
        rows = np.frombuffer(gpu.materials.read(), np.float32).reshape(-1, 8)
        light_rows = [gpu.light_material(i) for i in range(3)]
    finally:
        gpu.release()
    # quad 0 centre (-0.75, 2, -0.75), quad 1 centre (0.75, 2, 0.75), sphere at (0, 1, 0)
    targets = np.array([[-0.75, 2.0, -0.75], [0.75, 2.0, 0.75], [0.0, 1.0, 0.0]], np.float32)
    origins = np.array([[-0.75, 0.5, -0.75], [0.75, 0.5, 0.75], [0.0, 0.2, 0.0],
                        [1.5, 1.5, -1.5]], np.float32)
    dirs = np.array([[0, 1, 0], [0, 1, 0], [0, 1, 0], [0, -1, 0]], np.float32)
    programs = ProgramCache(ctx)
    try:
        result = _trace_gpu(ctx, programs, build_bvh(triangles), materials, origins, dirs,
                            np.full(4, np.inf, np.float32))
    finally:
        programs.release()
    np.testing.assert_array_equal(result["material"], [*light_rows, 0])
    # Quads exactly; the sphere's icosphere lies inside its radius 0.1 (by < 1%).
    np.testing.assert_allclose(result["t"][:2], targets[:2, 1] - origins[:2, 1], rtol=1e-6)
    assert 0.7 * (1 - 1e-6) < result["t"][2] < 0.7 + 0.001
    np.testing.assert_allclose(result["t"][3], 1.5, rtol=1e-6)
    light = float(MATERIAL_KINDS.index("light"))
    surface = float(MATERIAL_KINDS.index("surface"))
    assert (rows[light_rows, 3] == light).all() and rows[0, 3] == surface
    np.testing.assert_allclose(rows[light_rows, 4:7], [[1.0] * 3, [4.0] * 3, [1.0] * 3])


# A floor, a ceiling, and between them a quad light emitting down (one-sided); the camera,
# above the light, looks up at the ceiling. The ceiling gets only what the floor bounces up
# (no direct light: the light faces away from it), and above the light the light's body
# is in the way. {extra}: an occluder to compare with.
OCCLUSION = """
[render]
size = [24, 24]
bounces = 1
encoding = "rgb"
[camera]
position = [0.0, 1.3, 0.0]
target = [0.0, 2.0, 0.0]
up = [0.0, 0.0, 1.0]
fov = 60.0
[materials.white]
albedo = [0.8, 0.8, 0.8]
[materials.black]
albedo = [0.0, 0.0, 0.0]
[[meshes]]
primitive = "plane"
size = [6.0, 6.0]
material = "white"
[[meshes]]
primitive = "plane"
size = [6.0, 6.0]
material = "white"
rotate = [180.0, 0.0, 0.0]
translate = [0.0, 2.0, 0.0]
{extra}
[[lights]]
type = "quad"
corner = [-0.5, 1.0, -0.5]
edge_u = [1.0, 0.0, 0.0]
edge_v = [0.0, 0.0, 1.0]
radiance = [10.0, 10.0, 10.0]
"""
# The same square as the light, 1 mm above it, black: opaque geometry that reflects nothing.
BLACK_QUAD = """
[[meshes]]
primitive = "plane"
size = [1.0, 1.0]
material = "black"
translate = [0.0, 1.001, 0.0]
"""
OCCLUSION_SETTINGS = {"frames": 256, "spp": 4, "seed": 1}


def ceiling_irradiance(ctx, path, **overrides) -> np.ndarray:
    """Converged irradiance (luma-free: rgb is grey here, so channel 1) of every pixel."""
    layers = render_layers(ctx, path, accumulate=True, **{**OCCLUSION_SETTINGS, **overrides})
    return layers["irradiance"][..., 1].astype(np.float64)


def test_a_quad_light_shadows_the_ceiling_behind_it(ctx, tmp_path) -> None:
    """The ceiling above the light converges to what it gets with a black quad just above
    the light instead: the light occludes like opaque geometry. Per-pixel differences of
    two independent renders have mean 0 where they agree; allowed: 4 standard errors of
    that mean, plus 0.5% of the level for the 1 mm offset. Measured (256 frames x 4 spp):
    0.33600 with the light, 0.33594 with the black quad; before lights were geometry, the
    light let the floor's bounce through and the ceiling here was 1.078 (3.2x)."""
    light = ceiling_irradiance(ctx, write_scene(tmp_path, OCCLUSION.format(extra=""), "a.toml"))
    black = ceiling_irradiance(ctx, write_scene(tmp_path, OCCLUSION.format(extra=BLACK_QUAD),
                                                "b.toml"), seed=2)
    diff = light - black
    standard_error = diff.std() / np.sqrt(diff.size)
    assert abs(diff.mean()) < 4 * standard_error + 0.005 * black.mean(), (
        light.mean(), black.mean(), standard_error)
    assert black.mean() > 0.05  # the floor's bounce does reach the ceiling


# A sphere light above a floor, and between them a quad light that emits up, away from the
# floor: the floor below the quad gets nothing from either light.
LIGHT_SHADOWS_LIGHT = """
[render]
size = [32, 32]
bounces = 0
encoding = "rgb"
[camera]
position = [0.0, 0.6, 3.5]
target = [0.0, 0.0, 0.0]
fov = 70.0
[materials.white]
albedo = [0.8, 0.8, 0.8]
[[meshes]]
primitive = "plane"
size = [6.0, 6.0]
material = "white"
[[lights]]
type = "sphere"
center = [0.0, 2.0, 0.0]
radius = 0.1
radiance = [10.0, 10.0, 10.0]
[[lights]]
type = "quad"
corner = [-0.5, 1.0, -0.5]
edge_u = [0.0, 0.0, 1.0]
edge_v = [1.0, 0.0, 0.0]
radiance = [10.0, 10.0, 10.0]
"""


def test_a_light_shadows_another_light(ctx, tmp_path) -> None:
    """Floor points in the quad's umbra (it ends 0.9 from the axis along x and z) see
    neither light; points outside its shadow square (beyond 1.2) get the sphere's exact
    irradiance pi L (r/D)^2 cos: the sphere's own icosphere does not shadow the points
    sampled on it."""
    # Pixel centres (no jitter): a grazing floor pixel's area spans the shadow's edge.
    layers = render_layers(ctx, write_scene(tmp_path, LIGHT_SHADOWS_LIGHT),
                           accumulate=True, jitter=False, frames=64, spp=4)
    position, irradiance = layers["position"], layers["irradiance"][..., 1]
    floor = layers["mesh_id"][..., 0] == 0
    radial = np.hypot(position[..., 0], position[..., 2])
    square = np.maximum(np.abs(position[..., 0]), np.abs(position[..., 2]))
    under = floor & (square < 0.8)
    assert under.sum() >= 20 and irradiance[under].max() == 0.0
    lit = floor & (square > 1.2)
    assert lit.sum() >= 100
    distance = np.sqrt(radial[lit] ** 2 + 4.0)
    expected = np.pi * 10.0 * (0.1 / distance) ** 2 * (2.0 / distance)
    # The sphere gets 11% of the light picks (by power): noisy per pixel, so the mean ratio
    # is compared within 4 standard errors of it.
    ratio = irradiance[lit] / expected
    assert abs(ratio.mean() - 1.0) < 4 * ratio.std() / np.sqrt(ratio.size), ratio.mean()
    # To the camera a light is its emitted radiance in beauty: the sphere (mesh 2) is
    # radiance 10, the quad (mesh 1) is seen from behind, where it does not emit.
    mesh_id, beauty = layers["mesh_id"][..., 0], layers["beauty"][..., :3]
    assert (mesh_id == 1).sum() >= 2 and (mesh_id == 2).sum() >= 2
    np.testing.assert_array_equal(beauty[mesh_id == 2], 10.0)
    np.testing.assert_array_equal(beauty[mesh_id == 1], 0.0)
