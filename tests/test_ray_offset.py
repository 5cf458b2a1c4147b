"""Ray origins off surfaces (include/ray_offset.glsl, docs/ray_offset.md): the shader's
offset_ray_origin against its numpy mirror, no self-intersection from points computed as
the lighting pass computes them, and the two rendered hard cases, a wall lit at 84 degrees
under a thin overhang (where a scene-sized offset let the sun under the overhang) and a
tilted plane 1000 units from the origin (where a too small one would shadow it)."""

from __future__ import annotations

import numpy as np
import pytest

from app.bench.rays import cone_directions, false_hits_of, surface_rays
from app.bvh import build_bvh
from app.gl.shaders import ProgramCache
from app.ray_offset import offset_ray_origin, ray_offset_floor
from app.shared import RAY_OFFSET_ULPS
from tests.helpers import render_layers, write_scene
from tests.kernels import run_ray_offset
from tests.test_bvh import _trace_gpu


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_shader_matches_the_mirror_bit_for_bit(ctx, programs) -> None:
    """Coordinates from 1e-30 to 1e6 of both signs, zeros, and the near-zero threshold's
    neighbours; random normals and the axes; floors from 2^-40 to 2^-4."""
    rng = np.random.default_rng(4)
    n = 4096
    points = (rng.choice([-1.0, 1.0], (n, 3)) * 10.0 ** rng.uniform(-30, 6, (n, 3)))
    points[:64] = 0.0
    floors = 2.0 ** rng.integers(-40, -3, n)
    threshold = floors * 2.0 ** 23 / RAY_OFFSET_ULPS
    edge = slice(64, 512)
    points[edge] = (threshold[edge, None] * rng.choice([-1.0, 1.0], (448, 3))
                    * (1.0 + rng.integers(-2, 3, (448, 3)) * 2.0 ** -23))
    normals = _unit(rng.normal(size=(n, 3)))
    normals[512:518] = np.concatenate([np.eye(3), -np.eye(3)])
    points, normals = points.astype(np.float32), normals.astype(np.float32)
    shader = run_ray_offset(ctx, programs, points, normals, floors.astype(np.float32))
    mirror = offset_ray_origin(points, normals, floors[:, None])
    np.testing.assert_array_equal(shader.view(np.uint32), mirror.view(np.uint32))
    # and it moves each coordinate towards the normal's side, never across the surface
    moved = (mirror.astype(np.float64) - points) * normals
    assert (moved >= 0).all() and (np.einsum("ij,ij->i", mirror - points.astype(np.float64),
                                             normals) > 0).all()


