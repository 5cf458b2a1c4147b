"""The noisy frame's lighting relMSE per --sampling over many seeds, with its standard error.

scripts/bench_sampling.py scores the last of --frames frames (1 spp, the default pipeline, the
animated scenes moving at i / fps) on a few seeds; a guide's heavy-tailed samples make that
mean swing by tens of percent between seeds. This runs the same frame for --seeds seeds per
variant and prints the mean relMSE (against the bench's ground truth, cached in --cache),
its standard error and cosine's over it. A variant is a sampling, optionally followed by
app/shared.py constants to compile in instead (as scripts/bench_guide_bound.py sets them).
--still holds an animated scene at the last frame's time for all the frames (a guide of the
same age without motion); --temporal picks the temporal filter (A-SVGF's gradient pixels
take unguided samples, ALGORITHM.md section 6):

    PYTHONPATH=. .venv/bin/python scripts/sampling_seeds.py animated --seeds 12 \
        --variants guided guided_histogram guided_histogram,SAMPLING_UNIFORM_SHARE=0
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from app import shared
from app.gl.context import create_context
from app.metrics import rel_mse
from app.paths import shipped_scene
from app.reference import reference
from app.renderer import Renderer
from app.scene import load_scene
from scripts.bench_guide_bound import set_constant


def noisy_errors(ctx, scene, args: argparse.Namespace, truth, sampling: str) -> np.ndarray:
    """Per seed the relMSE of the last frame's noisy input."""
    fps = scene.settings.fps
    errors = []
    for seed in range(1, args.seeds + 1):
        settings = dataclasses.replace(scene.settings, width=args.size, height=args.size,
                                       spp=1, seed=seed, sampling=sampling,
                                       temporal=args.temporal)
        renderer = Renderer(ctx, scene, settings, jitter=False)
        try:
            for index in range(args.frames):
                shown = args.frames - 1 if args.still else index
                renderer.render(shown / fps if scene.animated else 0.0)
            noisy = renderer.project_signal("T_noisy")
            errors.append(rel_mse(noisy[truth.covered], truth.irradiance[truth.covered]))
        finally:
            renderer.release()
    return np.array(errors)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="+")
    parser.add_argument("--variants", nargs="+", default=list(shared.GUIDED_SAMPLINGS),
                        metavar="SAMPLING[,CONSTANT=VALUE...]")
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--seeds", type=int, default=12)
    parser.add_argument("--still", action="store_true")
    parser.add_argument("--temporal", default="asvgf", choices=("svgf", "asvgf"))
    parser.add_argument("--reference-spp", type=int, default=1024)
    parser.add_argument("--cache", type=Path, default=Path("docs/bench/cache"))
    args = parser.parse_args()
    if args.seeds < 2:
        parser.error("--seeds: at least 2 (a standard error needs them)")
    ctx = create_context("auto")
    print("| scene | variant | noisy relMSE (mean of seeds) | standard error | cosine's / this |"
          "\n|---|---|---|---|---|")
    for name in args.scenes:
        scene = load_scene(shipped_scene(name))
        time = (args.frames - 1) / scene.settings.fps if scene.animated else 0.0
        truth = reference(ctx, scene, (args.size, args.size), args.reference_spp, time,
                          args.cache, [])
        cosine = noisy_errors(ctx, scene, args, truth, "cosine").mean()
        print(f"| {name} | cosine | {cosine:.4g} | - | 1.00 |", flush=True)
        for variant in args.variants:
            sampling, *constants = variant.split(",")
            defaults = {}
            for item in constants:
                key, value = item.split("=")
                defaults[key] = getattr(shared, key)
                set_constant(key, float(value))
            errors = noisy_errors(ctx, scene, args, truth, sampling)
            for key, value in defaults.items():
                set_constant(key, value)
            error = errors.std(ddof=1) / np.sqrt(len(errors))
            print(f"| {name} | {variant} | {errors.mean():.4g} | {error:.2g} | "
                  f"{cosine / errors.mean():.2f} |", flush=True)


if __name__ == "__main__":
    main()
