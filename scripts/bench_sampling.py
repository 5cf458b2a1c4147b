"""Lighting error of each --sampling (the primary hit's hemisphere strategy), per scene.

For each scene at --size (default 64x64): the ground truth is the bench's (app/reference.py:
rgb, cosine, accumulated to --reference-spp per half). Each sampling then runs the default
SVGF pipeline for --frames frames at 1 spp (at i / fps: the animated scenes move, and the
guide follows by reprojection), once per encoding (the scene's t, and rgb, whose noisy
signal is the irradiance estimate itself) and per seed (--seeds, averaged); scored on the
last frame's demodulated irradiance (relMSE, epsilon 0.01, on pixels with geometry) at
three stages: the noisy input (one frame, 1 spp), after the temporal pass, and after SVGF.
The lighting pass is timed apart with the renderer's GL timer queries: the samplings in
turn, --timing-rounds times, each --frames frames; per sampling the fastest round's median
frame (the first of each run left out): on a shared CPU other work only ever adds time.
--timing-only does just that, on the scene's encoding, with the rays traced per frame.
"Equal time" scales the noisy relMSE by that time over cosine's (relMSE ~ 1/samples where
noise dominates).
Y's variance: per pixel the sample variance of T's Y over --variance-frames frames of
--accumulate (t, 1 spp, fp32, --variance-size), over cosine's, median over the pixels
(cosine's Y has infinite variance: its sample variance understates it).

    .venv/bin/python scripts/bench_sampling.py [--out docs/bench] [--size 64]

Prints the table and writes sampling.md and sampling.json to --out.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from app.gl.context import create_context, describe
from app.metrics import rel_mse
from app.paths import SHIPPED_SCENES, shipped_scene
from app.reference import reference
from app.renderer import Renderer
from app.scene import load_scene
from app.shared import SAMPLINGS

STAGES = ("noisy", "temporal", "denoised")


def y_variances(ctx, scene, size: int, frames: int) -> dict[str, np.ndarray]:
    """Per sampling, per pixel with geometry, the variance of T's Y over the frames."""
    variances = {}
    for seed, which in enumerate(SAMPLINGS):
        settings = dataclasses.replace(scene.settings, width=size, height=size, spp=1,
                                       encoding="t", precision="fp32", sampling=which,
                                       seed=200 + seed)
        renderer = Renderer(ctx, scene, settings, accumulate=True, jitter=False)
        ys: list[np.ndarray] = []
        try:
            renderer.run(frames, time=0.0, on_frame=lambda _, r=renderer, ys=ys: ys.append(
                r.read("T_noisy.v_I")[..., 3] / r.exposure))
            covered = renderer.read("position")[..., 3] > 0
        finally:
            renderer.release()
        variances[which] = np.array(ys, np.float64)[:, covered].var(axis=0, ddof=1)
    return variances


def run(ctx, scene, size: int, frames: int, **changes) -> tuple[dict, float, int]:
    """The last frame's stage layers (irradiance on the shading normal), the lighting
    pass's median frame (milliseconds, the first frame left out) and rays per frame."""
    settings = dataclasses.replace(scene.settings, width=size, height=size, spp=1,
                                   frames=frames, **changes)
    renderer = Renderer(ctx, scene, settings, jitter=False)
    try:
        renderer.run(frames)
        layers = {k: v for k, (v, _) in renderer.layers().items()}
        ms = float(np.median([f["lighting"] for f in list(renderer.timers.frames)[1:]]))
        return layers, ms, renderer.stats.rays // frames
    finally:
        renderer.release()


def timing(ctx, scene, args: argparse.Namespace, encoding: str
           ) -> dict[str, tuple[float, int]]:
    """Per sampling the lighting pass's milliseconds and rays per frame (see above)."""
    times: dict[str, list[float]] = {which: [] for which in SAMPLINGS}
    rays: dict[str, int] = {}
    for _ in range(args.timing_rounds):
        for which in SAMPLINGS:
            _, ms, rays[which] = run(ctx, scene, args.size, args.frames, encoding=encoding,
                                     sampling=which)
            times[which].append(ms)
    return {which: (min(times[which]), rays[which]) for which in SAMPLINGS}


