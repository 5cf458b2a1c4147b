"""Error of each encoding against the converged references, on every shipped scene.

For each scene at --size (default 64x64): the ground truth is the rgb encoding accumulated
over --reference-frames frames (unbiased: every sample is projected on the shading normal
as it is taken); each encoding's own converged reference is its accumulation (t and sh share
one T accumulation, projected two ways). Then --frames frames of SVGF per configuration,
scored on the last frame's demodulated irradiance (relMSE, epsilon 0.01) against both, and
the noisy frame against its own reference. The animated scene is scored at its last frame.

    .venv/bin/python scripts/bench_errors.py [--out docs/bench] [--size 64]

Prints the table and writes errors.md and errors.json to --out.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from app.bench.report import write_tables
from app.gl.context import create_context, describe
from app.metrics import rel_mse
from app.paths import SHIPPED_SCENES, shipped_scene
from app.reference import irradiance_with_projection
from app.renderer import Renderer
from app.scene import load_scene

CONFIGS = (("t", "document"), ("t", "hemisphere"), ("sh", "document"), ("rgb", "document"))


def layers_after(ctx, scene, frames: int, time: float | None, accumulate: bool,
                 **changes) -> dict[str, np.ndarray]:
    renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, **changes),
                        accumulate=accumulate)
    try:
        renderer.run(frames, time=time)
        return {name: pixels for name, (pixels, _) in renderer.layers().items()}
    finally:
        renderer.release()


def own_references(t_layers: dict, rgb: np.ndarray, chroma: str
                   ) -> dict[tuple[str, str], np.ndarray]:
    return {(encoding, projection): rgb if encoding == "rgb"
            else irradiance_with_projection(t_layers, encoding, projection, chroma)
            for encoding, projection in CONFIGS}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/bench"))
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--frames", type=int, default=32)
    parser.add_argument("--reference-frames", type=int, default=1024)
    args = parser.parse_args()
    ctx = create_context("auto")
    size = {"width": args.size, "height": args.size}
    results: dict[str, dict] = {}
    for name in SHIPPED_SCENES:
        scene = load_scene(shipped_scene(name))
        time = (args.frames - 1) / scene.settings.fps
        truth = layers_after(ctx, scene, args.reference_frames, time, True, encoding="rgb",
                             **size)
        t_ref = layers_after(ctx, scene, args.reference_frames, time, True, encoding="t",
                             **size)
        own = own_references(t_ref, truth["irradiance"], scene.settings.chroma)
        covered = truth["mesh_id"][..., 0] >= 0
        results[name] = {}
        for encoding, projection in CONFIGS:
            run = layers_after(ctx, scene, args.frames, None, False, encoding=encoding,
                               projection=projection, **size)
            ref = own[encoding, projection][covered]
            results[name][f"{encoding}/{projection}"] = {
                "noisy_vs_own": rel_mse(run["noisy"][covered], ref),
                "svgf_vs_own": rel_mse(run["irradiance"][covered], ref),
                "svgf_vs_truth": rel_mse(run["irradiance"][covered],
                                         truth["irradiance"][covered]),
                "converged_bias": rel_mse(ref, truth["irradiance"][covered]),
            }
            print(name, encoding, projection, {k: round(v, 4) for k, v in
                                               results[name][f"{encoding}/{projection}"].items()})
    lines = [f"# Error per encoding ({describe(ctx)})", "",
             f"Made by `.venv/bin/python scripts/bench_errors.py --size {args.size}`: "
             f"{args.size}x{args.size}, SVGF after {args.frames} frames, references of "
             f"{args.reference_frames} accumulated frames; relMSE of the demodulated "
             "irradiance over covered pixels. *own* = the encoding's own converged "
             "accumulation (what the denoiser loses), *truth* = rgb's (what the denoiser and "
             "the encoding lose together), *bias* = own vs truth (what the encoding loses).", "",
             "| scene | encoding / projection | noisy vs own | SVGF vs own | SVGF vs truth | "
             "converged bias |", "|---|---|---|---|---|---|"]
    for name, configs in results.items():
        for config, r in configs.items():
            lines.append(f"| {name} | {config} | {r['noisy_vs_own']:.4f} | {r['svgf_vs_own']:.4f}"
                         f" | {r['svgf_vs_truth']:.4f} | {r['converged_bias']:.4f} |")
    write_tables(args.out, "errors", lines, results)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
