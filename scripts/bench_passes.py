"""Per-pass GPU time (GL timer queries, median over frames after a warm-up frame).

Part 1: every shipped scene at 256x256 with its own settings (SVGF on): ms per pass and per
frame, rays per frame and Mrays/s of the lighting pass, and the time to load the scene file.
Part 2: the denoiser alone (temporal, variance, each a-trous step) for each encoding and
precision at 256x256 and 512x512 on the Cornell box with bounces = 0 (the denoiser's cost
does not depend on the lighting; zero bounces keeps the run short), with the ratios t/rgb
and t/sh of denoiser time and its growth with pixel count.

    .venv/bin/python scripts/bench_passes.py [--out docs/bench] [--frames 4]
        [--sizes 256 512] [--denoiser-only]

Prints the tables and writes passes.md and passes.json to --out. Timings on a software
rasterizer are noisy: compare ratios measured in one run. The denoiser table also gives each
pass's process CPU time (llvmpipe's threads included), which load from other processes
changes far less than the timer queries' wall time.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import time
from pathlib import Path

from app.gl.context import create_context, describe
from app.paths import SHIPPED_SCENES, shipped_scene
from app.renderer import Renderer
from app.scene import load_scene
from app.shared import ENCODINGS, PRECISIONS

DENOISER = ("temporal", "variance")


def _time_cpu(ctx, renderer: Renderer) -> dict[str, list[float]]:
    """Each pass's process CPU ms per frame (with glFinish on both sides): on llvmpipe the
    CPU seconds of all its threads, which other load on the machine changes far less than
    the timer queries' wall time."""
    cpu: dict[str, list[float]] = {}
    for p in renderer.passes:
        def timed(pool, frame, run=p.run, name=p.name) -> None:
            ctx.finish()
            start = time.process_time()
            run(pool, frame)
            ctx.finish()
            cpu.setdefault(name, []).append((time.process_time() - start) * 1e3)
        p.run = timed
    return cpu


def measure(ctx, scene, frames: int, **changes) -> dict:
    settings = dataclasses.replace(scene.settings, **changes)
    renderer = Renderer(ctx, scene, settings)
    cpu = _time_cpu(ctx, renderer)
    try:
        renderer.run(frames + 1)  # the first frame (JIT compile, uploads) is left out
        per_pass = renderer.timers.median_ms()
        wall = renderer.stats.wall_ms.median(skip_first=True)
        rays = renderer.stats.rays / renderer.frame_index
    finally:
        renderer.release()
    return {"passes_ms": per_pass, "frame_gpu_ms": sum(per_pass.values()), "wall_ms": wall,
            "cpu_ms": {k: statistics.median(v[1:]) for k, v in cpu.items()},
            "rays_per_frame": rays,
            "mrays_per_s": rays / per_pass["lighting"] / 1e3 if per_pass.get("lighting") else 0}


def denoiser_ms(passes: dict[str, float]) -> float:
    return sum(v for k, v in passes.items() if k in DENOISER or k.startswith("atrous"))


def scene_table(results: dict) -> list[str]:
    names = list(next(iter(results.values()))["passes_ms"])
    header = ["scene", *names, "GPU frame", "wall frame", "rays/frame", "Mrays/s", "load s"]
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for scene, r in results.items():
        cells = [f"{r['passes_ms'].get(n, 0):.2f}" for n in names]
        lines.append(f"| {scene} | " + " | ".join(cells) + f" | {r['frame_gpu_ms']:.1f} | "
                     f"{r['wall_ms']:.1f} | {r['rays_per_frame']:.0f} | {r['mrays_per_s']:.3f} | "
                     f"{r['load_s']:.2f} |")
    return lines


def denoiser_table(results: dict) -> list[str]:
    lines = ["| size | encoding | precision | temporal | variance | a-trous (5 steps) | "
             "denoiser total | CPU ms: temporal | variance | a-trous | total |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for key, r in results.items():
        size, encoding, precision = key.split("/")
        cells = []
        for p in (r["passes_ms"], r["cpu_ms"]):
            atrous = sum(v for k, v in p.items() if k.startswith("atrous"))
            cells += [p["temporal"], p["variance"], atrous, denoiser_ms(p)]
        lines.append(f"| {size} | {encoding} | {precision} | "
                     + " | ".join(f"{c:.2f}" for c in cells) + " |")
    return lines


def ratios(results: dict, sizes: list[int]) -> list[str]:
    lines = []
    for precision in PRECISIONS:
        for size in sizes:
            t, sh, rgb = (denoiser_ms(results[f"{size}/{e}/{precision}"]["passes_ms"])
                          for e in ENCODINGS)
            lines.append(f"- {size}x{size} {precision}: t/rgb = {t / rgb:.2f}, "
                         f"t/sh = {t / sh:.2f}")
        small, large = sizes[0], sizes[-1]
        for e in ENCODINGS:
            growth = (denoiser_ms(results[f"{large}/{e}/{precision}"]["passes_ms"])
                      / denoiser_ms(results[f"{small}/{e}/{precision}"]["passes_ms"]))
            lines.append(f"- {e} {precision}: {large}^2 / {small}^2 denoiser time = "
                         f"{growth:.2f} for {(large / small) ** 2:.0f}x the pixels")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/bench"))
    parser.add_argument("--frames", type=int, default=4, help="timed frames per config")
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 512])
    parser.add_argument("--denoiser-only", action="store_true",
                        help="part 2 only (prints its tables; writes no files)")
    args = parser.parse_args()
    ctx = create_context("auto")
    device = describe(ctx)
    print(device)
    scenes = {}
    for name in () if args.denoiser_only else SHIPPED_SCENES:
        start = time.perf_counter()
        scene = load_scene(shipped_scene(name))
        load_s = time.perf_counter() - start
        scenes[name] = measure(ctx, scene, args.frames, width=256, height=256)
        scenes[name]["load_s"] = load_s
        print(name, {k: round(v, 2) for k, v in scenes[name]["passes_ms"].items()})
    cornell = load_scene(shipped_scene("cornell"))
    denoise = {}
    for size in args.sizes:
        for precision in PRECISIONS:
            for encoding in ENCODINGS:
                key = f"{size}/{encoding}/{precision}"
                denoise[key] = measure(ctx, cornell, args.frames, width=size, height=size,
                                       bounces=0, encoding=encoding, precision=precision)
                print(key, f"denoiser {denoiser_ms(denoise[key]['passes_ms']):.2f} ms")
    if args.denoiser_only:
        print("\n".join([*denoiser_table(denoise), "", *ratios(denoise, args.sizes)]))
        return
    report = [f"# Per-pass GPU time ({device})", "",
              "Made by `.venv/bin/python scripts/bench_passes.py`: GL timer queries, median "
              f"of {args.frames} frames after a warm-up frame, milliseconds; the denoiser "
              "table also gives the passes' process CPU ms (llvmpipe's threads included; "
              f"1-minute load average at the end: {os.getloadavg()[0]:.2f}).", "",
              "## Shipped scenes at 256x256, their own settings, SVGF on", "",
              *scene_table(scenes), "",
              "## Denoiser passes on the Cornell box (bounces = 0)", "",
              *denoiser_table(denoise), "", *ratios(denoise, args.sizes), ""]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "passes.md").write_text("\n".join(report))
    (args.out / "passes.json").write_text(json.dumps(
        {"device": device, "scenes": scenes, "denoiser": denoise}, indent=1))
    print("\n".join(report))
    print(f"wrote {args.out / 'passes.md'} and passes.json")


if __name__ == "__main__":
    main()
