"""Rays in Sponza through tlight's BVH traversal (shaders/tests/bvh_trace.comp), shared by
`tlight bench --peers` and scripts/bench_bvh.py: incoherent closest-hit rays (random origins
in the courtyard, uniform directions) and shadow rays from their hits to a light above it;
and grazing rays from surface points with the check for self-intersections, shared by
tests/test_ray_offset.py and scripts/ray_offset.py."""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import moderngl
import numpy as np

from app.bvh import Bvh
from app.gl.shaders import ProgramCache
from app.gpu_scene import bvh_textures
from app.passes.base import bind_samplers
from app.paths import ASSET_DIR

SPONZA_PATH = ASSET_DIR / "meshes/sponza/sponza.obj"
COURTYARD = (np.array([-10.0, 0.0, -2.5]), np.array([10.0, 8.0, 2.5]))  # origins, in Sponza
LIGHT = np.array([0.0, 14.0, 0.0])  # above the open roof of the courtyard
RESULT_BYTES = 48  # TraceResult in bvh_trace.comp


def load_triangles(path: Path) -> np.ndarray:
    """(F, 3, 3) float32, the file's vertices as stored."""
    import trimesh  # only here: a large share of tlight's start-up

    mesh = trimesh.load(path, force="mesh", process=False)
    return np.asarray(mesh.vertices, np.float32)[np.asarray(mesh.faces)]


