"""How far can a one-lobe guide go? --sampling guided with a converged guide (issue 13's bound).

Per scene at --size, the camera and the scene held at the bench's last frame's time
(scripts/bench_sampling.py: (frames - 1) / fps on the animated scenes): --warmup frames fill
the guide (its running mean capped at --guide-frames frames instead of
SAMPLING_GUIDE_FRAMES, so that it converges to the pixel's mean of luma(L cos) (w, 1)),
then each of --measure frames' noisy input (1 spp) is scored against the bench's ground
truth (relMSE on pixels with geometry, the mean over the frames). cosine runs the same
frames. --temporal svgf: A-SVGF's gradient pixels take unguided samples (ALGORITHM.md
section 6), which would dilute the bound; the noisy input is the same under either.
--defensive and --kappa-max replace SAMPLING_DEFENSIVE and SAMPLING_KAPPA_MAX (app/shared.py),
each value a variant of its own.

    .venv/bin/python scripts/bench_guide_bound.py --scenes sponza animated --size 64

Prints one table row per scene and variant, as cosine's relMSE over the variant's.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
from pathlib import Path

import numpy as np

from app import shared
from app.gl import shaders
from app.gl.context import create_context
from app.metrics import rel_mse
from app.paths import shipped_scene
from app.reference import reference
from app.renderer import Renderer
from app.scene import load_scene


def set_constant(name: str, value: float) -> None:
    """An app/shared.py constant as the host and the next compiled shaders see it (the
    shaders' preamble is built once, at import: app/gl/shaders.py SHARED_DEFINES)."""
    setattr(shared, name, value)
    shaders.SHARED_DEFINES[name] = value


def noisy_error(ctx, scene, args: argparse.Namespace, truth, time: float,
                **changes) -> float:
    """The mean relMSE of the noisy input over the measured frames (see above)."""
    settings = dataclasses.replace(scene.settings, width=args.size, height=args.size, spp=1,
                                   temporal="svgf", seed=args.seed, **changes)
    renderer = Renderer(ctx, scene, settings, jitter=False)
    errors: list[float] = []

    def score(index: int) -> None:
        if index >= args.warmup:
            noisy = renderer.project_signal("T_noisy")
            errors.append(rel_mse(noisy[truth.covered], truth.irradiance[truth.covered]))

    try:
        renderer.run(args.warmup + args.measure, time=time, on_frame=score)
    finally:
        renderer.release()
    return float(np.mean(errors))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", nargs="+", default=["sponza", "animated"])
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--frames", type=int, default=16, help="the bench's frames: the time")
    parser.add_argument("--warmup", type=int, default=256)
    parser.add_argument("--measure", type=int, default=32)
    parser.add_argument("--guide-frames", type=float, default=4096.0)
    parser.add_argument("--defensive", type=float, nargs="+",
                        default=[shared.SAMPLING_DEFENSIVE])
    parser.add_argument("--kappa-max", type=float, nargs="+",
                        default=[shared.SAMPLING_KAPPA_MAX])
    parser.add_argument("--sampling-guide", default="hemisphere")
    parser.add_argument("--sampling", nargs="+", default=["guided"],
                        choices=shared.GUIDED_SAMPLINGS)
    parser.add_argument("--reference-spp", type=int, default=1024)
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--cache", type=Path, default=Path("docs/bench/cache"))
    args = parser.parse_args()
    for name, value in (("--defensive", min(args.defensive)), ("--warmup", args.warmup),
                        ("--measure", args.measure - 1), ("--guide-frames",
                                                          args.guide_frames - 1)):
        if not value >= 0:
            parser.error(f"{name}: out of range")
    ctx = create_context("auto")
    set_constant("SAMPLING_GUIDE_FRAMES", args.guide_frames)
    print("| scene | variant | noisy relMSE | cosine's / this |\n|---|---|---|---|")
    for name in args.scenes:
        scene = load_scene(shipped_scene(name))
        time = (args.frames - 1) / scene.settings.fps if scene.animated else 0.0
        truth = reference(ctx, scene, (args.size, args.size), args.reference_spp, time,
                          args.cache, [])
        cosine = noisy_error(ctx, scene, args, truth, time, sampling="cosine")
        print(f"| {name} | cosine | {cosine:.4g} | 1.00 |", flush=True)
        for defensive, kappa_max in itertools.product(args.defensive, args.kappa_max):
            set_constant("SAMPLING_DEFENSIVE", defensive)
            set_constant("SAMPLING_KAPPA_MAX", kappa_max)
            for which in args.sampling:
                guided = noisy_error(ctx, scene, args, truth, time, sampling=which,
                                     sampling_guide=args.sampling_guide)
                print(f"| {name} | {which}, defensive {defensive:g}, kappa max "
                      f"{kappa_max:g}, guide {args.guide_frames:g} frames | {guided:.4g} | "
                      f"{cosine / guided:.2f} |", flush=True)


if __name__ == "__main__":
    main()
