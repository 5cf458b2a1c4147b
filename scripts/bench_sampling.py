"""Lighting error of each --sampling (the primary hit's hemisphere strategy), per scene.

For each scene at --size (default 64x64): the ground truth is the bench's (app/reference.py:
rgb, cosine, accumulated to --reference-spp per half). Each sampling then runs the default
SVGF pipeline for --frames frames at 1 spp (at i / fps: the animated scenes move, and the
guide follows by reprojection), once per encoding (the scene's t, and rgb, whose noisy
signal is the irradiance estimate itself) and per seed (--seeds, averaged); scored on the
last frame's demodulated irradiance (relMSE, epsilon 0.01, on pixels with geometry) at
three stages: the noisy input (one frame, 1 spp), after the temporal pass, and after SVGF.
The lighting pass is timed apart with the renderer's GL timer queries: the samplings in
turn, --timing-rounds times, each --frames frames, each run's median frame (the first left
out); per sampling cosine's fastest round times the median over rounds of its ratio to
cosine's in the same round (paired: this machine's speed changes between rounds, by up to
1.6x, more than within one).
--timing-only does just that, on the scene's encoding, with the rays traced per frame.
"Equal time" scales the noisy relMSE by that time over cosine's (relMSE ~ 1/samples where
noise dominates).
Y's variance: per pixel the sample variance of T's Y over --variance-frames frames of
--accumulate (t, 1 spp, fp32, --variance-size), over cosine's, median over the pixels
(cosine's Y has infinite variance: its sample variance understates it).
The variance estimate's accuracy (sampling_variance.md), per sampling and --variance source
(moments, t) on the scene's encoding: --variance-seeds runs of --frames frames at
--variance-size; per pixel with geometry the true variance is the sample variance over the
seeds of the last frame's temporal stage luma (the a-trous input, projected on the geometric
normal as the luma it stops on), the estimate the variance pass's output (the blended
mean's, variance_scale mean) averaged over the seeds; reported: the median over pixels of
estimate / true, the median of |log2(estimate / true)| and the share of pixels whose
estimate is 0. The truth's own relative error is sqrt(2 / (seeds - 1)).
Variants: the four --sampling strategies, and guided_all (--sampling guided
--sampling-guide all: the guide holds next-event estimation's samples too).

    .venv/bin/python scripts/bench_sampling.py [--out docs/bench] [--size 64]

Prints the table and writes sampling.md and sampling.json to --out.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from app import tmath
from app.bench.report import write_tables
from app.gl.context import create_context, describe
from app.metrics import rel_mse
from app.paths import SHIPPED_SCENES, shipped_scene
from app.reference import reference
from app.renderer import Renderer
from app.scene import load_scene
from app.shared import SAMPLINGS

STAGES = ("noisy", "temporal", "denoised")
# name -> the settings it changes (VARIANTS["cosine"] is every ratio's baseline).
VARIANTS: dict[str, dict[str, str]] = {
    **{which: {"sampling": which} for which in SAMPLINGS},
    "guided_all": {"sampling": "guided", "sampling_guide": "all"},
}


def y_variances(ctx, scene, size: int, frames: int, variants: list[str]
                ) -> dict[str, np.ndarray]:
    """Per variant, per pixel with geometry, the variance of T's Y over the frames."""
    variances = {}
    for seed, which in enumerate(variants):
        settings = dataclasses.replace(scene.settings, width=size, height=size, spp=1,
                                       encoding="t", precision="fp32", **VARIANTS[which],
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


def temporal_luma(renderer: Renderer) -> dict[str, np.ndarray]:
    """The luma the a-trous stops on, of the temporal stage (signal_luma: the signal's
    irradiance on the geometric normal, the numpy mirror), and the variance pass's estimate,
    both in physical units."""
    s = renderer.settings
    v_I = renderer.read("T_temporal.v_I") / renderer.exposure
    CoCg = (renderer.read("T_temporal.CoCg")[..., :2] / renderer.exposure
            if "T_temporal.CoCg" in renderer.pool else np.zeros(v_I.shape[:-1] + (2,)))
    ng = renderer.read("normal_geometric")[..., :3]
    irradiance = tmath.signal_irradiance(tmath.T(v_I, CoCg), ng, ng, s.encoding, s.projection,
                                         s.chroma, sh_irradiance=s.sh_irradiance)
    return {"temporal_luma": irradiance @ np.asarray(tmath.LUMA),
            "variance_physical": renderer.read("variance")[..., 0] / renderer.exposure ** 2}


def variance_accuracy(ctx, scene, args: argparse.Namespace, which: str, source: str
                      ) -> dict[str, float]:
    """The variance pass's estimate against the variance over seeds (see above)."""
    lumas, estimates = [], []
    for seed in range(args.variance_seeds):
        layers = run(ctx, scene, args.variance_size, args.frames, inspect=temporal_luma,
                     **VARIANTS[which], variance=source, seed=300 + seed)[0]
        lumas.append(layers["temporal_luma"])
        estimates.append(layers["variance_physical"])
        covered = layers["mesh_id"][..., 0] >= 0
    truth = np.array(lumas, np.float64)[:, covered].var(axis=0, ddof=1)
    estimate = np.array(estimates, np.float64)[:, covered].mean(axis=0)
    lit = truth > 0
    ratio = estimate[lit] / truth[lit]
    with np.errstate(divide="ignore"):
        log_error = np.abs(np.log2(ratio))
    return {"ratio": float(np.median(ratio)), "log2_error": float(np.median(log_error)),
            "zero": float(np.mean(estimate[lit] <= 0))}


def command() -> str:
    """This run's command line, for the tables' headers."""
    return f"`{shlex.join(['scripts/bench_sampling.py', *sys.argv[1:]])}`"


def variance_table(ctx, args: argparse.Namespace) -> list[str]:
    lines = [f"# The variance estimate per --sampling ({args.variance_size}x"
             f"{args.variance_size}, frame {args.frames} of SVGF at 1 spp, "
             f"{args.variance_seeds} seeds; {describe(ctx)})", "", command(), "",
             "Estimate: the variance pass's output (the blended mean's variance), mean over "
             "the seeds; true: the variance over the seeds of the temporal stage's luma (its "
             f"own relative error {np.sqrt(2 / (args.variance_seeds - 1)):.2f}). Median over "
             "lit pixels.", "",
             "| scene | sampling | --variance | estimate / true | abs log2 error | "
             "estimate 0 |", "|---|---|---|---|---|---|"]
    results: dict[str, dict] = {}
    for name in args.scenes:
        scene = load_scene(shipped_scene(name))
        for which in args.variants:
            for source in ("moments", "t"):
                row = variance_accuracy(ctx, scene, args, which, source)
                results.setdefault(name, {})[f"{which}/{source}"] = row
                lines.append(f"| {name} | {which} | {source} | {row['ratio']:.3g} | "
                             f"{row['log2_error']:.2f} | {row['zero']:.1%} |")
                print(lines[-1], flush=True)
    write_tables(args.out, "sampling_variance", lines, results)
    return lines


def run(ctx, scene, size: int, frames: int,
        inspect: Callable[[Renderer], dict[str, np.ndarray]] | None = None, **changes
        ) -> tuple[dict, float, int]:
    """The last frame's stage layers (irradiance on the shading normal) and what inspect
    reads from the renderer, the lighting pass's median frame (milliseconds, the first
    frame left out) and rays per frame."""
    settings = dataclasses.replace(scene.settings, width=size, height=size, spp=1,
                                   frames=frames, **changes)
    renderer = Renderer(ctx, scene, settings, jitter=False)
    try:
        renderer.run(frames)
        layers = {k: v for k, (v, _) in renderer.layers().items()}
        if inspect is not None:
            layers |= inspect(renderer)
        ms = float(np.median([f["lighting"] for f in list(renderer.timers.frames)[1:]]))
        return layers, ms, renderer.stats.rays // frames
    finally:
        renderer.release()


def timing(ctx, scene, args: argparse.Namespace, encoding: str
           ) -> dict[str, tuple[float, int]]:
    """Per variant the lighting pass's milliseconds and rays per frame (see above)."""
    times: dict[str, list[float]] = {which: [] for which in args.variants}
    rays: dict[str, int] = {}
    for _ in range(args.timing_rounds):
        for which in args.variants:
            _, ms, rays[which] = run(ctx, scene, args.size, args.frames, encoding=encoding,
                                     **VARIANTS[which])
            times[which].append(ms)
    fastest = min(times["cosine"])
    return {which: (fastest * float(np.median(np.divide(times[which], times["cosine"]))),
                    rays[which]) for which in args.variants}


def timing_table(ctx, args: argparse.Namespace) -> None:
    lines = [f"# Lighting pass per --sampling ({args.size}x{args.size}, cosine's fastest of "
             f"{args.timing_rounds} rounds' median frame times the median of each round's "
             f"ratio to it; {describe(ctx)})", "", command(), "",
             "| scene | sampling | lighting ms | x cosine's | rays per frame |",
             "|---|---|---|---|---|"]
    results: dict[str, dict[str, float]] = {}
    for name in args.scenes:
        scene = load_scene(shipped_scene(name))
        measured = timing(ctx, scene, args, scene.settings.encoding)
        results[name] = {which: ms for which, (ms, _) in measured.items()}
        for which, (ms, rays) in measured.items():
            lines.append(f"| {name} | {which} | {ms:.2f} | {ms / measured['cosine'][0]:.2f} | "
                         f"{rays} |")
    write_tables(args.out, "sampling_timing", lines, results)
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
    parser.add_argument("--variance-seeds", type=int, default=16)
    parser.add_argument("--scenes", nargs="*", default=list(SHIPPED_SCENES))
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--timing-only", action="store_true")
    parser.add_argument("--variance-only", action="store_true")
    parser.add_argument("--timing-json", type=Path, nargs="+", help="lighting ms per scene "
                        "and variant from --timing-only runs (their sampling_timing.json; "
                        "per scene the fastest of those that have it; the scene's "
                        "encoding's, used for both) "
                        "instead of timing here")
    args = parser.parse_args()
    if args.variants[0] != "cosine":
        parser.error("--variants: the first must be cosine (every ratio's baseline)")
    ctx = create_context("auto")
    if args.timing_only:
        timing_table(ctx, args)
        return
    if args.variance_only:
        variance_table(ctx, args)
        return
    timings = None
    if args.timing_json:
        runs = [json.loads(path.read_text()) for path in args.timing_json]
        timings = {name: {which: min(run[name][which] for run in runs if name in run)
                          for which in args.variants} for name in args.scenes}
    results: dict[str, dict] = {}
    for name in args.scenes:
        scene = load_scene(shipped_scene(name))
        time = (args.frames - 1) / scene.settings.fps if scene.animated else 0.0
        truth = reference(ctx, scene, (args.size, args.size), args.reference_spp, time,
                          args.out / "cache", [])
        covered = truth.covered
        scores: dict[str, dict] = {"truth_noise": truth.noise("irradiance")}
        for encoding in (scene.settings.encoding, "rgb"):
            for which in args.variants:
                errors = {stage: [] for stage in STAGES}
                for seed in range(args.seeds):
                    layers = run(ctx, scene, args.size, args.frames, encoding=encoding,
                                 **VARIANTS[which], seed=100 + seed)[0]
                    for stage in STAGES:
                        errors[stage].append(rel_mse(layers[stage][covered],
                                                     truth.irradiance[covered]))
                scores[f"{encoding}/{which}"] = {
                    stage: float(np.mean(v)) for stage, v in errors.items()}
            measured = (timings[name] if timings
                        else {which: ms for which, (ms, _) in
                              timing(ctx, scene, args, encoding).items()})
            for which in args.variants:
                scores[f"{encoding}/{which}"]["lighting_ms"] = measured[which]
        variances = y_variances(ctx, scene, args.variance_size, args.variance_frames,
                                args.variants)
        lit = variances["cosine"] > 0
        for which in args.variants:
            scores[f"{scene.settings.encoding}/{which}"]["y_variance"] = float(np.median(
                variances[which][lit] / variances["cosine"][lit]))
        for encoding in (scene.settings.encoding, "rgb"):
            base = scores[f"{encoding}/cosine"]
            for which in args.variants:
                row = scores[f"{encoding}/{which}"]
                row["noisy_equal_time"] = row["noisy"] * row["lighting_ms"] / base["lighting_ms"]
        results[name] = scores
        print(name, json.dumps(scores, indent=1), flush=True)
    lines = [f"# Lighting relMSE per --sampling ({args.size}x{args.size}, {args.frames} frames "
             f"of SVGF at 1 spp, mean of {args.seeds} seeds; {describe(ctx)})", "", command(), "",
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
    write_tables(args.out, "sampling", lines, results)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
