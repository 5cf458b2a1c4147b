"""Where SVGF's error comes from: per-stage error against a converged truth (issue 12, step 1).

Measures, on the animated scene (camera orbiting, scored at frame 15, time 15/fps = 0.5 s)
and on Sponza (static), at --size (default 128x128):

- truth: `--accumulate --encoding rgb --precision fp32` at the test's time, two independent
  halves (seeds 101 and 202) of --truth-frames frames x --truth-spp samples each; their
  mean is the truth and relMSE(half_a, half_b) / 4 estimates the truth's own noise floor.
  Also a t-encoding fp32 accumulation (one half), projected with each projection: the
  converged bias of each configuration against the rgb truth.
- the test: 16 frames of the default SVGF (and 64 static frames on Sponza), for t/document,
  t/hemisphere and rgb. Stages: noisy (T_noisy), temporal (T_temporal of the default run,
  whose history is fed back from a-trous step 0), "temporal, fed back" (atrous_iterations = 0,
  where the history is the temporal output itself), and the output after a-trous step
  0..4 (atrous_iterations = 1..5 as separate runs: same seed, so the same history and
  temporal result; checked). Every stage is projected to irradiance on the GPU
  (Renderer.project_signal) and scored with app/metrics.py rel_mse over covered pixels, by
  region: shadow (truth luma < 0.3 x median), lit (the rest), disoccluded (history < 4).
- maps (PNG, docs/denoiser/): per-stage error, variance, history length and the a-trous
  luminance edge-stopping weight, recomputed in numpy from the step's input, the variance
  and shaders/atrous/atrous_step.comp's formula (checked against the GPU's output).
- suspects (a)-(f) of issue 12, each by a controlled run or a numpy re-filtering of the
  same frame that changes one factor.

    PYTHONPATH=. .venv/bin/python scripts/denoiser_stages.py
    ... scripts/denoiser_stages.py --extra     # follow-ups: docs/denoiser/extra.json
    ... scripts/denoiser_stages.py --firefly   # firefly-clamp replay: firefly.json
    ... scripts/denoiser_stages.py --tables    # stages.json as markdown (docs/denoiser.md)

Truths are cached in out/denoiser_stages/ (delete to re-render). The main command writes
docs/denoiser/stages.json and the PNG maps; docs/denoiser.md quotes the numbers. About
8 minutes on 2 shared cores (llvmpipe) with the truths cached, ~5 more to render them;
--extra and --firefly about a minute each. Fixed seeds: reruns give identical numbers.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from app import packing, tmath
from app.gl.context import create_context
from app.metrics import rel_mse
from app.renderer import Renderer
from app.scene import load_scene
from app.settings import RenderSettings

CONFIGS = (("t", "document"), ("t", "hemisphere"), ("rgb", "document"))
B3 = np.array([1 / 16, 1 / 4, 3 / 8, 1 / 4, 1 / 16])
OUT_CACHE = Path("out/denoiser_stages")
DOCS = Path("docs/denoiser")


# ---------------------------------------------------------------------------------------
# Rendering


class Frame:
    """One renderer's last frame: projected stages, guides and raw signals."""

    def __init__(self, r: Renderer, stages: tuple[str, ...]):
        self.settings = r.settings
        self.exposure = r.exposure
        self.stage = {name: r.project_signal(name) for name in stages if r.pool is not None
                      and f"{name}.v_I" in r.pool}
        self.source = r.t_source
        if r.t_source is not None:
            self.stage["final"] = r.project_signal(r.t_source)
        g = {name: r.read(name) for name in ("position", "normal_geometric", "normal_shading",
                                              "edges", "depth_derivative",
                                              "motion")}
        self.gbuffer = g
        self.covered = g["position"][..., 3] > 0
        self.raw = {}
        for name in ("variance", "history_length", "moments"):
            if name in r.pool:
                self.raw[name] = r.read(name)
        for sig in ("T_temporal", "T_noisy", "T_feedback"):
            if f"{sig}.v_I" in r.pool:
                cocg = (r.read(f"{sig}.CoCg") if f"{sig}.CoCg" in r.pool
                        else np.zeros(r.read(f"{sig}.v_I").shape[:2] + (2,), np.float32))
                self.raw[sig] = tmath.T(r.read(f"{sig}.v_I"), cocg)


def render(ctx, scene, frames: int, time: float | None = None, accumulate: bool = False,
           stages=("T_noisy", "T_temporal"), **changes) -> Frame:
    # Pixel centres always: the denoised frames sample them, so their truth must too (rgb's
    # --accumulate would box-filter by default).
    r = Renderer(ctx, scene, dataclasses.replace(scene.settings, **changes),
                 accumulate=accumulate, jitter=False)
    try:
        r.run(frames, time=time)
        return Frame(r, stages)
    finally:
        r.release()


