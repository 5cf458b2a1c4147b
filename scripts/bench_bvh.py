"""BVH benchmark: CPU build time for >= 100k triangles and GPU traversal throughput in Sponza.

Build: Sponza (66,454 triangles) plus the 69,451-triangle Stanford bunny scaled into its
courtyard, 135,905 triangles; median of 3 builds. Traversal: 256 x 256 rays in Sponza alone
through shaders/tests/bvh_trace.comp (which also loads each ray, the hit's material and normal,
and stores a 48-byte result): incoherent closest-hit rays (random origins in the courtyard,
uniform directions) and shadow rays from their hit points to a light above the courtyard.
Timed with GL timer queries, or the wall clock where those are implausible (llvmpipe); median
of 3 dispatches after a warm-up. Prints a summary and writes it as JSON to --out.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import moderngl
import numpy as np
import trimesh

from app.bvh import Bvh, build_bvh, bvh_stats
from app.gl.context import create_context, describe
from app.gl.shaders import ProgramCache
from app.paths import ASSET_DIR
from app.shared import SSBO_BINDINGS

SPONZA_PATH = ASSET_DIR / "meshes/sponza/sponza.obj"
BUNNY_PATH = ASSET_DIR / "meshes/bunny/stanford-bunny.obj"
COURTYARD = (np.array([-10.0, 0.0, -2.5]), np.array([10.0, 8.0, 2.5]))  # origins, in Sponza
LIGHT = np.array([0.0, 14.0, 0.0])  # above the open roof of the courtyard
BUILDS = 3
TIMED_DISPATCHES = 3
RESULT_BYTES = 48  # TraceResult in bvh_trace.comp


def load_triangles(path: Path) -> np.ndarray:
    mesh = trimesh.load(path, force="mesh", process=False)
    return np.asarray(mesh.vertices, np.float32)[np.asarray(mesh.faces)]


def bunny_in_courtyard(bunny: np.ndarray) -> np.ndarray:
    """The bunny, 20 times its size (about 3 units tall), standing on Sponza's floor."""
    scaled = bunny * 20.0
    floor = np.array([0.0, -0.9, 0.0]) - [0.0, scaled[..., 1].min(), 0.0]
    return (scaled + floor).astype(np.float32)


def time_builds(triangles: np.ndarray) -> tuple[list[float], Bvh]:
    times = []
    for _ in range(BUILDS):
        start = time.perf_counter()
        bvh = build_bvh(triangles)
        times.append(time.perf_counter() - start)
    return times, bvh


