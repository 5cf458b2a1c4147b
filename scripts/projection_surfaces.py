"""Each projection's converged irradiance against the rgb encoding's, per surface of the
Cornell box at one bounce (issue 11's comparison), from the renderer's own shaders.

    PYTHONPATH=. .venv/bin/python scripts/projection_surfaces.py [--size 96] [--frames 64]
        [--spp 16] [--out docs/bench/projection_surfaces]

Renders `tlight render assets/scenes/cornell.toml --bounces 1 --accumulate` once per
projection and chroma weighting with the t encoding and once with --encoding rgb (same seed,
so the same samples), and writes OUT.md and OUT.json: per surface (walls, ceiling, floor, box
tops, box fronts), the ratio of mean irradiance luma to rgb's, the share of that surface's
pixels more than 10% off, and the irradiance relMSE over all covered pixels.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
from pathlib import Path

import numpy as np

from app.gl.context import create_context
from app.metrics import rel_mse
from app.paths import shipped_scene
from app.renderer import Renderer
from app.scene import load_scene
from app.shared import CHROMAS, PROJECTIONS
from app.tmath import LUMA

# Cornell meshes in cornell.toml's order
MESHES = ("floor", "ceiling", "back wall", "green wall", "red wall", "small box", "tall box")


def _converged(ctx, scene, frames: int, **changes) -> dict[str, np.ndarray]:
    # Pixel centres for both (rgb would box-filter by default): projections, not filters,
    # are compared.
    renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, **changes),
                        accumulate=True, jitter=False)
    try:
        renderer.run(frames, time=0.0)
        layers = renderer.layers()
        return {name: layers[name][0] for name in ("irradiance", "mesh_id",
                                                   "normal_geometric", "position")}
    finally:
        renderer.release()


def surfaces(layers: dict[str, np.ndarray], eye: np.ndarray) -> dict[str, np.ndarray]:
    """Pixel masks: each wall, and each box's top and its sides that face the camera."""
    mesh = layers["mesh_id"][..., 0].round().astype(int)
    ng = layers["normal_geometric"]
    to_eye = eye - layers["position"]
    to_eye /= np.linalg.norm(to_eye, axis=-1, keepdims=True)
    masks = {name: mesh == i for i, name in enumerate(MESHES) if "box" not in name}
    for i, name in enumerate(MESHES):
        if "box" in name:
            masks[f"{name} top"] = (mesh == i) & (ng[..., 1] > 0.9)
            masks[f"{name} fronts"] = ((mesh == i) & (np.abs(ng[..., 1]) < 0.1)
                                       & (np.sum(ng * to_eye, -1) > 0.2))
    return masks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=96)
    parser.add_argument("--frames", type=int, default=64)
    parser.add_argument("--spp", type=int, default=16)
    parser.add_argument("--out", type=Path, default=Path("docs/bench/projection_surfaces"))
    args = parser.parse_args()
    ctx = create_context("auto")
    scene = load_scene(shipped_scene("cornell"))
    common = {"width": args.size, "height": args.size, "bounces": 1, "spp": args.spp}
    truth = _converged(ctx, scene, args.frames, encoding="rgb", **common)
    masks = {name: mask for name, mask in
             surfaces(truth, np.asarray(scene.camera.at(0.0)[0], np.float64)).items()
             if mask.any()}  # the tall box's top is out of view
    covered = truth["mesh_id"][..., 0] >= 0
    reference = truth["irradiance"] @ LUMA
    results = {}
    for projection, chroma in itertools.product(PROJECTIONS, CHROMAS):
        image = _converged(ctx, scene, args.frames, encoding="t", projection=projection,
                           chroma=chroma, **common)["irradiance"]
        luma = image @ LUMA
        per_surface = {}
        for name, mask in masks.items():
            lit = mask & (reference > 1e-6)
            ratio = luma[lit] / reference[lit]
            per_surface[name] = {"ratio": float(luma[lit].mean() / reference[lit].mean()),
                                 "off_10pct": float(np.mean(np.abs(ratio - 1) > 0.1))}
        results[f"{projection} | {chroma}"] = {
            "surfaces": per_surface,
            "rel_mse": rel_mse(image[covered], truth["irradiance"][covered])}
    command = (f"PYTHONPATH=. .venv/bin/python scripts/projection_surfaces.py --size {args.size}"
               f" --frames {args.frames} --spp {args.spp}")
    names = list(masks)
    lines = ["# Projections against the rgb encoding per surface (Cornell box, one bounce)", "",
             f"Made by `{command}`: converged `--accumulate`, {args.size}x{args.size}, "
             f"{args.frames * args.spp} samples per pixel, the same seed for every run. Each "
             "cell: mean irradiance luma / rgb's, and in brackets the share of the surface's "
             "pixels more than 10% off (luma: the same for both chroma weightings); relMSE is "
             "of the RGB irradiance over all covered pixels, so it sees the colour too "
             "(ALGORITHM.md section 4c).", "",
             "| projection | chroma | relMSE | " + " | ".join(names) + " |",
             "|---|---|---|" + "---|" * len(names)]
    for projection, result in results.items():
        cells = [f"{result['surfaces'][n]['ratio']:.3f} ({result['surfaces'][n]['off_10pct']:.0%})"
                 for n in names]
        lines.append(f"| {projection} | {result['rel_mse']:.2e} | " + " | ".join(cells) + " |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    args.out.with_suffix(".json").write_text(json.dumps(
        {"command": command, "results": results}, indent=1) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