def truth(ctx, name: str, scene, time: float, size: int, frames: int, spp: int) -> dict:
    """The rgb fp32 accumulation (two halves) and a t fp32 accumulation, cached."""
    path = OUT_CACHE / f"truth_{name}_{size}_{frames}x{spp}.npz"
    if path.exists():
        return dict(np.load(path))
    common = dict(width=size, height=size, spp=spp, precision="fp32")
    halves = [render(ctx, scene, frames, time, True, ("T_mean",), encoding="rgb", seed=seed,
                     **common) for seed in (101, 202)]
    data = {"half_a": halves[0].stage["final"], "half_b": halves[1].stage["final"],
            "covered": halves[0].covered}
    # t's converged irradiance with each projection (the projection's own bias), half as long
    for projection in ("document", "hemisphere"):
        rr = Renderer(ctx, scene, dataclasses.replace(scene.settings, encoding="t",
                                                      projection=projection, seed=303,
                                                      **common), accumulate=True,
                         jitter=False)
        rr.run(frames // 2, time=time)
        data[f"t_{projection}"] = rr.project_signal(rr.t_source)
        rr.release()
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **data)
    return data


# ---------------------------------------------------------------------------------------
# Metrics


def luma(rgb: np.ndarray) -> np.ndarray:
    return rgb @ tmath.LUMA


def regions(truth_rgb: np.ndarray, covered: np.ndarray,
            history: np.ndarray | None = None) -> dict[str, np.ndarray]:
    y = luma(truth_rgb)
    median = np.median(y[covered])
    shadow = covered & (y < 0.3 * median)
    out = {"all": covered, "shadow": shadow, "lit": covered & ~shadow}
    if history is not None:
        out["disoccluded"] = covered & (history < 4)
    return out


def score(x: np.ndarray, ref: np.ndarray, masks: dict[str, np.ndarray]) -> dict:
    out = {}
    for name, m in masks.items():
        if m.sum() == 0:
            out[name] = None
            continue
        out[name] = rel_mse(x[m], ref[m])
    m = masks["shadow"]
    out["shadow_ratio"] = float(luma(x[m]).mean() / luma(ref[m]).mean()) if m.any() else None
    return out


def relerr_map(x: np.ndarray, ref: np.ndarray, covered: np.ndarray) -> np.ndarray:
    e = np.mean((x - ref) ** 2 / (ref ** 2 + 1e-2), axis=-1)
    return np.where(covered, e, np.nan)


# ---------------------------------------------------------------------------------------
# A-trous in numpy (vectorised mirror of shaders/atrous/atrous_step.comp)


def _shift(a: np.ndarray, ox: int, oy: int) -> tuple[np.ndarray, np.ndarray]:
    """a[y + oy, x + ox] and whether that pixel is inside the image."""
    h, w = a.shape[:2]
    out = np.zeros_like(a)
    inside = np.zeros((h, w), bool)
    ys, yd = slice(max(oy, 0), h + min(oy, 0)), slice(max(-oy, 0), h + min(-oy, 0))
    xs, xd = slice(max(ox, 0), w + min(ox, 0)), slice(max(-ox, 0), w + min(-ox, 0))
    out[yd, xd] = a[ys, xs]
    inside[yd, xd] = True
    return out, inside


def blur3(v: np.ndarray) -> np.ndarray:
    k = np.array([1 / 8, 1 / 4, 1 / 8])
    s, ws = np.zeros_like(v), np.zeros_like(v)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            q, inside = _shift(v, dx, dy)
            s += k[dx + 1] * k[dy + 1] * q * inside
            ws += k[dx + 1] * k[dy + 1] * inside
    return s / ws


def signal_luma(sig: tmath.T, ng: np.ndarray, s: RenderSettings) -> np.ndarray:
    return luma(tmath.signal_irradiance(sig, ng, ng, s.encoding, s.projection, s.chroma,
                                        sh_irradiance=s.sh_irradiance))


def atrous_step(sig: tmath.T, variance: np.ndarray, g: dict, step: int, s,
                lit_taps: np.ndarray | None = None):
    """One step; returns (signal, variance, diagnostics): the kernel-normalised mean
    luminance weight of the 24 taps, and (lit_taps given) the share of the filter weight
    that comes from taps in lit_taps."""
    ng = g["normal_geometric"][..., :3]
    mesh = g["position"][..., 3]
    depth, ddepth = packing.edge_depths(g["edges"]), g["depth_derivative"][..., 0]
    lp = signal_luma(sig, ng, s)
    phi_l = s.sigma_l * np.sqrt(np.maximum(blur3(variance), 0.0) + 1e-10)
    phi_z = np.maximum(ddepth, 1e-8) * s.sigma_z * step
    v_sum = np.zeros_like(sig.v_I, dtype=np.float64)
    c_sum = np.zeros_like(sig.CoCg, dtype=np.float64)
    w_sum = np.zeros(mesh.shape)
    var_sum = np.zeros(mesh.shape)
    wl_sum, k_sum, lit_w = np.zeros(mesh.shape), np.zeros(mesh.shape), np.zeros(mesh.shape)
    for dy in range(-2, 3):
        for dx in range(-2, 3):
            ox, oy = dx * step, dy * step
            mq, inside = _shift(mesh, ox, oy)
            ok = inside & (mq > 0)
            k = B3[dx + 2] * B3[dy + 2] * ok
            vq, _ = _shift(sig.v_I, ox, oy)
            cq, _ = _shift(sig.CoCg, ox, oy)
            varq, _ = _shift(variance, ox, oy)
            if dx or dy:
                ngq, _ = _shift(ng, ox, oy)
                dq, _ = _shift(depth, ox, oy)
                wn = np.clip(np.sum(ng * ngq, -1), 0, 1) ** s.sigma_n
                pz = phi_z * np.hypot(dx, dy)
                wz = np.where(pz > 0, np.abs(depth - dq) / np.where(pz > 0, pz, 1), 0.0)
                lq = signal_luma(tmath.T(vq, cq), ngq, s)
                wl = np.exp(-np.abs(lp - lq) / phi_l)
                w = k * np.exp(-np.abs(lp - lq) / phi_l - np.maximum(wz, 0)) * wn
                wl_sum += k * wl
                k_sum += k
            else:
                w = k
            v_sum += w[..., None] * vq
            c_sum += w[..., None] * cq
            w_sum += w
            var_sum += w * w * varq
            if lit_taps is not None:
                lq_mask, _ = _shift(lit_taps.astype(float), ox, oy)
                lit_w += w * lq_mask
    covered = mesh > 0
    safe = np.where(w_sum > 0, w_sum, 1)
    v = np.where(covered[..., None], v_sum / safe[..., None], sig.v_I)
    c = np.where(covered[..., None], c_sum / safe[..., None], sig.CoCg)
    var = np.where(covered, var_sum / safe ** 2, variance)
    diag = {"luma_weight": np.where(k_sum > 0, wl_sum / np.where(k_sum > 0, k_sum, 1), 1.0),
            "lit_share": lit_w / safe}
    return tmath.T(v.astype(np.float32), c.astype(np.float32)), var.astype(np.float32), diag