def random_directions(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def pack_rays(origins: np.ndarray, dirs: np.ndarray, t_max: np.ndarray) -> bytes:
    rays = np.zeros((len(origins), 2, 4), np.float32)
    rays[:, 0, :3], rays[:, 0, 3], rays[:, 1, :3] = origins, t_max, dirs
    return rays.tobytes()


class Tracer:
    """The test kernel with a BVH bound, timing one query kind per dispatch."""

    def __init__(self, ctx: moderngl.Context, bvh: Bvh) -> None:
        self.ctx = ctx
        self.programs = ProgramCache(ctx)
        self.buffers = [ctx.buffer(bvh.order.tobytes()), ctx.buffer(bvh.node_buffer()),
                        ctx.buffer(bvh.triangle_buffer(np.zeros(len(bvh.order), np.int32)))]
        bindings = (2, SSBO_BINDINGS["BVH_NODES"], SSBO_BINDINGS["BVH_TRIANGLES"])
        for binding, buffer in zip(bindings, self.buffers, strict=True):
            buffer.bind_to_storage_buffer(binding)

    def run(self, rays: bytes, closest: bool) -> tuple[dict, np.ndarray]:
        """Median seconds of a dispatch over TIMED_DISPATCHES, and the results (n, 12 floats)."""
        n = len(rays) // 32
        ray_buffer, results = self.ctx.buffer(rays), self.ctx.buffer(reserve=n * RESULT_BYTES)
        ray_buffer.bind_to_storage_buffer(0)
        results.bind_to_storage_buffer(1)
        shader = self.programs.compute("tests/bvh_trace.comp",
                                       {"TRACE_CLOSEST": closest, "TRACE_ANY": not closest})
        shader["count"] = n
        shader.run((n + 63) // 64)  # warm-up: the first dispatch also compiles
        self.ctx.finish()
        query_s, wall_s, cpu_s = [], [], []
        for _ in range(TIMED_DISPATCHES):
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
        # On llvmpipe: CPU seconds of all its threads, which other load on the machine barely
        # changes, unlike wall-clock time.
        timing["process_cpu_s"] = statistics.median(cpu_s)
        return timing, out

    def release(self) -> None:
        for buffer in self.buffers:
            buffer.release()
        self.programs.release()


def pick_timing(query_s: float, wall_s: float) -> dict:
    """The timer query's time unless it is implausibly short: llvmpipe runs a compute dispatch
    inside the API call and reports ~1 ns for it, so there the wall clock (with finish) counts."""
    trusted = query_s >= 0.01 * wall_s
    return {"seconds": query_s if trusted else wall_s,
            "source": "gl_timer_query" if trusted else "wall_clock",
            "timer_query_s": query_s, "wall_clock_s": wall_s}


def shadow_rays(origins: np.ndarray, dirs: np.ndarray, t: np.ndarray) -> bytes:
    """From each closest hit (slightly before it; the origin on a miss) towards LIGHT."""
    start = origins + dirs * np.where(np.isfinite(t), t * 0.999, 0.0)[:, None]
    to_light = LIGHT - start
    distance = np.linalg.norm(to_light, axis=1)
    return pack_rays(start, to_light / distance[:, None], distance)


def traversal(ctx: moderngl.Context, sponza_bvh: Bvh, side: int) -> dict:
    rng = np.random.default_rng(1)
    n = side * side
    origins = rng.uniform(*COURTYARD, (n, 3))
    dirs = random_directions(rng, n)
    tracer = Tracer(ctx, sponza_bvh)
    closest_time, closest = tracer.run(pack_rays(origins, dirs, np.full(n, np.inf)),
                                       closest=True)
    t = closest[:, 0]
    shadow_time, shadow = tracer.run(shadow_rays(origins, dirs, t), closest=False)
    tracer.release()
    return {
        "rays": n,
        "closest_hit": closest_time,
        "closest_hit_mrays_per_s": n / closest_time["seconds"] * 1e-6,
        "closest_hit_fraction": float(np.isfinite(t).mean()),
        "shadow": shadow_time,
        "shadow_mrays_per_s": n / shadow_time["seconds"] * 1e-6,
        "shadow_blocked_fraction": float((shadow[:, 3].view(np.uint32) == 1).mean()),
    }


def build_report(name: str, triangles: np.ndarray) -> tuple[dict, Bvh]:
    times, bvh = time_builds(triangles)
    stats = bvh_stats(bvh)
    return {
        "scene": name, "triangles": len(triangles), "build_s": times,
        "build_s_median": statistics.median(times), "nodes": stats.node_count,
        "leaves": stats.leaf_count, "depth": stats.depth,
        "leaf_size_mean": stats.leaf_size_mean, "sah_cost": stats.sah_cost,
    }, bvh


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/bench/bvh.json"))
    parser.add_argument("--backend", default="egl", choices=["egl", "osmesa", "auto"])
    parser.add_argument("--side", type=int, default=256, help="rays = side * side")
    args = parser.parse_args()

    sponza = load_triangles(SPONZA_PATH)
    combined = np.concatenate([sponza, bunny_in_courtyard(load_triangles(BUNNY_PATH))])
    combined_build, _ = build_report("sponza + stanford-bunny.obj", combined)
    sponza_build, sponza_bvh = build_report("sponza", sponza)
    ctx = create_context(args.backend)
    report = {"renderer": describe(ctx), "build": [combined_build, sponza_build],
              "traversal_sponza": traversal(ctx, sponza_bvh, args.side)}
    ctx.release()

    for build in report["build"]:
        print(f"build {build['scene']}: {build['triangles']} triangles, median "
              f"{build['build_s_median']:.3f} s of {BUILDS}, {build['nodes']} nodes, depth "
              f"{build['depth']}, SAH cost {build['sah_cost']:.1f}")
    trav = report["traversal_sponza"]
    print(f"traversal in Sponza, {trav['rays']} rays on {report['renderer']}:")
    for kind in ("closest_hit", "shadow"):
        cpu = trav[kind]["process_cpu_s"]
        print(f"  {kind}: {trav[kind]['seconds']:.3f} s ({trav[kind]['source']}), "
              f"process CPU {cpu:.3f} s = {cpu / trav['rays'] * 1e6:.2f} us per ray")
    print(f"  closest hit {trav['closest_hit_mrays_per_s']:.3f} Mrays/s "
          f"({trav['closest_hit_fraction']:.1%} hit)")
    print(f"  shadow      {trav['shadow_mrays_per_s']:.3f} Mrays/s "
          f"({trav['shadow_blocked_fraction']:.1%} blocked)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
