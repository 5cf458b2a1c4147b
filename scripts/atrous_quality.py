"""A-trous variants against the ground truth (issue 15: atrous_kernel, the step count).

For every shipped scene: the bench's ground truth (app/reference.py, cached) and the bench's
default configuration (app/bench/configs.py DEFAULTS: 16 frames, SVGF) rendered once per
variant, scored as the bench scores it (final and lighting relMSE, app/bench/run.py). A
variant is a list of NAME=VALUE settings changes; the defaults are always the first row.

    PYTHONPATH=. .venv/bin/python scripts/atrous_quality.py [--size 96] [--spp 512]
        [--out docs/bench] [--scenes cornell sponza ...]
        --variant atrous_kernel=3x3 --variant atrous_iterations=4,atrous_kernel=3x3 ...

Writes atrous_quality.json (one row per scene and variant) to --out, caches the truths in
out/atrous_quality, and prints the table:
each variant's relMSE and its ratio to the defaults' on the same truth.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from app.bench.configs import DEFAULTS, Config
from app.bench.run import FLICKER_FRAMES, run_config, score
from app.gl.context import create_context
from app.paths import SHIPPED_SCENES, shipped_scene
from app.reference import reference
from app.scene import load_scene
from scripts.svgf_after import setting_changes

CACHE = Path("out/atrous_quality")  # the ground truths (git-ignored)


def variant_config(scene, changes: dict) -> tuple:
    """The scene with the variant's settings, and the bench configuration carrying those of
    its axes (run_config applies a Config's DEFAULTS keys over the scene's settings)."""
    own = {k: v for k, v in changes.items() if k not in DEFAULTS}
    values = {**DEFAULTS, **{k: v for k, v in changes.items() if k in DEFAULTS}}
    changed = dataclasses.replace(scene, settings=dataclasses.replace(scene.settings, **own))
    return changed, Config("variant", "defaults", values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=96)
    parser.add_argument("--spp", type=int, default=512, help="ground-truth samples per stream")
    parser.add_argument("--out", type=Path, default=Path("docs/bench"))
    parser.add_argument("--scenes", nargs="+", default=list(SHIPPED_SCENES))
    parser.add_argument("--variant", action="append", default=[], metavar="NAME=VALUE,...")
    args = parser.parse_args()
    variants = [{}, *(setting_changes(v.split(",")) for v in args.variant)]
    size = (args.size, args.size)
    ctx = create_context()
    rows = []
    for name in args.scenes:
        scene = load_scene(shipped_scene(name))
        flicker_times = ([(DEFAULTS["frames"] - FLICKER_FRAMES + i) / scene.settings.fps
                          for i in range(FLICKER_FRAMES)] if scene.animated else [])
        time = (DEFAULTS["frames"] - 1) / scene.settings.fps if scene.animated else 0.0
        truth = reference(ctx, scene, size, args.spp, time, CACHE, flicker_times)
        base = None
        for changes in variants:
            changed, config = variant_config(scene, changes)
            row = score(run_config(ctx, changed, size, config, [], 2, time), truth)
            result = {"scene": name, "variant": ",".join(f"{k}={v}" for k, v in
                                                        changes.items()) or "defaults",
                      "final_rel_mse": row["final_rel_mse"],
                      "lighting_rel_mse": row["lighting_rel_mse"]}
            base = base or result
            rows.append(result)
            print(f"{name:10s} {result['variant']:55s} final {result['final_rel_mse']:.5f} "
                  f"({result['final_rel_mse'] / base['final_rel_mse']:.3f}x) lighting "
                  f"{result['lighting_rel_mse']:.5f} "
                  f"({result['lighting_rel_mse'] / base['lighting_rel_mse']:.3f}x)", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "atrous_quality.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