def atrous_chain(frame: Frame, iterations: int, s, variance=None, lit_taps=None,
                 steps=None):
    """The numpy chain from T_temporal; returns per-step projected irradiance (physical)
    and diagnostics. steps: the spacing of each step (default 2^i)."""
    sig = frame.raw["T_temporal"]
    var = frame.raw["variance"][..., 0] if variance is None else variance
    g = frame.gbuffer
    out, diags = [], []
    for i in range(iterations):
        step = (1 << i) if steps is None else steps[i]
        sig, var, d = atrous_step(sig, var, g, step, s, lit_taps)
        irr = tmath.signal_irradiance(sig, g["normal_shading"][..., :3],
                                      g["normal_geometric"][..., :3], s.encoding,
                                      s.projection, s.chroma,
                                      sh_irradiance=s.sh_irradiance) / frame.exposure
        out.append(irr.astype(np.float32))
        diags.append(d)
    return out, diags


def resampling_prediction(frame: Frame, truth_rgb: np.ndarray, alpha: float,
                          frames: int) -> np.ndarray:
    """What temporal accumulation alone would make of the converged truth if the only error
    were the bilinear resampling of the history: each reprojection convolves the history
    with a 3-tap kernel per axis whose variance f(1-f) is that of the bilinear tent at the
    motion's sub-pixel fraction f (the frame's mean), taps limited to the same mesh; frame
    j of `frames` carries its blend weight with alpha = max(1/n, alpha)."""
    mesh = frame.gbuffer["position"][..., 3]
    motion = frame.gbuffer["motion"][..., :2]
    cov = mesh > 0
    f = motion - np.floor(motion)
    var = (f * (1 - f))[cov].mean(axis=0)  # per axis
    weights = [1.0]  # blend weights of frames, newest last
    for n in range(2, frames + 1):
        a = max(1.0 / n, alpha)
        weights = [w * (1 - a) for w in weights] + [a]
    img = np.where(cov[..., None], truth_rgb, 0.0)
    out = weights[-1] * img
    for age in range(1, frames):
        for axis, v in ((1, var[0]), (0, var[1])):
            side = v / 2
            acc, wsum = (1 - v) * img, np.full(mesh.shape, 1 - v)
            for o in (-1, 1):
                ox, oy = (o, 0) if axis == 1 else (0, o)
                q, inside = _shift(img, ox, oy)
                mq, _ = _shift(mesh, ox, oy)
                ok = inside & (mq == mesh)
                acc += side * ok[..., None] * q
                wsum += side * ok
            img = acc / wsum[..., None]
        out += weights[-1 - age] * img
    return out.astype(np.float32)


# ---------------------------------------------------------------------------------------
# Maps


