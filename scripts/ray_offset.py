"""The ray-offset measurements of docs/ray_offset.md: Sponza's cornice leak against Embree,
the mean change, self-intersections, and the lighting pass's time.

`leak-render`: a close view of the wall under the first-floor cornice (z = -2.5185, facing
+z, lit 84.5 degrees from its normal), sun only (no sky, no bounce), accumulated, with the
renderer of the checkout on PYTHONPATH (run it in each). `leak-score`: Embree traces the sun
cone (--cone directions, cone_directions) from the first render's G-buffer points moved
along their geometric normals by each of --offsets, which shows how much the answer depends
on the offset, and scores each render against the smallest. `mean`: Sponza's own view at
its defaults, converged: the mean irradiance, its change against --base's file, and how far
the G-buffer's points lie off their planes. `acne`: self-hits of grazing rays from points
on Sponza's triangles per offset in ulps; `gbuffer`: the same from the G-buffer's points.
`timing`: the lighting pass's GL time, this checkout against --base, in interleaved rounds.

    PYTHONPATH=/tmp/base .venv/bin/python scripts/ray_offset.py leak-render --out before.npz
    PYTHONPATH=. .venv/bin/python scripts/ray_offset.py leak-render --out after.npz
    PYTHONPATH=. .venv/bin/python scripts/ray_offset.py leak-score before.npz after.npz
    PYTHONPATH=. .venv/bin/python scripts/ray_offset.py mean --out after.npz [--base b.npz]
    PYTHONPATH=. .venv/bin/python scripts/ray_offset.py acne | gbuffer
    PYTHONPATH=. .venv/bin/python scripts/ray_offset.py timing --base /tmp/base [--rounds 5]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np

SPONZA = Path(__file__).resolve().parents[1] / "assets/scenes/sponza.toml"
# Looking straight at the wall under the cornice (y 4.69..5.05 in view at x = 3).
LEAK_CAMERA = {"position": [3.0, 4.87, 0.0], "target": [3.0, 4.87, -2.5185], "fov_y_deg": 8.0}


def _renderer(ctx, scene, size: int, **settings):
    from app.renderer import Renderer

    chosen = dataclasses.replace(scene.settings, width=size, height=size, precision="fp32",
                                 **settings)
    return Renderer(ctx, scene, chosen, accumulate=True, jitter=False)


def embree_sun(triangles: np.ndarray, points: np.ndarray, normals: np.ndarray, sun,
               offset: float, cone: int) -> np.ndarray:
    """Sun irradiance (luma weights LUMA of its colour) at each point moved `offset` along
    its normal: E_sun x mean over the cone of max(d.n, 0) x visible."""
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    from app.bench.rays import cone_directions
    from app.tmath import LUMA

    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene, np.ascontiguousarray(triangles, np.float32))
    axis = sun.direction.astype(np.float64)
    dirs = cone_directions(axis / np.linalg.norm(axis), sun.angular_radius_deg, cone)
    origins = np.ascontiguousarray((points + normals * offset).astype(np.float32))
    total = np.zeros(len(points))
    for d in dirs:
        cos = normals @ d
        ray_dirs = np.ascontiguousarray(np.broadcast_to(d, points.shape), np.float32)
        blocked = np.asarray(scene.run(origins, ray_dirs, query="OCCLUDED")) >= 0
        total += np.where(blocked, 0.0, np.maximum(cos, 0.0))
    return float(np.dot(LUMA, sun.irradiance)) * total / cone


def _leak_scene():
    from app.scene import load_scene

    scene = load_scene(SPONZA)
    camera = dataclasses.replace(scene.camera, **{k: np.array(v) if k != "fov_y_deg" else v
                                                  for k, v in LEAK_CAMERA.items()})
    return dataclasses.replace(scene, camera=camera, sky=None)


def leak_render(args: argparse.Namespace) -> None:
    """tlight's converged sun light in the leak view, with this PYTHONPATH's renderer."""
    from app.gl.context import create_context

    ctx = create_context()
    renderer = _renderer(ctx, _leak_scene(), args.size, bounces=0, spp=4, encoding="rgb")
    renderer.run(args.frames // 4, time=0.0)
    layers = {k: v for k, (v, _) in renderer.layers().items()}
    renderer.release()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    np.savez(args.out, **{k: layers[k] for k in ("position", "normal_geometric",
                                                 "irradiance", "mesh_id")})
    print(f"{args.out}: {args.frames} samples per pixel")


def leak_score(args: argparse.Namespace) -> None:
    """Embree's sun light at the first render's G-buffer points, at each offset; each
    render's error against the smallest offset's."""
    from app.gl.context import create_context
    from app.gpu_scene import GpuScene
    from app.tmath import LUMA

    scene = _leak_scene()
    renders = {path: np.load(path) for path in args.renders}
    first = renders[args.renders[0]]
    for path, render in renders.items():  # the G-buffer is the same in every checkout
        np.testing.assert_array_equal(render["position"], first["position"], err_msg=path)
    covered = first["mesh_id"][..., 0] >= 0
    points = first["position"][covered].astype(np.float64)
    normals = first["normal_geometric"][covered].astype(np.float64)
    wall = normals[:, 2] > 0.999  # the wall itself, not the cornice's faces
    ctx = create_context()
    triangles, _ = GpuScene(ctx, scene).world_triangles(0.0)
    embree = {offset: embree_sun(triangles, points, normals, scene.sun, offset, args.cone)
              for offset in sorted(args.offsets)}
    reference = embree[min(embree)]
    sun = scene.sun.direction / np.linalg.norm(scene.sun.direction)
    full = float(np.dot(LUMA, scene.sun.irradiance)) * float((normals[wall] @ sun).mean())
    penumbra = wall & (reference > 0.02 * full) & (reference < 0.98 * full)
    print(f"{wall.sum()} wall pixels, {penumbra.sum()} in the penumbra (2-98% of the sun); "
          f"unshadowed irradiance {full:.4f}; Embree {args.cone} cone directions\n")
    print("| offset (Embree) | visible fraction of the wall |\n|---|---|")
    for offset, e in embree.items():
        print(f"| {offset:g} | {e[wall].mean() / full:.4f} |")
    print("\n| render | visible fraction | mean abs error / unshadowed | penumbra sum ratio "
          "| worst pixel ratio | worst 1% share of the error |\n|---|---|---|---|---|---|")
    for path, render in renders.items():
        tlight = render["irradiance"][covered] @ np.asarray(LUMA)
        error = np.abs(tlight - reference)[wall]
        worst = np.sort(error)[::-1]
        share = worst[:max(1, len(worst) // 100)].sum() / max(worst.sum(), 1e-30)
        print(f"| {path} | {tlight[wall].mean() / full:.4f} | {error.mean() / full:.4f} | "
              f"{tlight[penumbra].sum() / reference[penumbra].sum():.3f} | "
              f"{(tlight[penumbra] / reference[penumbra]).max():.2f} | {share:.2f} |")


def _off_plane_ulps(triangles: np.ndarray, points: np.ndarray,
                    normals: np.ndarray) -> np.ndarray:
    """Each point's distance from the plane of the triangle under it (Embree's hit from 1 mm
    above it, straight down), in ulps of its largest coordinate."""
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene, np.ascontiguousarray(triangles, np.float32))
    origins = np.ascontiguousarray((points + normals * 1e-3).astype(np.float32))
    hit = np.asarray(scene.run(origins, np.ascontiguousarray(-normals, np.float32)))
    found = hit >= 0
    tri = triangles[hit[found]].astype(np.float64)
    plane = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    plane /= np.linalg.norm(plane, axis=1, keepdims=True)
    distance = np.abs(np.einsum("ij,ij->i", points[found] - tri[:, 0], plane))
    return distance / np.spacing(np.abs(points[found]).max(1).astype(np.float32))


def mean(args: argparse.Namespace) -> None:
    from app.gl.context import create_context
    from app.scene import load_scene

    ctx = create_context()
    scene = load_scene(SPONZA)
    renderer = _renderer(ctx, scene, args.size, spp=4, encoding="rgb",
                         seed=args.seed if args.seed is not None else scene.settings.seed)
    renderer.run(args.frames // 4, time=0.0)
    irradiance = renderer.irradiance()
    position = renderer.read("position")
    covered = position[..., 3] > 0.0
    normals = renderer.read("normal_geometric")[covered].astype(np.float64)
    triangles, _ = renderer.gpu_scene.world_triangles(0.0)
    renderer.release()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    np.savez(args.out, irradiance=irradiance, covered=covered)
    print(f"{args.out}: mean irradiance {irradiance[covered].mean():.5f}")
    ulps = _off_plane_ulps(triangles, position[covered, :3], normals)
    print("G-buffer positions off their triangle's plane, in ulps of max |coordinate|: "
          + ", ".join(f"{q}%: {np.percentile(ulps, q):.2f}" for q in (50, 99, 99.9, 100)))
    if args.base:
        base = np.load(args.base)
        a, b = base["irradiance"][covered], irradiance[covered]
        relative = np.abs(b - a).max(-1) / (a.max(-1) + 1e-2)
        print(f"against {args.base}: mean {b.mean() / a.mean() - 1:+.4%}; pixels off by "
              f"> 5%: {np.mean(relative > 0.05):.3%}, > 20%: {np.mean(relative > 0.2):.3%}")


def acne(args: argparse.Namespace) -> None:
    """Self-intersections of grazing rays from Sponza's surfaces (points as hit_position
    computes them) through bvh.glsl, per number of ulps the origin moves (no floor)."""
    from app.bench.rays import (
        SPONZA_PATH,
        Tracer,
        false_hits_of,
        load_triangles,
        pack_rays,
        surface_rays,
    )
    from app.bvh import build_bvh
    from app.gl.context import create_context
    from app.ray_offset import offset_ray_origin

    ctx = create_context()
    triangles = load_triangles(SPONZA_PATH)
    tracer = Tracer(ctx, build_bvh(triangles))
    rng = np.random.default_rng(5)
    counts = dict.fromkeys(args.ulps, 0)
    for _ in range(args.batches):
        source, points, normals, dirs = surface_rays(triangles, 200_000, rng)
        for ulps in args.ulps:
            origins = offset_ray_origin(points, normals, 0.0, ulps) if ulps else points
            _, out = tracer.run(pack_rays(origins, dirs, np.full(len(dirs), np.inf)),
                                closest=True, dispatches=1)
            counts[ulps] += int(false_hits_of(triangles, source, origins.astype(np.float64),
                                              dirs, out[:, 1].view(np.int32)).sum())
    tracer.release()
    rays = 200_000 * args.batches
    print("| ulps | self-hits | of rays |\n|---|---|---|")
    for ulps, count in counts.items():
        print(f"| {ulps} | {count} | {count / rays:.2e} |")


def gbuffer(args: argparse.Namespace) -> None:
    """Grazing rays from the G-buffer's points of Sponza's own view (16 a pixel, cosine to
    the normal 1e-4 .. 0.1, 1 cm long) through bvh.glsl, per number of ulps: the hits on
    the pixel's own surface (a triangle parallel to its normal whose plane passes within
    0.1 mm of the point), which only the points' own rounding can cause."""
    from app.bvh import build_bvh
    from app.gl.context import create_context
    from app.gl.shaders import ProgramCache
    from app.ray_offset import offset_ray_origin, ray_offset_floor
    from app.scene import load_scene
    from tests.test_bvh import _trace_gpu

    ctx = create_context()
    renderer = _renderer(ctx, load_scene(SPONZA), args.size, encoding="rgb")
    renderer.run(1, time=0.0)
    position = renderer.read("position")
    covered = position[..., 3] > 0.0
    points = position[covered, :3]
    normals = renderer.read("normal_geometric")[covered].astype(np.float64)
    triangles, _ = renderer.gpu_scene.world_triangles(0.0)
    floor = ray_offset_floor(renderer.gpu_scene.extent)
    renderer.release()
    print("G-buffer positions off their triangle's plane, in ulps of max |coordinate|: "
          + ", ".join(f"{q}%: {np.percentile(v, q):.1f}" for v in [
              _off_plane_ulps(triangles, points, normals)] for q in (50, 99, 99.9)))
    rng = np.random.default_rng(2)
    k = 16
    points, normals = np.repeat(points, k, 0), np.repeat(normals, k, 0)
    tangent = np.cross(normals, rng.normal(size=normals.shape))
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    cos = rng.uniform(1e-4, 0.1, (len(normals), 1))
    dirs = (cos * normals + np.sqrt(1 - cos**2) * tangent).astype(np.float32)
    bvh, programs = build_bvh(triangles), ProgramCache(ctx)
    print(f"\n{len(points)} rays\n\n| ulps | own-surface hits | pixels |\n|---|---|---|")
    for ulps in args.ulps:
        origins = offset_ray_origin(points, normals, floor, ulps) if ulps else points
        hit = _trace_gpu(ctx, programs, bvh, np.zeros(len(triangles), np.int32), origins,
                         dirs, np.full(len(dirs), 1e-2, np.float32))["triangle"]
        tri = triangles[np.maximum(hit, 0)].astype(np.float64)
        plane = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        plane /= np.linalg.norm(plane, axis=1, keepdims=True)
        own = ((hit >= 0) & (np.abs(np.einsum("ij,ij->i", points - tri[:, 0], plane)) < 1e-4)
               & (np.abs(np.einsum("ij,ij->i", plane, normals)) > 0.999))
        print(f"| {ulps} | {own.sum()} | {len(np.unique(np.flatnonzero(own) // k))} |")
    programs.release()


