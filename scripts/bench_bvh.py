"""BVH benchmark: CPU build time for >= 100k triangles and GPU traversal throughput in Sponza.

Build: the binary SAH tree and its collapse into the 4-wide tree that the GPU traverses.
Scenes: Sponza (66,454 triangles) plus the 69,451-triangle Stanford bunny scaled into its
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

from app.bench.rays import (
    SPONZA_PATH,
    Tracer,
    closest_rays,
    load_triangles,
    pack_rays,
    shadow_rays,
)
from app.bvh import Bvh, build_bvh, bvh_stats
from app.gl.context import create_context, describe
from app.paths import ASSET_DIR

BUNNY_PATH = ASSET_DIR / "meshes/bunny/stanford-bunny.obj"
BUILDS = 3
TIMED_DISPATCHES = 3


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


def traversal(ctx: moderngl.Context, sponza_bvh: Bvh, side: int) -> dict:
    n = side * side
    origins, dirs = closest_rays(n)
    tracer = Tracer(ctx, sponza_bvh)
    closest_time, closest = tracer.run(pack_rays(origins, dirs, np.full(n, np.inf)),
                                       closest=True, dispatches=TIMED_DISPATCHES)
    t = closest[:, 0]
    shadow_time, shadow = tracer.run(pack_rays(*shadow_rays(origins, dirs, t)), closest=False,
                                     dispatches=TIMED_DISPATCHES)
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
        "wide_nodes": len(bvh.wide),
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
              f"{build['build_s_median']:.3f} s of {BUILDS}, {build['nodes']} binary nodes "
              f"collapsed into {build['wide_nodes']} 4-wide ones, binary depth "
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