def save_map(path: Path, images: list[np.ndarray], titles: list[str], cmap="magma",
             vmin=None, vmax=None, log=False, suptitle=""):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm, Normalize
    n = len(images)
    fig, axes = plt.subplots(1, n, figsize=(2.1 * n, 2.5), squeeze=False)
    norm = LogNorm(vmin, vmax) if log else Normalize(vmin, vmax)
    for ax, img, title in zip(axes[0], images, titles, strict=True):
        im = ax.imshow(img, cmap=cmap, norm=norm, interpolation="nearest")
        ax.set_title(title, fontsize=8)
        ax.axis("off")
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8, pad=0.01)
    if suptitle:
        fig.suptitle(suptitle, fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    shrink_png(path)


def shrink_png(path: Path) -> None:
    """A 256-colour palette keeps the committed maps small."""
    from PIL import Image
    with Image.open(path) as img:
        small = img.convert("RGB").quantize(256)
    small.save(path, optimize=True)


# ---------------------------------------------------------------------------------------


def stage_table(ctx, scene, truth_rgb, frames: int, time, size: int, encoding: str,
                projection: str, **changes) -> tuple[dict, dict]:
    """Per-stage scores (and the Frame objects) for one configuration."""
    common = dict(width=size, height=size, encoding=encoding, projection=projection, **changes)
    runs = {k: render(ctx, scene, frames, time, atrous_iterations=k, **common)
            for k in range(0, 6)}
    base = runs[5]
    masks = regions(truth_rgb, base.covered, base.raw["history_length"][..., 0])
    rows = {"noisy": score(base.stage["T_noisy"], truth_rgb, masks),
            "temporal": score(base.stage["T_temporal"], truth_rgb, masks),
            "temporal (fed back, 0 steps)": score(runs[0].stage["final"], truth_rgb, masks)}
    for k in range(1, 6):
        rows[f"a-trous step {k - 1}"] = score(runs[k].stage["final"], truth_rgb, masks)
    same = all(np.array_equal(runs[k].stage["T_temporal"], base.stage["T_temporal"])
               for k in range(1, 5))
    return {"rows": rows, "temporal_identical_k1_to_5": same,
            "pixels": {k: int(m.sum()) for k, m in masks.items()}}, runs


def _cell(v) -> str:
    return "-" if v is None else f"{v:.3g}" if isinstance(v, float) else str(v)


def tables(path: Path) -> str:
    """The markdown tables of docs/denoiser.md, from stages.json."""
    r = json.loads(path.read_text())
    cols = ("all", "shadow", "lit", "disoccluded", "shadow_ratio")
    head = "| stage | " + " | ".join(cols) + " |\n|---|" + "---|" * len(cols)
    out = []
    for key, value in r.items():
        if isinstance(value, dict) and "rows" in value:
            out += [f"\n**{key}** (pixels: {value['pixels']})\n", head]
            out += [f"| {stage} | " + " | ".join(_cell(row.get(c)) for c in cols) + " |"
                    for stage, row in value["rows"].items()]
    for scene, rows in r.get("suspects", {}).items():
        out += [f"\n**suspects, {scene}** (t/hemisphere, 16 frames unless said)\n",
                "| experiment | " + " | ".join(cols) + " |\n|---|" + "---|" * len(cols)]
        for name, row in rows.items():
            if isinstance(row, dict):
                out.append(f"| {name} | " + " | ".join(_cell(row.get(c)) for c in cols) + " |")
            else:
                out.append(f"| {name} | {_cell(row)} |" + " |" * (len(cols) - 1))
    return "\n".join(out)


def extra(ctx, size: int, truth_frames: int, truth_spp: int) -> dict:
    """Follow-ups (--extra, after the main run has cached the truths): the a-trous alone on
    a static camera with temporal feedback, the variance of the mean instead of the
    per-sample variance, an oracle variance (the actual squared error), the static run's
    variance on the moving frame, zero variance in Sponza's shadow, and Sponza's alpha
    floor with temporal feedback."""
    out: dict = {}
    for name in ("animated", "sponza"):
        scene = load_scene(f"assets/scenes/{name}.toml")
        time = 15 / scene.settings.fps
        tr = truth(ctx, name, scene, time, size, truth_frames, truth_spp)
        t_rgb = 0.5 * (tr["half_a"] + tr["half_b"])
        masks = regions(t_rgb, tr["covered"])
        d: dict = {}
        frames_by_label = {}
        for label, frames, at, fb in (("moving, feedback atrous", 16, None, "atrous"),
                                      ("moving, feedback temporal", 16, None, "temporal"),
                                      ("static, feedback temporal", 16, time, "temporal")):
            if name == "sponza" and label.startswith("moving"):
                if fb == "temporal":
                    continue  # Sponza does not move: the same as the static run
                at = time
            fr = render(ctx, scene, frames, at, width=size, height=size,
                        projection="hemisphere", feedback=fb)
            s = fr.settings
            var = fr.raw["variance"][..., 0]
            hist = fr.raw["history_length"][..., 0]
            d[f"{label}: temporal"] = score(fr.stage["T_temporal"], t_rgb, masks)
            chain, _ = atrous_chain(fr, 5, s)
            for i in (0, 2, 4):
                d[f"{label}: step {i} (numpy)"] = score(chain[i], t_rgb, masks)
            # variance of the mean of an exponential blend: alpha/(2 - alpha) of the
            # per-sample variance in steady state; 1/n while n < 1/alpha
            a = np.maximum(1.0 / np.maximum(hist, 1.0), s.alpha)
            d[f"{label}: step 4, variance of the mean (x a/(2-a)) (numpy)"] = score(
                atrous_chain(fr, 5, s, variance=var * a / (2 - a))[0][4], t_rgb, masks)
            # oracle: the variance is the actual squared error of the temporal result
            temporal_err = (luma(fr.stage["T_temporal"]) - luma(t_rgb)) ** 2 * fr.exposure ** 2
            d[f"{label}: step 4, variance = actual squared error of T_temporal (numpy)"] = \
                score(atrous_chain(fr, 5, s, variance=blur3(temporal_err))[0][4], t_rgb, masks)
            frames_by_label[label] = (fr, var * a / (2 - a))
            lum_t = luma(fr.stage["T_temporal"]) * fr.exposure
            rel_sd = np.sqrt(var) / np.maximum(lum_t, 1e-6)
            for reg in ("shadow", "lit"):
                d[f"{label}: median sqrt(variance)/luma, {reg}"] = float(np.median(
                    rel_sd[masks[reg]]))
            sh = masks["shadow"]
            d[f"{label}: shadow pixels with variance 0"] = float((var[sh] <= 0).mean())
            d[f"{label}: lit pixels with variance 0"] = float((var[masks['lit']] <= 0).mean())
        if name == "animated":
            # where in the shadow the temporal stage's error sits: within 2 px of a lit
            # pixel (the edge band, what bilinear bleed reaches) or deeper inside
            lit_near = box(masks["lit"].astype(np.float32), 2) > 0
            band = masks["shadow"] & lit_near
            inner = masks["shadow"] & ~lit_near
            d["shadow pixels within 2 px of a lit pixel (fraction)"] = float(
                band.sum() / masks["shadow"].sum())
            for label, (fr, _) in frames_by_label.items():
                e = relerr_map(fr.stage["T_temporal"], t_rgb, tr["covered"])
                d[f"{label}: temporal, share of the shadow's error in that band"] = float(
                    np.nansum(e[band]) / np.nansum(e[masks["shadow"]]))
                d[f"{label}: temporal relMSE, band / inner shadow"] = [
                    float(np.nanmean(e[band])), float(np.nanmean(e[inner]))]
            # the moving run filtered with the static run's variance (same camera at this
            # time, no reprojected moments): is the reprojected variance the culprit?
            moving, _ = frames_by_label["moving, feedback temporal"]
            _, static_var = frames_by_label["static, feedback temporal"]
            d["moving, feedback temporal: step 4, the static run's variance of the mean"] = \
                score(atrous_chain(moving, 5, moving.settings, variance=static_var)[0][4],
                      t_rgb, masks)
        if name == "sponza":
            # (e) the alpha floor with the history taken from the temporal output, so a
            # longer history is not re-filtered by step 0 every frame
            for frames in (16, 64):
                for a in (0.2, 0.05):
                    fr = render(ctx, scene, frames, time, width=size, height=size,
                                projection="hemisphere", feedback="temporal", alpha=a,
                                alpha_moments=a)
                    hist = fr.raw["history_length"][..., 0]
                    af = np.maximum(1.0 / np.maximum(hist, 1.0), a)
                    label = f"(e) {frames} static, feedback temporal, alpha = {a}"
                    d[f"{label}: temporal"] = score(fr.stage["T_temporal"], t_rgb, masks)
                    d[f"{label}: final"] = score(fr.stage["final"], t_rgb, masks)
                    d[f"{label}: step 4, variance of the mean (numpy)"] = score(atrous_chain(
                        fr, 5, fr.settings, variance=fr.raw["variance"][..., 0] * af
                        / (2 - af))[0][4], t_rgb, masks)
        out[name] = d
        print(name, json.dumps(d, default=float))
    return out


def box(a: np.ndarray, radius: int) -> np.ndarray:
    s, n = np.zeros_like(a), np.zeros_like(a)
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            q, inside = _shift(a, dx, dy)
            s += q * inside
            n += inside
    return s / n


def firefly(ctx, size: int, truth_frames: int, truth_spp: int) -> dict:
    """(--firefly) Sponza, static camera, feedback temporal, t/hemisphere: the temporal
    blend and variance replayed in numpy from the GPU's T_noisy frames (checked against the
    GPU's T_temporal), with and without a firefly clamp on each input sample (its T scaled
    so that its luma is at most c x the 5x5 mean luma of the same frame), then the numpy
    a-trous with the per-sample variance and with the variance of the mean."""
    scene = load_scene("assets/scenes/sponza.toml")
    time = 15 / scene.settings.fps
    tr = truth(ctx, "sponza", scene, time, size, truth_frames, truth_spp)
    t_rgb = 0.5 * (tr["half_a"] + tr["half_b"])
    masks = regions(t_rgb, tr["covered"])
    settings = dataclasses.replace(scene.settings, width=size, height=size,
                                   projection="hemisphere", feedback="temporal")
    r = Renderer(ctx, scene, settings)
    noisy: list[tmath.T] = []
    keep: dict[int, Frame] = {}

    def grab(index: int) -> None:
        cocg = r.read("T_noisy.CoCg") if "T_noisy.CoCg" in r.pool else None
        noisy.append(tmath.T(r.read("T_noisy.v_I"), cocg))
        if index + 1 in (16, 64):
            keep[index + 1] = Frame(r, ("T_temporal",))

    r.run(64, time=time, on_frame=grab)
    r.release()
    ng = keep[16].gbuffer["normal_geometric"][..., :3]
    out: dict = {}
    for c in (None, 8.0, 4.0):
        hist_v = hist_c = None
        m1 = m2 = None
        for n, sample in enumerate(noisy, start=1):
            lum = signal_luma(sample, ng, settings)
            if c is not None:
                cap = c * box(lum, 2)
                scale = np.where(lum > cap, cap / np.maximum(lum, 1e-12), 1.0)
                sample = tmath.T(sample.v_I * scale[..., None], sample.CoCg * scale[..., None])
                lum = lum * scale
            a = max(1.0 / n, settings.alpha)
            if hist_v is None:
                hist_v, hist_c, m1, m2 = sample.v_I, sample.CoCg, lum, lum * lum
            else:
                hist_v = (1 - a) * hist_v + a * sample.v_I
                hist_c = (1 - a) * hist_c + a * sample.CoCg
                m1, m2 = (1 - a) * m1 + a * lum, (1 - a) * m2 + a * lum * lum
            if n not in keep:
                continue
            fr = keep[n]
            label = f"{n} frames, clamp {'off' if c is None else f'{c:g} x 5x5 mean'}"
            if c is None:
                out[f"{label}: replay vs GPU T_temporal (relMSE)"] = rel_mse(
                    hist_v[fr.covered], fr.raw["T_temporal"].v_I[fr.covered])
            fake = Frame.__new__(Frame)
            fake.__dict__.update(fr.__dict__)
            fake.raw = {**fr.raw, "T_temporal": tmath.T(hist_v, hist_c)}
            var = np.maximum(m2 - m1 * m1, 0).astype(np.float32)
            if n < 4:
                raise AssertionError("the spatial fallback is not replayed")
            temporal_irr = tmath.signal_irradiance(tmath.T(hist_v, hist_c),
                                                   fr.gbuffer["normal_shading"][..., :3], ng,
                                                   settings.encoding, settings.projection,
                                                   settings.chroma,
                                                   sh_irradiance=settings.sh_irradiance
                                                   ) / fr.exposure
            out[f"{label}: temporal"] = score(temporal_irr, t_rgb, masks)
            out[f"{label}: step 4"] = score(atrous_chain(fake, 5, settings, variance=var)[0][4],
                                            t_rgb, masks)
            out[f"{label}: step 4, variance of the mean"] = score(atrous_chain(
                fake, 5, settings, variance=var * a / (2 - a))[0][4], t_rgb, masks)
    print(json.dumps(out, default=float))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tables", action="store_true",
                        help="only print docs/denoiser/stages.json as markdown tables")
    parser.add_argument("--extra", action="store_true",
                        help="only the follow-up experiments (docs/denoiser/extra.json)")
    parser.add_argument("--firefly", action="store_true",
                        help="only the firefly-clamp replay (docs/denoiser/firefly.json)")
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--truth-frames", type=int, default=128)
    parser.add_argument("--truth-spp", type=int, default=4)
    parser.add_argument("--skip-256", action="store_true", help="skip suspect (b) at 256")
    args = parser.parse_args()
    if args.extra:
        r = extra(create_context("auto"), args.size, args.truth_frames, args.truth_spp)
        (DOCS / "extra.json").write_text(json.dumps(r, indent=1, default=float))
        return
    if args.firefly:
        r = firefly(create_context("auto"), args.size, args.truth_frames, args.truth_spp)
        (DOCS / "firefly.json").write_text(json.dumps(r, indent=1, default=float))
        return
    if args.tables:
        print(tables(DOCS / "stages.json"))
        return
    ctx = create_context("auto")
    result: dict = {"size": args.size, "truth": f"2 x {args.truth_frames} frames x "
                    f"{args.truth_spp} spp, rgb fp32"}
    size = args.size
    scenes = {"animated": load_scene("assets/scenes/animated.toml"),
              "sponza": load_scene("assets/scenes/sponza.toml")}
    truths = {}
    for name, scene in scenes.items():
        time = 15 / scene.settings.fps
        tr = truth(ctx, name, scene, time, size, args.truth_frames, args.truth_spp)
        t_rgb = 0.5 * (tr["half_a"] + tr["half_b"])
        cov = tr["covered"]
        masks = regions(t_rgb, cov)
        truths[name] = (t_rgb, cov, masks)
        result[f"{name}_truth"] = {
            "noise_floor": {k: rel_mse(tr["half_a"][m], tr["half_b"][m]) / 4
                            for k, m in masks.items()},
            "bias_t_document": score(tr["t_document"], t_rgb, masks),
            "bias_t_hemisphere": score(tr["t_hemisphere"], t_rgb, masks),
            "shadow_fraction": float(masks["shadow"].sum() / cov.sum())}
        print(name, "truth", json.dumps(result[f"{name}_truth"], default=float))

    # 1. per-stage tables, all three configurations, 16 frames (Sponza also 64 static)
    keep = {}
    for name, scene in scenes.items():
        t_rgb = truths[name][0]
        for encoding, projection in CONFIGS:
            key = f"{name}/{encoding}/{projection}/16"
            table, runs = stage_table(ctx, scene, t_rgb, 16, None, size, encoding, projection)
            result[key] = table
            keep[key] = runs
            print(key, json.dumps(table, default=float))
        table, runs = stage_table(ctx, scene, t_rgb, 64, 15 / scene.settings.fps, size,
                                  "t", "hemisphere")
        result[f"{name}/t/hemisphere/64 static"] = table
        keep[f"{name}/t/hemisphere/64 static"] = runs
        print(name, "64 static", json.dumps(table, default=float))
    # animated static camera for 16 frames too (suspect d)
    an = scenes["animated"]
    table, _ = stage_table(ctx, an, truths["animated"][0], 16, 0.5, size, "t", "hemisphere")
    result["animated/t/hemisphere/16 static camera"] = table
    print("animated static 16", json.dumps(table, default=float))

    # 2. maps + numpy a-trous check, animated t/hemisphere 16 frames
    for name in scenes:
        key = f"{name}/t/hemisphere/16"
        runs = keep[key]
        base = runs[5]
        t_rgb, cov, masks = truths[name]
        s = base.settings
        lit = masks["lit"]
        mine, diags = atrous_chain(base, 5, s, lit_taps=lit)
        result[f"{name}/numpy_check"] = {
            f"step {i}": {"relmse_numpy_vs_gpu": rel_mse(mine[i][cov], runs[i + 1].stage[
                "final"][cov]), "numpy_vs_truth": rel_mse(mine[i][cov], t_rgb[cov])}
            for i in range(5)}
        sh = masks["shadow"]
        result[f"{name}/edge_stop"] = {
            f"step {i}": {"luma_weight_shadow": float(d["luma_weight"][sh].mean()),
                          "luma_weight_lit": float(d["luma_weight"][lit].mean()),
                          "lit_share_at_shadow_pixels": float(d["lit_share"][sh].mean())}
            for i, d in enumerate(diags)}
        var = base.raw["variance"][..., 0]
        hist = base.raw["history_length"][..., 0]
        lum_t = luma(base.stage["T_temporal"]) * base.exposure
        rel_sd = np.sqrt(var) / np.maximum(lum_t, 1e-6)
        result[f"{name}/variance"] = {
            reg: {"rel_sd_median": float(np.median(rel_sd[m])) if m.any() else None,
                  "rel_sd_p90": float(np.percentile(rel_sd[m], 90)) if m.any() else None}
            for reg, m in {**masks, "disoccluded": cov & (hist < 4),
                           "history>=4": cov & (hist >= 4)}.items()}
        result[f"{name}/history"] = {"fraction_below_4": float((cov & (hist < 4)).sum()
                                                               / cov.sum()),
                                     "median": float(np.median(hist[cov]))}
        print(name, json.dumps({k: result[f"{name}/{k}"] for k in
                                ("numpy_check", "edge_stop", "variance", "history")},
                               default=float))
        stages = [("noisy", base.stage["T_noisy"]), ("temporal", base.stage["T_temporal"])]
        stages += [(f"step {i}", runs[i + 1].stage["final"]) for i in range(5)]
        save_map(DOCS / f"{name}_error.png",
                 [relerr_map(x, t_rgb, cov) for _, x in stages], [n for n, _ in stages],
                 vmin=1e-4, vmax=10, log=True,
                 suptitle=f"{name} t/hemisphere 16 frames: per-pixel relMSE vs truth")
        tone = lambda x: np.clip(luma(x) / np.percentile(luma(t_rgb[cov]), 99), 0, 1)  # noqa
        save_map(DOCS / f"{name}_images.png",
                 [tone(t_rgb), tone(base.stage["T_noisy"]), tone(base.stage["T_temporal"]),
                  tone(runs[5].stage["final"]), sh.astype(float)],
                 ["truth", "noisy", "temporal", "final (5 steps)", "shadow mask"],
                 cmap="gray", vmin=0, vmax=1, suptitle=f"{name}: irradiance luma")
        save_map(DOCS / f"{name}_variance.png",
                 [np.where(cov, np.clip(rel_sd, 1e-2, 10), np.nan)],
                 ["sqrt(variance)/luma (0 shown as 0.01)"], cmap="viridis", log=True,
                 vmin=1e-2, vmax=10, suptitle=f"{name}: the a-trous guide, relative")
        save_map(DOCS / f"{name}_history.png", [np.where(cov, hist, np.nan)],
                 ["history length"], cmap="viridis", vmin=0, vmax=16,
                 suptitle=f"{name}: frames of history after 16 frames")
        save_map(DOCS / f"{name}_luma_weight.png",
                 [np.where(cov, d["luma_weight"], np.nan) for d in diags]
                 + [np.where(sh, diags[4]["lit_share"], np.nan)],
                 [f"w_luma step {i}" for i in range(5)] + ["lit share step 4 (shadow)"],
                 cmap="viridis", vmin=0, vmax=1,
                 suptitle="mean luminance edge-stop weight of the 24 taps (1 = no stop)")

    # 3. suspects
    sus: dict = {}
    for name, scene in scenes.items():
        t_rgb, cov, masks = truths[name]
        base = keep[f"{name}/t/hemisphere/16"][5]
        s = base.settings
        hist = base.raw["history_length"][..., 0]
        m = {**masks, "disoccluded": cov & (hist < 4)}
        d = {}

        def sc(x, m=m, t_rgb=t_rgb):
            return score(x, t_rgb, m)

        d["default (gpu)"] = sc(base.stage["final"])
        # (a) variance: clamped / replaced, numpy re-filtering of the same frame
        var = base.raw["variance"][..., 0]
        lum = signal_luma(base.raw["T_temporal"], base.gbuffer["normal_geometric"][..., :3], s)
        for c in (0.25, 1.0):
            v2 = np.minimum(var, c * lum ** 2)
            d[f"(a) variance clamped to {c} x luma^2 (numpy)"] = sc(atrous_chain(
                base, 5, s, variance=v2)[0][4])
        d["(a) numpy, unchanged variance"] = sc(atrous_chain(base, 5, s)[0][4])
        for sl in (1.0, 2.0):
            d[f"(a) sigma_l = {sl} (gpu)"] = sc(render(ctx, scene, 16, None, width=size,
                                                       height=size, projection="hemisphere",
                                                       sigma_l=sl).stage["final"])
        d["(a) variance = t (gpu)"] = sc(render(ctx, scene, 16, None, width=size, height=size,
                                                projection="hemisphere",
                                                variance="t").stage["final"])
        # (c) moments without the spatial fallback (temporal moments everywhere), numpy
        mo = base.raw["moments"]
        v_temporal = np.maximum(mo[..., 1] - mo[..., 0] ** 2, 0)
        d["(c) temporal moments everywhere, no 7x7 fallback (numpy)"] = sc(atrous_chain(
            base, 5, s, variance=v_temporal)[0][4])
        dis = cov & (hist < 4)
        if dis.any():
            d["(c) variance ratio fallback/temporal at history<4 (median)"] = float(
                np.median(var[dis] / np.maximum(v_temporal[dis], 1e-12)))
        # (b) footprint: spacing capped, numpy
        d["(b) 5 steps, spacing 1,2,2,2,2 (numpy)"] = sc(atrous_chain(
            base, 5, s, steps=[1, 2, 2, 2, 2])[0][4])
        d["(b) 5 steps, spacing 1,1,1,1,1 (numpy)"] = sc(atrous_chain(
            base, 5, s, steps=[1, 1, 1, 1, 1])[0][4])
        # (e) alpha floor
        for a in (0.5, 0.1, 0.05):
            fr = render(ctx, scene, 16, None, width=size, height=size, projection="hemisphere",
                        alpha=a, alpha_moments=a)
            d[f"(e) alpha = {a}: temporal"] = sc(fr.stage["T_temporal"])
            d[f"(e) alpha = {a}: final"] = sc(fr.stage["final"])
        # (f) feedback temporal
        fr = render(ctx, scene, 16, None, width=size, height=size, projection="hemisphere",
                    feedback="temporal")
        d["(f) feedback = temporal: temporal"] = sc(fr.stage["T_temporal"])
        d["(f) feedback = temporal: final"] = sc(fr.stage["final"])
        # (a) heavy tail of the noisy input: share of the squared error in the worst 1%
        for reg in ("shadow", "lit"):
            e = ((base.stage["T_noisy"] - t_rgb) ** 2 / (t_rgb ** 2 + 1e-2)).mean(-1)[m[reg]]
            top = np.sort(e)[::-1][:max(1, e.size // 100)]
            d[f"(a) noisy input, {reg}: share of squared error in the worst 1% of pixels"] = \
                float(top.sum() / e.sum())
        if name == "animated":
            # (d) 2x2: camera static / moving x feedback atrous / temporal, temporal stage
            for fb in ("atrous", "temporal"):
                fr = render(ctx, scene, 16, 0.5, width=size, height=size,
                            projection="hemisphere", feedback=fb)
                d[f"(d) static camera, feedback = {fb}: temporal"] = sc(fr.stage["T_temporal"])
                d[f"(d) static camera, feedback = {fb}: final"] = sc(fr.stage["final"])
            d["(d) resampling-only prediction: temporal"] = sc(resampling_prediction(
                base, t_rgb, s.alpha, 16))
        sus[name] = d
        print(name, "suspects", json.dumps(d, default=float))
    # (e) Sponza static 64 frames with alpha 0.05
    sponza = scenes["sponza"]
    t_rgb, cov, masks = truths["sponza"]
    for a in (0.2, 0.05):
        fr = render(ctx, sponza, 64, 0.5, width=size, height=size, projection="hemisphere",
                    alpha=a, alpha_moments=a)
        sus["sponza"][f"(e) 64 static, alpha = {a}: temporal"] = score(
            fr.stage["T_temporal"], t_rgb, masks)
        sus["sponza"][f"(e) 64 static, alpha = {a}: final"] = score(fr.stage["final"], t_rgb,
                                                                    masks)
    result["suspects"] = sus

    # (b) 256 vs 128 on the animated scene
    if not args.skip_256:
        tr = truth(ctx, "animated", an, 0.5, 2 * size, args.truth_frames // 2, args.truth_spp)
        t2 = 0.5 * (tr["half_a"] + tr["half_b"])
        table, _ = stage_table(ctx, an, t2, 16, None, 2 * size, "t", "hemisphere")
        result[f"animated/t/hemisphere/16 at {2 * size}"] = table
        m2 = regions(t2, tr["covered"])
        result[f"animated_truth_{2 * size}_noise_floor"] = {
            k: rel_mse(tr["half_a"][m], tr["half_b"][m]) / 4 for k, m in m2.items()}
        print("256", json.dumps(table, default=float))

    DOCS.mkdir(parents=True, exist_ok=True)
    (DOCS / "stages.json").write_text(json.dumps(result, indent=1, default=float))
    print("wrote", DOCS / "stages.json")


if __name__ == "__main__":
    main()
