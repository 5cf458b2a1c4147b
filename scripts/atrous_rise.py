"""Issue 12's a-trous criterion without the whole bench: per scene and encoding, the
demodulated lighting's relMSE after 0..N a-trous steps of the default denoiser (16 frames,
the bench's run_config), the largest rise of a step count over the smallest error of any
fewer steps (the bench's "most a step count exceeds a smaller one"), and the final image's
relMSE at N steps. Each --variant is a comma-separated list of settings run beside the
defaults; the truth is scripts/asvgf_default.py's cache (both halves merged, --spp each).

    PYTHONPATH=. .venv/bin/python scripts/atrous_rise.py helmet truck --size 128 \
        [--variant luma_stop_own=2 --variant sigma_l=3,luma_stop_own=2]
"""

from __future__ import annotations

import argparse

from app.bench.configs import DEFAULTS, Config
from app.bench.report import step_rise
from app.bench.run import run_config
from app.gl.context import create_context
from app.metrics import rel_mse
from app.paths import SCENE_DIR
from app.scene import load_scene
from app.settings import setting
from scripts.asvgf_default import CACHE, truth
from scripts.svgf_after import setting_changes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("scenes", nargs="+")
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--spp", type=int, default=512)
    parser.add_argument("--steps", type=int, default=DEFAULTS["atrous_iterations"])
    parser.add_argument("--variant", action="append", default=[], metavar="NAME=VALUE,...")
    parser.add_argument("--encodings", nargs="+", default=list(setting("encoding").choices))
    args = parser.parse_args()
    variants = [("defaults", {})] + [(v, setting_changes(v.split(","))) for v in args.variant]
    ctx = create_context()
    CACHE.mkdir(parents=True, exist_ok=True)
    steps = range(args.steps + 1)
    print(f"| scene | encoding | variant | lighting after {', '.join(map(str, steps))} steps "
          f"| rise | final ({args.steps} steps) |\n|---|---|---|---|---|---|")
    for name in args.scenes:
        scene = load_scene(SCENE_DIR / f"{name}.toml")
        time = (DEFAULTS["frames"] - 1) / scene.settings.fps if scene.animated else 0.0
        ref = truth(ctx, scene, args.size, args.spp, time)
        covered = ref["covered"]
        for encoding in args.encodings:
            for label, changes in variants:
                lighting, final = [], float("nan")
                for n in steps:
                    values = {**DEFAULTS, "encoding": encoding, "atrous_iterations": n,
                              **changes}
                    r = run_config(ctx, scene, (args.size, args.size),
                                   Config(label, "", values), [], 2, time)
                    lighting.append(rel_mse(r.irradiance[covered], ref["irradiance"][covered]))
                    final = rel_mse(r.beauty[covered], ref["beauty"][covered])
                rise = step_rise([{"atrous_iterations": n, "lighting": x}
                                  for n, x in zip(steps, lighting, strict=True)], "lighting")
                print(f"| {name} | {encoding} | {label} | "
                      f"{' '.join(f'{x:.4f}' for x in lighting)} | {rise:.3f} | {final:.4f} |",
                      flush=True)


if __name__ == "__main__":
    main()
