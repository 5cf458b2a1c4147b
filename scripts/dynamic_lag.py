"""Lag, ghosting and flicker of the temporal filter on assets/scenes/dynamic.toml, svgf vs
asvgf (issue 12, items 2 and 6), and the temporal part's GPU time (docs/denoiser.md,
section "A-SVGF and the dynamic scene").

    PYTHONPATH=. .venv/bin/python scripts/dynamic_lag.py [--size 64]
        [--truth-frames 32] [--truth-spp 8] [--encodings t,rgb,sh]
        [--feedback atrous,temporal] [--gradient-scale X] [--out out/dynamic_lag]

(--gradient-scale overrides app/shared.py GRADIENT_SCALE, the lambda of alpha = clamp(lambda
|delta| / max luma, 1/64, 1), for this run: the experiment that chose it.)

Truth: per frame i (time i / fps) an rgb fp32 --accumulate at pixel centres (jitter off,
as the tests), truth-frames x truth-spp samples, cached in --out. Each configuration
renders frames 0..47 (48 frames, the scene's) with the default SVGF otherwise, and every
frame's irradiance (the resolve's, on the shading normal) is scored against that frame's
truth: relMSE (app/metrics.py rel_mse) over covered pixels.

- steady: the mean relMSE over frames 16..23 (the light and box moving, before the switch);
  steady after: frames 40..47 (the level the filter settles to with the light off).
- lag: frames after the switch-off (frame 24, t = 0.8 s) until relMSE <= 1.2 x steady
  (0: already at the switch frame; None if never within the sequence); lag after: the same
  against 1.2 x steady after.
- ghost: relMSE over the pixels the box covered 2 frames earlier and does not cover now
  (mesh id), pooled over frames 4..47, with the mean ratio result/truth of their luma there;
  and "changed": relMSE over the pixels whose truth luma changed by more than 25% over
  those 2 frames (the box's footprint, its shadows, the sweeping pillar shadow; not on the
  box itself), which is where ghosts of anything that moved sit.
- flicker: the bench's definition (app/bench/run.py _flicker) on the irradiance of frames
  32..47: mean frame-to-frame change minus the truth's, relative to the truth's mean.
- GPU ms (--timing R, run alone): R times the 48 frames of svgf and asvgf (t, default
  feedback), the two renderers' frames interleaved (same load), per frame the sum of the
  temporal part's GL timer queries; median and quartiles over all frames but each run's
  first.
- GPU ms in each configuration's row: GL timer queries (renderer.timers), median per pass
  over the 48 frames (noisy on shared cores: use --timing for the comparison); the temporal
  part is temporal + variance (svgf) and gradient + temporal + variance (asvgf);
  the lighting pass is listed too, since asvgf re-shades one pixel in 9 there.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from app import shared
from app.gl.context import create_context
from app.gl.shaders import SHARED_DEFINES
from app.metrics import rel_mse
from app.paths import shipped_scene
from app.renderer import Renderer
from app.scene import load_scene
from app.tmath import LUMA
from scripts.svgf_after import setting_changes

FRAMES = 48
SWITCH = 24  # the quad light's radiance steps to 0 at t = 0.8 s
STEADY = range(16, 24)
STEADY_AFTER = range(40, 48)
FLICKER = range(32, 48)
BOX_ID = 2  # meshes[2] in dynamic.toml


def truths(ctx, scene, size: int, frames: int, spp: int, out: Path) -> np.ndarray:
    """(FRAMES, H, W, 3) truth irradiance, cached."""
    path = out / f"truth_{size}_{frames}x{spp}.npy"
    if path.exists():
        return np.load(path)
    settings = dataclasses.replace(scene.settings, width=size, height=size, spp=spp,
                                   encoding="rgb", precision="fp32", seed=101)
    result = []
    for i in range(FRAMES):
        r = Renderer(ctx, scene, settings, accumulate=True, jitter=False)
        try:
            r.run(frames, time=i / scene.settings.fps)
            result.append(r.irradiance())
        finally:
            r.release()
    out.mkdir(parents=True, exist_ok=True)
    np.save(path, np.stack(result))
    return np.stack(result)


def run(ctx, scene, size: int, temporal: str, encoding: str, feedback: str) -> dict:
    settings = dataclasses.replace(scene.settings, width=size, height=size,
                                   temporal=temporal, encoding=encoding, feedback=feedback)
    r = Renderer(ctx, scene, settings, jitter=False)
    irradiance, mesh = [], []
    try:
        for i in range(FRAMES):
            r.render(i / scene.settings.fps)
            irradiance.append(r.irradiance())
            mesh.append(r.read("position")[..., 3] - 1.0)
        timers = r.timers.median_ms()
    finally:
        r.release()
    return {"irradiance": np.stack(irradiance), "mesh": np.stack(mesh), "timers": timers}


def luma(rgb: np.ndarray) -> np.ndarray:
    return rgb @ np.asarray(LUMA, np.float32)


def score(result: dict, truth: np.ndarray) -> dict:
    x, mesh = result["irradiance"], result["mesh"]
    covered = mesh >= 0
    err = [rel_mse(x[i][covered[i]], truth[i][covered[i]]) for i in range(FRAMES)]
    steady = float(np.mean([err[i] for i in STEADY]))
    lag = next((k for k in range(FRAMES - SWITCH) if err[SWITCH + k] <= 1.2 * steady), None)
    steady_after = float(np.mean([err[i] for i in STEADY_AFTER]))
    lag_after = next((k for k in range(FRAMES - SWITCH)
                      if err[SWITCH + k] <= 1.2 * steady_after), None)
    left_x, left_t, changed_x, changed_t = [], [], [], []
    for i in range(4, FRAMES):
        left = (mesh[i - 2] == BOX_ID) & (mesh[i] != BOX_ID) & covered[i]
        left_x.append(x[i][left])
        left_t.append(truth[i][left])
        lt_now, lt_before = luma(truth[i]), luma(truth[i - 2])
        changed = (np.abs(lt_now - lt_before) > 0.25 * np.maximum(lt_before, 1e-3)) \
            & covered[i] & (mesh[i] != BOX_ID)
        changed_x.append(x[i][changed])
        changed_t.append(truth[i][changed])
    lx, lt = np.concatenate(left_x), np.concatenate(left_t)
    cx, ct = np.concatenate(changed_x), np.concatenate(changed_t)

    def change(seq):
        return float(np.mean([np.abs(b - a).mean() for a, b in zip(seq[:-1], seq[1:],
                                                                     strict=True)]))
    fx, ft = [x[i] for i in FLICKER], [truth[i] for i in FLICKER]
    t = result["timers"]
    temporal_part = t.get("gradient", 0.0) + t["temporal"] + t["variance"]
    return {"relmse": err, "steady": steady, "lag": lag, "steady_after": steady_after,
            "lag_after": lag_after,
            "after_switch": err[SWITCH:SWITCH + 6],
            "ghost_relmse": rel_mse(lx, lt), "ghost_ratio": float(luma(lx).sum() / luma(lt).sum()),
            "ghost_pixels": int(len(lx)),
            "changed_relmse": rel_mse(cx, ct), "changed_pixels": int(len(cx)),
            "flicker": (change(fx) - change(ft)) / float(np.mean(ft)),
            "gpu_ms": {k: round(v, 3) for k, v in t.items()},
            "temporal_part_ms": round(temporal_part, 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--truth-frames", type=int, default=32)
    parser.add_argument("--truth-spp", type=int, default=8)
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
    scene = load_scene(shipped_scene("dynamic"))
    truth_scene = scene
    scene = dataclasses.replace(scene, settings=dataclasses.replace(scene.settings, **changes))
    if args.timing:
        timing(ctx, scene, args.size, args.timing)
        return
    truth = truths(ctx, truth_scene, args.size, args.truth_frames, args.truth_spp, args.out)
    results = {}
    for feedback in args.feedback.split(","):
        for encoding in args.encodings.split(","):
            for temporal in ("svgf", "asvgf"):
                key = f"{encoding}/{temporal}/feedback {feedback}"
                s = results[key] = score(run(ctx, scene, args.size, temporal, encoding,
                                             feedback), truth)
                report(key, s)
    args.out.mkdir(parents=True, exist_ok=True)
    name = (f"results_{args.size}_{args.encodings}_{args.feedback}_{shared.GRADIENT_SCALE:g}"
            + "".join(f"_{k}={v}" for k, v in changes.items()) + ".json")
    name = name.replace(",", "+")
    (args.out / name).write_text(json.dumps(results, indent=1))


def timing(ctx, scene, size: int, repeats: int) -> None:
    """Both configurations alive at once, their frames interleaved (svgf frame i, asvgf
    frame i, ...), so that both see the same load on shared cores."""
    parts = {"svgf": ("temporal", "variance"), "asvgf": ("gradient", "temporal", "variance")}
    per_frame: dict[str, dict[str, list[float]]] = {t: {} for t in parts}
    for _ in range(repeats):
        renderers = {t: Renderer(ctx, scene, dataclasses.replace(
            scene.settings, width=size, height=size, temporal=t), jitter=False) for t in parts}
        try:
            for i in range(FRAMES):
                for r in renderers.values():
                    r.render(i / scene.settings.fps)
            for temporal, names in parts.items():
                for frame in list(renderers[temporal].timers.frames)[1:]:  # a deque
                    for name in (*names, "lighting"):
                        per_frame[temporal].setdefault(name, []).append(frame[name])
                    per_frame[temporal].setdefault("part", []).append(
                        sum(frame[n] for n in names))
        finally:
            for r in renderers.values():
                r.release()
    for temporal, values in per_frame.items():
        print(temporal, "  ".join(
            f"{name} {np.median(v):.3f} [{np.percentile(v, 25):.3f}, {np.percentile(v, 75):.3f}]"
            for name, v in values.items()), "ms (median [quartiles])")


def report(key: str, s: dict) -> None:
    print(f"{key}: steady {s['steady']:.4f} lag {s['lag']} | steady after "
          f"{s['steady_after']:.4f} lag after {s['lag_after']} | "
          f"after switch {' '.join(f'{e:.3f}' for e in s['after_switch'])} | ghost "
          f"{s['ghost_relmse']:.4f} (ratio {s['ghost_ratio']:.2f}, "
          f"{s['ghost_pixels']} px) changed {s['changed_relmse']:.4f} "
          f"({s['changed_pixels']} px) | flicker {s['flicker']:.4f} | temporal part "
          f"{s['temporal_part_ms']:.2f} ms, lighting {s['gpu_ms']['lighting']:.2f} ms",
          flush=True)


if __name__ == "__main__":
    main()