def timing_table(ctx, args: argparse.Namespace) -> None:
    lines = [f"# Lighting pass per --sampling ({args.size}x{args.size}, fastest of "
             f"{args.timing_rounds} rounds' median frame; {describe(ctx)})", "",
             "| scene | sampling | lighting ms | x cosine's | rays per frame |",
             "|---|---|---|---|---|"]
    for name in args.scenes:
        scene = load_scene(shipped_scene(name))
        measured = timing(ctx, scene, args, scene.settings.encoding)
        for which, (ms, rays) in measured.items():
            lines.append(f"| {name} | {which} | {ms:.2f} | {ms / measured['cosine'][0]:.2f} | "
                         f"{rays} |")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sampling_timing.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/bench"))
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--reference-spp", type=int, default=1024)
    parser.add_argument("--timing-rounds", type=int, default=5)
    parser.add_argument("--variance-size", type=int, default=32)
    parser.add_argument("--variance-frames", type=int, default=128)
    parser.add_argument("--scenes", nargs="*", default=list(SHIPPED_SCENES))
    parser.add_argument("--timing-only", action="store_true")
    args = parser.parse_args()
    ctx = create_context("auto")
    if args.timing_only:
        timing_table(ctx, args)
        return
    results: dict[str, dict] = {}
    for name in args.scenes:
        scene = load_scene(shipped_scene(name))
        time = (args.frames - 1) / scene.settings.fps if scene.animated else 0.0
        truth = reference(ctx, scene, (args.size, args.size), args.reference_spp, time,
                          args.out / "cache", [])
        covered = truth.covered
        scores: dict[str, dict] = {"truth_noise": truth.noise("irradiance")}
        for encoding in (scene.settings.encoding, "rgb"):
            for which in SAMPLINGS:
                errors = {stage: [] for stage in STAGES}
                for seed in range(args.seeds):
                    layers = run(ctx, scene, args.size, args.frames, encoding=encoding,
                                 sampling=which, seed=100 + seed)[0]
                    for stage in STAGES:
                        errors[stage].append(rel_mse(layers[stage][covered],
                                                     truth.irradiance[covered]))
                scores[f"{encoding}/{which}"] = {
                    stage: float(np.mean(v)) for stage, v in errors.items()}
            for which, (ms, _) in timing(ctx, scene, args, encoding).items():
                scores[f"{encoding}/{which}"]["lighting_ms"] = ms
        variances = y_variances(ctx, scene, args.variance_size, args.variance_frames)
        lit = variances["cosine"] > 0
        for which in SAMPLINGS:
            scores[f"{scene.settings.encoding}/{which}"]["y_variance"] = float(np.median(
                variances[which][lit] / variances["cosine"][lit]))
        for encoding in (scene.settings.encoding, "rgb"):
            base = scores[f"{encoding}/cosine"]
            for which in SAMPLINGS:
                row = scores[f"{encoding}/{which}"]
                row["noisy_equal_time"] = row["noisy"] * row["lighting_ms"] / base["lighting_ms"]
        results[name] = scores
        print(name, json.dumps(scores, indent=1), flush=True)
    lines = [f"# Lighting relMSE per --sampling ({args.size}x{args.size}, {args.frames} frames "
             f"of SVGF at 1 spp, mean of {args.seeds} seeds; {describe(ctx)})", "",
             "Noisy: the last frame's input (1 spp); equal time: noisy x lighting ms / "
             "cosine's. Lower is better; in brackets, cosine's over this one's.", "",
             "| scene | encoding | sampling | noisy | equal time | temporal | SVGF | "
             "lighting ms | Y var / cosine's |", "|---|---|---|---|---|---|---|---|---|"]
    for name, scores in results.items():
        for key, row in scores.items():
            if key == "truth_noise":
                continue
            encoding, which = key.split("/")
            base = scores[f"{encoding}/cosine"]

            def cell(stage: str, row=row, base=base) -> str:
                reference_stage = "noisy" if stage == "noisy_equal_time" else stage
                return f"{row[stage]:.4g} ({base[reference_stage] / row[stage]:.2f}x)"

            y_variance = f"{row['y_variance']:.3g}" if "y_variance" in row else "-"
            lines.append(f"| {name} | {encoding} | {which} | {cell('noisy')} | "
                         f"{cell('noisy_equal_time')} | {cell('temporal')} | "
                         f"{cell('denoised')} | {row['lighting_ms']:.2f} | {y_variance} |")
    lines += ["", "Ground truth's own relMSE: " + ", ".join(
        f"{name} {scores['truth_noise']:.2g}" for name, scores in results.items())]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sampling.md").write_text("\n".join(lines) + "\n")
    (args.out / "sampling.json").write_text(json.dumps(results, indent=1))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