def _lighting_ms(root: str, size: int, frames: int) -> float:
    """One subprocess on checkout `root`: the lighting pass's median GL time."""
    code = ("import sys, dataclasses; from app.gl.context import create_context;"
            "from app.scene import load_scene; from app.renderer import Renderer;"
            f"s = load_scene({str(SPONZA)!r}); ctx = create_context();"
            f"r = Renderer(ctx, s, dataclasses.replace(s.settings, width={size}, "
            f"height={size}), accumulate=True); r.run({frames}, time=0.0);"
            "print(r.timers.median_ms()['lighting'])")
    env = {**os.environ, "PYTHONPATH": root}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, check=True)
    return float(done.stdout.split()[-1])


def timing(args: argparse.Namespace) -> None:
    here = str(Path(__file__).resolve().parents[1])
    times: dict[str, list[float]] = {"base": [], "this": []}
    for index in range(args.rounds):  # ABBA: which runs first alternates
        for name in ("base", "this")[::1 if index % 2 == 0 else -1]:
            times[name].append(_lighting_ms(args.base if name == "base" else here,
                                            args.size, args.frames))
    ratios = [t / b for t, b in zip(times["this"], times["base"], strict=True)]
    print(json.dumps({k: [round(x, 2) for x in v] for k, v in times.items()}))
    base, this = statistics.median(times["base"]), statistics.median(times["this"])
    print(f"lighting ms, medians of {args.rounds} rounds: base {base:.1f}, this {this:.1f}; "
          f"per-round ratio median "
          f"{statistics.median(ratios):.3f} (min {min(ratios):.3f}, max {max(ratios):.3f})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("leak-render")
    p.add_argument("--frames", type=int, default=1024)
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--out", required=True)
    p = sub.add_parser("leak-score")
    p.add_argument("renders", nargs="+")
    p.add_argument("--cone", type=int, default=1024)
    p.add_argument("--offsets", type=float, nargs="+", default=[1e-5, 1e-4, 4.16e-3, 1e-2])
    p = sub.add_parser("mean")
    p.add_argument("--frames", type=int, default=256)
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--out", required=True)
    p.add_argument("--base")
    p.add_argument("--seed", type=int, help="another seed: the same code's noise, for scale")
    p = sub.add_parser("acne")
    p.add_argument("--ulps", type=int, nargs="+", default=[0, 1, 4, 8, 16, 64, 256])
    p.add_argument("--batches", type=int, default=10)
    p = sub.add_parser("gbuffer")
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--ulps", type=int, nargs="+", default=[0, 16, 64, 128, 256, 512])
    p = sub.add_parser("timing")
    p.add_argument("--base", required=True)
    p.add_argument("--rounds", type=int, default=6)
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--frames", type=int, default=8)
    args = parser.parse_args()
    {"leak-render": leak_render, "leak-score": leak_score, "mean": mean, "acne": acne,
     "gbuffer": gbuffer, "timing": timing}[args.command](args)


if __name__ == "__main__":
    main()