def random_directions(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def closest_rays(n: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """n origins uniform in COURTYARD and uniform directions, (n, 3) float64 each."""
    rng = np.random.default_rng(seed)
    return rng.uniform(*COURTYARD, (n, 3)), random_directions(rng, n)


def shadow_rays(origins: np.ndarray, dirs: np.ndarray,
                t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """From each closest hit (slightly before it; the origin on a miss) towards LIGHT:
    origins, unit directions and distances to the light."""
    start = origins + dirs * np.where(np.isfinite(t), t * 0.999, 0.0)[:, None]
    to_light = LIGHT - start
    distance = np.linalg.norm(to_light, axis=1)
    return start, to_light / distance[:, None], distance


def _unit_rows(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def surface_rays(triangles: np.ndarray, n: int,
                 rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """Points on random triangles computed as hit_position does (v0 + u e1 + v e2, float32),
    each triangle's normal on a random side, and grazing directions on that side (cosine
    1e-4 .. 0.1): (source triangle, point, normal, direction)."""
    v0 = triangles[:, 0]
    e1, e2 = triangles[:, 1] - v0, triangles[:, 2] - v0
    normals = np.cross(e1.astype(np.float64), e2.astype(np.float64))
    source = rng.choice(np.flatnonzero(np.linalg.norm(normals, axis=1) > 0), n)
    uv = rng.uniform(size=(n, 2)).astype(np.float32)
    uv = np.where(uv.sum(1, keepdims=True) > 1, 1 - uv, uv)
    points = v0[source] + e1[source] * uv[:, :1] + e2[source] * uv[:, 1:]
    side = rng.choice([-1.0, 1.0], (n, 1))
    normal = _unit_rows(normals[source]) * side
    tangent = _unit_rows(np.cross(normal, rng.normal(size=(n, 3))))
    cos = rng.uniform(1e-4, 0.1, (n, 1))
    dirs = cos * normal + np.sqrt(1 - cos**2) * tangent
    return source, points, normal.astype(np.float32), dirs.astype(np.float32)


def false_hits_of(triangles: np.ndarray, source: np.ndarray, origins: np.ndarray,
                  dirs: np.ndarray, hit: np.ndarray) -> np.ndarray:
    """Per ray, whether its closest hit is its own triangle, or a triangle whose plane the
    exact (float64) ray meets behind its origin or never."""
    tri = triangles[np.maximum(hit, 0)].astype(np.float64)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (np.einsum("ij,ij->i", tri[:, 0] - origins, normal)
             / np.einsum("ij,ij->i", dirs.astype(np.float64), normal))
    return (hit >= 0) & ((hit == source) | ~(t > 0))


def cone_directions(axis: np.ndarray, radius_deg: float, n: int) -> np.ndarray:
    """n directions covering the cone of `radius_deg` around the unit `axis` evenly, uniform
    in solid angle (a Fibonacci spiral: cos theta in equal steps, phi by the golden angle)."""
    k = np.arange(n) + 0.5
    cos_t = 1.0 - k / n * (1.0 - np.cos(np.radians(radius_deg)))
    sin_t = np.sqrt(1.0 - cos_t**2)
    phi = k * np.pi * (3.0 - np.sqrt(5.0))
    t = _unit_rows(np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0]))
    b = np.cross(axis, t)
    return (np.outer(sin_t * np.cos(phi), t) + np.outer(sin_t * np.sin(phi), b)
            + np.outer(cos_t, axis))


def pack_rays(origins: np.ndarray, dirs: np.ndarray, t_max: np.ndarray) -> bytes:
    """bvh_trace.comp's Rays buffer: (origin, t_max), (dir, 0) per ray."""
    rays = np.zeros((len(origins), 2, 4), np.float32)
    rays[:, 0, :3], rays[:, 0, 3], rays[:, 1, :3] = origins, t_max, dirs
    return rays.tobytes()


def pick_timing(query_s: float, wall_s: float) -> dict:
    """The timer query's time unless it is implausibly short: llvmpipe runs a compute dispatch
    inside the API call and reports ~1 ns for it, so there the wall clock (with finish) counts."""
    trusted = query_s >= 0.01 * wall_s
    return {"seconds": query_s if trusted else wall_s,
            "source": "gl_timer_query" if trusted else "wall_clock",
            "timer_query_s": query_s, "wall_clock_s": wall_s}


class Tracer:
    """The test kernel with a BVH bound, timing one query kind per dispatch."""

    def __init__(self, ctx: moderngl.Context, bvh: Bvh) -> None:
        self.ctx = ctx
        self.programs = ProgramCache(ctx)
        self.order = ctx.buffer(bvh.order.tobytes())
        self.textures = bvh_textures(ctx, bvh)

    def run(self, rays: bytes, closest: bool, dispatches: int = 3) -> tuple[dict, np.ndarray]:
        """Median timing of `dispatches` dispatches after a warm-up one (which also compiles),
        and the results (n, 12 float32: t, triangle, material, any_hit, ... as bit patterns).
        `process_cpu_s`: on llvmpipe, the CPU seconds of all its threads, which other load
        on the machine barely changes, unlike the wall clock."""
        n = len(rays) // 32
        self.order.bind_to_storage_buffer(2)
        ray_buffer, results = self.ctx.buffer(rays), self.ctx.buffer(reserve=n * RESULT_BYTES)
        ray_buffer.bind_to_storage_buffer(0)
        results.bind_to_storage_buffer(1)
        shader = self.programs.compute("tests/bvh_trace.comp",
                                       {"TRACE_CLOSEST": closest, "TRACE_ANY": not closest})
        shader["count"] = n
        # Bound on every run: a renderer on the same context binds its own scene's BVH.
        bind_samplers(shader, self.textures)
        shader.run((n + 63) // 64)
        self.ctx.finish()
        query_s, wall_s, cpu_s = [], [], []
        for _ in range(dispatches):
            query = self.ctx.query(time=True)
            start, start_cpu = time.perf_counter(), time.process_time()
            with query:
                shader.run((n + 63) // 64)
            self.ctx.finish()
            wall_s.append(time.perf_counter() - start)
            cpu_s.append(time.process_time() - start_cpu)
            query_s.append(query.elapsed * 1e-9)
        out = np.frombuffer(results.read(), np.float32).reshape(n, RESULT_BYTES // 4).copy()
        ray_buffer.release()
        results.release()
        timing = pick_timing(statistics.median(query_s), statistics.median(wall_s))
        timing["process_cpu_s"] = statistics.median(cpu_s)
        return timing, out

    def release(self) -> None:
        for obj in (self.order, *self.textures.values()):
            obj.release()
        self.programs.release()
