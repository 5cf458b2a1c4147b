"""Experiments on the dynamic scene's lag, ghost and flicker beyond `tlight bench --events`
(whose module, app/bench/events.py, defines every figure): other encodings' and feedbacks'
rows, a setting changed, or the gradient's lambda replaced (docs/denoiser.md).

    PYTHONPATH=. .venv/bin/python scripts/dynamic_lag.py [--size 64] [--truth-spp 32]
        [--encodings t,rgb,sh] [--feedback atrous,temporal] [--gradient-scale X]
        [--set NAME=VALUE ...] [--timing R] [--out out/dynamic_lag]

(--gradient-scale overrides app/shared.py GRADIENT_SCALE, the lambda of alpha = clamp(lambda
|delta| / max luma, 1/64, 1), for this run: the experiment that chose it. --timing R: only
the temporal part's GPU time, svgf and asvgf interleaved, R rounds.)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from app import shared
from app.bench import events
from app.gl.context import create_context
from app.gl.shaders import SHARED_DEFINES
from app.paths import shipped_scene
from app.scene import load_scene
from scripts.svgf_after import setting_changes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--truth-spp", type=int, default=32, help="per half")
    parser.add_argument("--encodings", default="t,rgb,sh")
    parser.add_argument("--feedback", default="atrous,temporal")
    parser.add_argument("--timing", type=int, default=0, metavar="R")
    parser.add_argument("--gradient-scale", type=float, default=None)
    parser.add_argument("--out", type=Path, default=Path("out/dynamic_lag"))
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="a setting changed for every denoised run (not the truths)")
    args = parser.parse_args()
    changes = setting_changes(args.set)
    if args.gradient_scale is not None:
        shared.GRADIENT_SCALE = args.gradient_scale
        SHARED_DEFINES["GRADIENT_SCALE"] = args.gradient_scale  # what programs are built with
    ctx = create_context()
    truth_scene = load_scene(shipped_scene("dynamic"))
    scene = dataclasses.replace(truth_scene, settings=dataclasses.replace(
        truth_scene.settings, **changes))
    ev = events.scene_events(scene)
    size = (args.size, args.size)
    if args.timing:
        cost = events.temporal_cost(ctx, scene, ev, size, args.timing)
        print(f"temporal part, median ms per frame: svgf {cost['median_ms']['svgf']:.3f}, "
              f"asvgf {cost['median_ms']['asvgf']:.3f}: {cost['ratio']:.2f}x")
        return
    truth, noise = events.truths(ctx, truth_scene, ev, size, args.truth_spp, args.out)
    print(f"truth: 2 x {args.truth_spp} samples per pixel, its own relMSE {noise:.2e}")
    results = {}
    for feedback in args.feedback.split(","):
        for encoding in args.encodings.split(","):
            for temporal in events.TEMPORALS:
                key = f"{encoding}/{temporal}/feedback {feedback}"
                s = results[key] = events.score(events.render(
                    ctx, scene, ev, size, temporal=temporal, encoding=encoding,
                    feedback=feedback), truth, ev)
                ghosts = " ".join(f"age {a} {g['offset']:+.1%} ({g['relmse']:.3f})"
                                  for a, g in s["ghost"].items())
                print(f"{key}: steady {s['steady']:.4f} lag {s['lag']} | steady after "
                      f"{s['steady_after']:.4f} lag after {s['lag_after']} | ghost {ghosts} | "
                      f"changed {s['changed_relmse']:.4f} | flicker {s['flicker']:.4f}",
                      flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    name = (f"results_{args.size}_{args.encodings}_{args.feedback}_{shared.GRADIENT_SCALE:g}"
            + "".join(f"_{k}={v}" for k, v in changes.items()) + ".json")
    (args.out / name.replace(",", "+")).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
