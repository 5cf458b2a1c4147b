"""Issue 12's criteria on the denoiser as it is now, per stage (a trimmed denoiser_stages.py).

At --size (128) against the cached rgb fp32 truths of scripts/denoiser_stages.py
(out/denoiser_stages/, rendered there if missing): the animated scene (camera moving,
16 frames, scored at frame 15) and Sponza (static, 16 and 64 frames), for t/hemisphere_ring
(the default) and rgb. Per run: relMSE of the noisy input, the temporal result and the
output after each a-trous step 0..4 (steps 1..4 by the numpy mirror of atrous_step.comp
from the GPU's T_temporal and variance: exact while the history does not depend on the
steps, i.e. feedback = temporal; the GPU's 5-step output is scored too), by region (all,
shadow, lit, disoccluded) and the shadow's luma ratio. Criteria printed per run: final <=
0.5 x noisy, max over steps k of final(k) / final(k - 1) <= 1.05 (k = 1..5 against the
temporal result for k = 0), and Sponza's final at 64 frames below 16.

    PYTHONPATH=. .venv/bin/python scripts/svgf_after.py \
        [--out docs/denoiser/after.json] [--set name=value ...] [--only animated]

--set changes a setting for every run (e.g. --set feedback=atrous --set history_clamp=0
measures the "before"). ~2 minutes on 2 shared cores with the truths cached.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from app.gl.context import create_context
from app.metrics import rel_mse
from app.renderer import Renderer
from app.scene import load_scene
from scripts.denoiser_stages import OUT_CACHE, atrous_chain, regions, render, score, truth

ENCODINGS = ("t", "rgb")  # each with the default projection, hemisphere_ring


def _value(text: str) -> int | float | str:
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def setting_changes(items: list[str]) -> dict:
    """--set NAME=VALUE items as settings changes (numbers where they parse)."""
    return {k: _value(v) for k, v in (item.split("=", 1) for item in items)}


def box_truth(ctx, name: str, scene, time: float, size: int, frames: int, spp: int
              ) -> np.ndarray:
    """The rgb fp32 accumulation with pixel-area sampling (jitter on: each pixel's
    box-filtered mean), cached next to the pixel-centre truths."""
    path = OUT_CACHE / f"truth_box_{name}_{size}_{frames}x{spp}.npz"
    if path.exists():
        return np.load(path)["final"]
    r = Renderer(ctx, scene, dataclasses.replace(
        scene.settings, width=size, height=size, spp=spp, precision="fp32", encoding="rgb",
        seed=101), accumulate=True, jitter=True)
    try:
        r.run(frames, time=time)
        final = r.project_signal(r.t_source)
    finally:
        r.release()
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, final=final)
    return final


def measure(ctx, name: str, frames: int, moving: bool, size: int, changes: dict,
            box: bool = False, encodings: tuple[str, ...] = ENCODINGS) -> dict:
    scene = load_scene(f"assets/scenes/{name}.toml")
    time = 15 / scene.settings.fps
    tr = truth(ctx, name, scene, time, size, 128, 4)
    t_rgb = 0.5 * (tr["half_a"] + tr["half_b"])
    cov = tr["covered"]
    t_box = box_truth(ctx, name, scene, time, size, 256, 4) if box else None
    out = {}
    projection = "hemisphere_ring"
    for encoding in encodings:
        fr = render(ctx, scene, frames, None if moving else time, width=size, height=size,
                    encoding=encoding, projection=projection, **changes)
        hist = fr.raw["history_length"][..., 0]
        masks = regions(t_rgb, cov, hist)
        rows = {"noisy": score(fr.stage["T_noisy"], t_rgb, masks),
                "temporal": score(fr.stage["T_temporal"], t_rgb, masks)}
        chain, _ = atrous_chain(fr, fr.settings.atrous_iterations, fr.settings,
                                steps=[min(1 << i, fr.settings.atrous_max_spacing)
                                       for i in range(fr.settings.atrous_iterations)])
        for i, img in enumerate(chain):
            rows[f"step {i}"] = score(img, t_rgb, masks)
        rows["final (gpu)"] = score(fr.stage["final"], t_rgb, masks)
        if t_box is not None:  # the same regions (the pixel-centre truth's)
            rows["box truth"] = {
                stage: score(image, t_box, masks)
                for stage, image in (("noisy", fr.stage["T_noisy"]),
                                     ("temporal", fr.stage["T_temporal"]),
                                     ("final", fr.stage["final"]),
                                     ("pixel-centre truth", t_rgb))}
        if chain:
            rows["numpy vs gpu final (relMSE)"] = rel_mse(chain[-1][cov],
                                                          fr.stage["final"][cov])
        seq = [rows["temporal"]["all"]] + [rows[f"step {i}"]["all"] for i in range(len(chain))]
        rows["criteria"] = {
            "final / noisy": rows["final (gpu)"]["all"] / rows["noisy"]["all"],
            "max step ratio": max((b / a for a, b in zip(seq, seq[1:], strict=False)),
                                  default=1.0)}
        out[f"{encoding}/{projection}"] = rows
        print(name, frames, encoding, json.dumps(
            {k: (v["all"] if isinstance(v, dict) and "all" in v else v)
             for k, v in rows.items()}, default=float), flush=True)
        if t_box is not None:
            print("  against the box-filtered truth:", json.dumps(
                {k: v["all"] for k, v in rows["box truth"].items()}, default=float))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    parser.add_argument("--only", choices=("animated", "sponza"))
    parser.add_argument("--encodings", default=",".join(ENCODINGS))
    parser.add_argument("--box-truth", action="store_true",
                        help="also score against a box-filtered (pixel-area) truth")
    args = parser.parse_args()
    changes = setting_changes(args.set)
    ctx = create_context("auto")
    result: dict = {"size": args.size, "changes": changes}
    runs = [("animated", 16, True), ("sponza", 16, False), ("sponza", 64, False)]
    for name, frames, moving in runs:
        if args.only and name != args.only:
            continue
        result[f"{name}/{frames}"] = measure(ctx, name, frames, moving, args.size, changes,
                                                 args.box_truth,
                                                 tuple(args.encodings.split(",")))
    if "sponza/16" in result and "sponza/64" in result:
        result["sponza 64 / 16 final"] = {
            c: result["sponza/64"][c]["final (gpu)"]["all"]
            / result["sponza/16"][c]["final (gpu)"]["all"] for c in result["sponza/16"]}
        print("sponza 64/16", json.dumps(result["sponza 64 / 16 final"]))
    if args.out:
        args.out.write_text(json.dumps(result, indent=1, default=float))


if __name__ == "__main__":
    main()