def _soups(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Triangles of all sizes and shapes (slivers too), near the origin and 1000 units from
    it; and a tilted square of two large triangles centred on the origin, where coordinates
    near 0 are computed from large ones."""
    centres = rng.uniform(-1, 1, (3000, 1, 3))
    sizes = 10.0 ** rng.uniform(-3, 0.5, (3000, 1, 1))
    shapes = rng.normal(size=(3000, 3, 3)) * np.array([1.0, 1.0, 1e-3])[rng.integers(0, 3, (
        3000, 1, 1))]
    local = centres + sizes * shapes
    square = np.array([[-20.0, -20.0], [20.0, -20.0], [20.0, 20.0], [-20.0, 20.0]])
    flat = square[[[0, 1, 2], [0, 2, 3]]]
    u = _unit(np.array([0.8, -0.3, 0.1]))
    v = _unit(np.cross(_unit(np.array([0.3, 0.8, 0.52])), u))
    return {"near the origin": local, "1000 units away": local + 1000.0,
            "through the origin": flat[..., :1] * u + flat[..., 1:] * v}


@pytest.mark.parametrize("soup", ["near the origin", "1000 units away", "through the origin"])
def test_no_self_intersection_at_grazing_angles(ctx, soup: str) -> None:
    """200k grazing rays from points on the triangles, through bvh.glsl: none hits its own
    triangle or one behind its origin. Without the offset about a third do (so the test can
    fail), and without the floor, from points near 0 of large triangles, some do."""
    rng = np.random.default_rng(7)
    triangles = _soups(rng)[soup].astype(np.float32)
    bvh = build_bvh(triangles)
    extent = float(np.linalg.norm(np.ptp(triangles.reshape(-1, 3), axis=0)))
    source, points, normals, dirs = surface_rays(triangles, 200_000, rng)
    programs = ProgramCache(ctx)  # a cache of its own, as tests/test_lights.py says why
    materials = np.zeros(len(triangles), np.int32)

    def false_hits(origins: np.ndarray) -> int:
        hits = _trace_gpu(ctx, programs, bvh, materials, origins, dirs,
                          np.full(len(origins), np.inf, np.float32))["triangle"]
        return int(false_hits_of(triangles, source, origins.astype(np.float64), dirs,
                               hits).sum())

    try:
        assert false_hits(offset_ray_origin(points, normals, ray_offset_floor(extent))) == 0
        assert false_hits(points) > 0.2 * len(points)
        if soup == "through the origin":
            assert false_hits(offset_ray_origin(points, normals, 0.0)) > 0
    finally:
        programs.release()


# A wall facing +z (x -2..2, y -1..3) under a 1 cm plate reaching 5 cm out at y = 1, and a
# floor 30 m wide that makes the scene's extent Sponza's (the old offset, 1e-4 of it, was
# 4.3 mm). The sun is 84 degrees from the wall's normal: its rays from the wall at y clear
# the plate's lip by (1 - y) cot(84) - 0.05, zero at y = 0.5245, a few mm across the view.
OVERHANG = """
[render]
size = [32, 32]
bounces = 0
[camera]
position = [0.0, 0.5245, 1.5]
target = [0.0, 0.5245, 0.0]
fov = 7.6
[materials.grey]
albedo = [0.5, 0.5, 0.5]
[[meshes]]
primitive = "plane"
size = [4.0, 4.0]
rotate = [90.0, 0.0, 0.0]
translate = [0.0, 1.0, 0.0]
material = "grey"
[[meshes]]
primitive = "box"
size = [4.0, 0.01, 0.05]
translate = [0.0, 1.005, 0.025]
material = "grey"
[[meshes]]
primitive = "plane"
size = [30.0, 30.0]
translate = [0.0, -1.0, 0.0]
material = "grey"
[sun]
direction = [0.0, 0.9945219, 0.1045285]
irradiance = [1.0, 1.0, 1.0]
"""


def test_grazing_sun_under_a_thin_overhang_matches_the_analytic_answer(ctx, tmp_path) -> None:
    """Per image row (32 pixels) the converged sun irradiance on the wall equals the exact
    one at the G-buffer's points, the sun's cone integrated numerically: within 0.02 of the
    unshadowed irradiance in every row (the noise of a row's 8192 samples is about 0.004;
    the old offset's answer was up to 0.7 off, its shadow edge 4 cm lower)."""
    layers = render_layers(ctx, write_scene(tmp_path, OVERHANG), accumulate=True, frames=64,
                           spp=4, jitter=False)
    wall = (layers["mesh_id"][..., 0] == 0)
    assert wall.all()
    y = layers["position"][..., 1].astype(np.float64)
    dirs = cone_directions(_unit(np.array([0.0, 0.9945219, 0.1045285])), 0.27, 4096)
    # a ray from (x, y, 0) clears the lip when, at y = 1, it is more than 5 cm out
    clears = (1.0 - y[..., None]) * dirs[:, 2] / dirs[:, 1] > 0.05
    exact = (clears * dirs[:, 2]).mean(-1)
    full = dirs[:, 2].mean()
    rendered = layers["irradiance"][..., 1]
    assert exact.min() < 0.05 * full and exact.max() > 0.95 * full  # the edge is in view
    rows = np.abs(rendered.mean(1) - exact.mean(1)) / full
    assert rows.max() < 0.02, rows.round(3)


# A 10 x 10 plane 1000 units from the origin, tilted, lit 80 degrees from its normal by a
# sun 0.001 degrees wide: every sample sees the sun, so every pixel's irradiance is E cos.
FAR_PLANE = """
[render]
size = [32, 32]
bounces = 0
[camera]
position = [1000.5, 1006.0, 1001.0]
target = [1000.0, 1000.0, 1000.0]
fov = 40.0
[materials.grey]
albedo = [0.5, 0.5, 0.5]
[[meshes]]
primitive = "plane"
size = [10.0, 10.0]
rotate = [17.0, 0.0, 23.0]
translate = [1000.0, 1000.0, 1000.0]
material = "grey"
[sun]
direction = [{x}, {y}, {z}]
irradiance = [1.0, 1.0, 1.0]
angular_radius = 0.001
"""


def test_plane_1000_units_away_has_no_shadow_acne(ctx, tmp_path) -> None:
    """Not one of each pixel's 64 samples shadowed: the irradiance is E cos(80 deg) in every
    pixel to within a fifth of one sample's share."""
    rx, rz = np.radians(17.0), np.radians(23.0)
    normal = np.array([[np.cos(rz), -np.sin(rz), 0], [np.sin(rz), np.cos(rz), 0], [0, 0, 1]]) @ (
        np.array([[1, 0, 0], [0, np.cos(rx), -np.sin(rx)], [0, np.sin(rx), np.cos(rx)]])
        @ np.array([0.0, 1.0, 0.0]))
    tangent = _unit(np.cross(normal, [0.0, 0.0, 1.0]))
    sun = np.cos(np.radians(80.0)) * normal + np.sin(np.radians(80.0)) * tangent
    text = FAR_PLANE.format(x=sun[0], y=sun[1], z=sun[2])
    layers = render_layers(ctx, write_scene(tmp_path, text), accumulate=True, frames=16,
                           spp=4, jitter=False)
    plane = layers["mesh_id"][..., 0] == 0
    assert plane.all()
    # (the G-buffer's geometric normal, from positions 1000 units out, is 1e-3 off)
    np.testing.assert_allclose(layers["normal_geometric"][plane], np.broadcast_to(
        normal, (plane.sum(), 3)), atol=3e-3)
    expected = np.cos(np.radians(80.0))
    irradiance = layers["irradiance"][..., 1][plane]
    assert irradiance.min() > expected * (1 - 0.2 / 64)
    assert irradiance.max() < expected * (1 + 1e-3)
