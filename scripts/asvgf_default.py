"""svgf against asvgf as `tlight bench` scores them, on a few configurations only (stop 19).

Per scene: the bench's own run_config (warm-up, reset_history, pixel centres) for the
default 5-step denoiser after 16 frames (and 64 on a static camera) with `temporal` = svgf
and asvgf, the noisy input (rgb 1f accumulate) and the OIDN peer (rgb 1f); relMSE of the
final image and of the demodulated lighting against the bench's ground truth (app/reference.py,
both halves merged), refined once to --spp per half. The truth depends only on the scene and
size, not on the denoiser, so it is cached in out/asvgf_default/ by scene and size (the
bench's cache is keyed by the whole renderer's source and would be rebuilt on every shader
edit).

    PYTHONPATH=. .venv/bin/python scripts/asvgf_default.py animated sponza --size 96 \
        [--spp 512] [--set alpha=0.05 ...] [--temporal asvgf] [--frames 16 64]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from app.bench.configs import DEFAULTS, Config
from app.bench.run import run_config
from app.gl.context import create_context
from app.metrics import rel_mse
from app.paths import SCENE_DIR
from app.reference import reference, refine
from app.scene import load_scene
from scripts.svgf_after import setting_changes

CACHE = Path("out/asvgf_default")


def truth(ctx, scene, size: int, spp: int, time: float) -> dict[str, np.ndarray]:
    path = CACHE / f"truth_{scene.path.stem}_{size}_{spp}.npz"
    if not path.exists():
        ref = reference(ctx, scene, (size, size), min(spp, 256), time, CACHE / "bench", [])
        while ref.spp < spp:
            ref = refine(ctx, scene, ref)
        np.savez_compressed(path, beauty=ref.beauty, irradiance=ref.irradiance,
                            covered=ref.covered)
    data = np.load(path)
    return {k: data[k] for k in ("beauty", "irradiance", "covered")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("scenes", nargs="+")
    parser.add_argument("--size", type=int, default=96)
    parser.add_argument("--spp", type=int, default=512)
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="a setting for the denoised configurations")
    parser.add_argument("--temporal", nargs="+", default=["svgf", "asvgf"])
    parser.add_argument("--frames", type=int, nargs="+", default=[16, 64])
    parser.add_argument("--no-peers", action="store_true", help="skip noisy and OIDN")
    args = parser.parse_args()
    changes = setting_changes(args.set)
    ctx = create_context()
    CACHE.mkdir(parents=True, exist_ok=True)
    print("| scene | config | final relMSE | lighting relMSE |\n|---|---|---|---|")
    for name in args.scenes:
        scene = load_scene(SCENE_DIR / f"{name}.toml")
        time = (DEFAULTS["frames"] - 1) / scene.settings.fps if scene.animated else 0.0
        ref = truth(ctx, scene, args.size, args.spp, time)
        configs = [Config(f"{temporal} {frames}f", "", {**DEFAULTS, "temporal": temporal,
                                                         "frames": frames, **changes})
                   for temporal in args.temporal for frames in args.frames
                   if frames == DEFAULTS["frames"] or not scene.animated]
        if not args.no_peers:
            configs += [Config("noisy rgb 1f", "", {**DEFAULTS, "encoding": "rgb", "frames": 1},
                               "accumulate"),
                        Config("oidn rgb 1f", "", {**DEFAULTS, "encoding": "rgb", "frames": 1},
                               "oidn")]
        covered = ref["covered"]
        for config in configs:
            r = run_config(ctx, scene, (args.size, args.size), config, [], 2, time)
            final = rel_mse(r.beauty[covered], ref["beauty"][covered])
            lighting = (rel_mse(r.irradiance[covered], ref["irradiance"][covered])
                        if r.irradiance is not None else float("nan"))
            print(f"| {name} | {config.label} | {final:.4g} | {lighting:.4g} |", flush=True)


if __name__ == "__main__":
    main()
