"""The a-trous luminance stop's candidates, scored on the same a-trous input (stop 20).

With `feedback = temporal` (the default) the a-trous steps do not feed the next frame, so
the denoised image is a function of the last frame's a-trous input alone: the temporal
signal, its variance, the history length and the G-buffer. This script renders that input
once per scene as scripts/asvgf_default.py's run does (run_config: warm-up, reset_history,
16 frames of the default asvgf configuration at pixel centres), then runs the 5 a-trous
steps in numpy (shaders/atrous/atrous_step.comp vectorised, 5x5 at spacing 1, fp16 storage
between steps) with each candidate luminance weight, and scores the final image and the
lighting against asvgf_default's cached truth (out/asvgf_default/). The "luma_stop_own 0"
and "default" rows are the shader's two settings; their lighting relMSE matches the GPU's
(printed as a check).

    PYTHONPATH=. .venv/bin/python scripts/luma_stop.py helmet sponza dynamic [--grid]
    ... scripts/luma_stop.py sponza --size 128 --timing 20   # a-trous ms, with and without
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable

import numpy as np

from app import packing, tmath
from app.bench.configs import DEFAULTS
from app.gl.context import create_context
from app.metrics import rel_mse
from app.paths import SCENE_DIR
from app.renderer import Renderer
from app.scene import load_scene
from app.settings import RenderSettings
from app.shared import LUMA_STOP_MIN_HISTORY, LUMA_STOP_RELATIVE
from app.tmath import LUMA
from scripts.asvgf_default import truth

B3 = np.array([1 / 16, 1 / 4, 3 / 8, 1 / 4, 1 / 16])
GAUSS3 = np.array([1 / 8, 1 / 4, 1 / 8])
# The pair a candidate weighs: both lumas and variances, the centre's blurred variance
# (SVGF's guide), the centre's history length and sigma_l, each (H, W) for one tap offset.
Pair = dict[str, np.ndarray | float]
Weight = Callable[[Pair], np.ndarray]


def capture(ctx, name: str, size: int) -> tuple[dict[str, np.ndarray], RenderSettings]:
    scene = load_scene(SCENE_DIR / f"{name}.toml")
    settings = dataclasses.replace(scene.settings, width=size, height=size, luma_stop_own=0.0)
    renderer = Renderer(ctx, scene, settings, jitter=False)
    try:
        renderer.run(2, time=0.0)
        renderer.reset_history()
        for index in range(DEFAULTS["frames"]):
            renderer.render(index / scene.settings.fps)
        names = ("T_temporal.v_I", "T_temporal.CoCg", "variance", "edges", "depth_derivative",
                 "position", "normal_shading", "albedo", "beauty", "history_length")
        data = {k: renderer.read(k).astype(np.float64) for k in names}
        data["irradiance_gpu"] = renderer.irradiance().astype(np.float64)
        data["exposure"] = np.float64(renderer.exposure)
    finally:
        renderer.release()
    return data, settings


def shifted(a: np.ndarray, dx: int, dy: int, fill: float | bool = 0.0) -> np.ndarray:
    """b[y, x] = a[y + dy, x + dx], fill outside the image."""
    h, w = a.shape[:2]
    b = np.full_like(a, fill)
    b[max(-dy, 0):h - max(dy, 0), max(-dx, 0):w - max(dx, 0)] = \
        a[max(dy, 0):h - max(-dy, 0), max(dx, 0):w - max(-dx, 0)]
    return b


def blurred(variance: np.ndarray) -> np.ndarray:
    """blurred_variance: the 3x3 Gaussian over the taps inside the image."""
    inside = np.ones(variance.shape, bool)
    total, weight = np.zeros_like(variance), np.zeros_like(variance)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            k = GAUSS3[dx + 1] * GAUSS3[dy + 1]
            total += k * shifted(variance, dx, dy)
            weight += k * shifted(inside, dx, dy, False)
    return total / weight


def chain(data: dict[str, np.ndarray], s: RenderSettings, weight: Weight) -> list[np.ndarray]:
    """The irradiance after 0..atrous_iterations steps with `weight` as the luminance stop."""
    depth, ng, _ = packing.unpack_edges(data["edges"].astype(np.float32))
    ng = ng.astype(np.float64)
    surface = data["position"][..., 3] > 0
    depth = np.where(surface, depth, -1.0)
    phi_z = np.maximum(data["depth_derivative"][..., 0], 1e-8) * s.sigma_z
    v, c = data["T_temporal.v_I"], data["T_temporal.CoCg"]
    var = data["variance"][..., 0]

    def irradiance() -> np.ndarray:
        e = tmath.signal_irradiance(tmath.T(v, c), data["normal_shading"], ng, s.encoding,
                                    s.projection, s.chroma, sh_irradiance=s.sh_irradiance)
        return np.where(surface[..., None], e / data["exposure"], 0.0)

    out = [irradiance()]
    for _ in range(s.atrous_iterations):
        luma = np.where(surface, tmath.signal_irradiance(
            tmath.T(v, c), ng, ng, s.encoding, s.projection, s.chroma,
            sh_irradiance=s.sh_irradiance) @ LUMA, 0.0)
        centre: Pair = {"lp": luma, "vp": var, "vp_blur": blurred(var), "sigma_l": s.sigma_l,
                        "history": data["history_length"][..., 0]}
        sv, sc = np.zeros_like(v), np.zeros_like(c)
        sw, svar = np.zeros_like(var), np.zeros_like(var)
        for dy in range(-2, 3):
            for dx in range(-2, 3):
                w = B3[dx + 2] * B3[dy + 2] * shifted(surface, dx, dy, False)
                if dx or dy:
                    wn = np.clip((ng * shifted(ng, dx, dy)).sum(-1), 0, 1) ** s.sigma_n
                    wz = np.abs(depth - shifted(depth, dx, dy)) / (phi_z * np.hypot(dx, dy))
                    pair = {**centre, "lq": shifted(luma, dx, dy), "vq": shifted(var, dx, dy)}
                    w = w * wn * np.exp(-wz) * weight(pair)
                sv += w[..., None] * shifted(v, dx, dy)
                sc += w[..., None] * shifted(c, dx, dy)
                sw += w
                svar += w * w * shifted(var, dx, dy)
        ok = surface & (sw > 0)
        safe = np.where(ok, sw, 1.0)
        v = np.where(ok[..., None], sv / safe[..., None], v).astype(np.float16).astype(float)
        c = np.where(ok[..., None], sc / safe[..., None], c).astype(np.float16).astype(float)
        # fp16 stores the deviation (include/moments.glsl)
        var = np.sqrt(np.where(ok, svar / safe ** 2, var)).astype(np.float16).astype(float) ** 2
        out.append(irradiance())
    return out


def svgf_x(pair: Pair, variance: np.ndarray | None = None) -> np.ndarray:
    """|l_p - l_q| / (sigma_l sqrt(variance)), SVGF's with the blurred variance."""
    guide = pair["vp_blur"] if variance is None else variance
    return np.abs(pair["lp"] - pair["lq"]) / (pair["sigma_l"] * np.sqrt(guide + 1e-10))


def relative(luma: np.ndarray, variance: np.ndarray) -> np.ndarray:
    """deviation / luma, inf where the luma is not positive."""
    return np.where(luma > 0, np.sqrt(variance) / np.maximum(luma, 1e-30), np.inf)


def own_bound(k: float, rel: float = np.inf, min_history: float = 0.0) -> Weight:
    """min(blur, k var_p (1 + var_p / (rel l_p)^2)) where var_p > 0, l_p > 0 and the
    history is at least min_history; the blur elsewhere (the shader's luma_stop_own)."""
    def weight(pair: Pair) -> np.ndarray:
        vp, lp = pair["vp"], pair["lp"]
        known = (vp > 0) & (lp > 0) & (pair["history"] >= min_history)
        bound = k * vp * (1 + vp / (np.maximum(lp, 1e-30) ** 2 * rel ** 2))
        return np.exp(-svgf_x(pair, np.where(known, np.minimum(pair["vp_blur"], bound),
                                             pair["vp_blur"])))
    return weight


def plain_own_bound(k: float) -> Weight:
    """min(blur, k var_p) everywhere, a variance of 0 included (stop 19's try)."""
    return lambda pair: np.exp(-svgf_x(pair, np.minimum(pair["vp_blur"], k * pair["vp"])))


def log_stop(scale: float, dead_zone: float = 0.0) -> Weight:
    """SVGF's times exp(-max(|ln(l_p / l_q)| / (sqrt(r_p^2 + r_q^2)) - dead_zone, 0) / scale),
    r the relative deviations; none where a luma is not positive."""
    def weight(pair: Pair) -> np.ndarray:
        noise = np.hypot(relative(pair["lp"], pair["vp"]), relative(pair["lq"], pair["vq"]))
        ratio = np.abs(np.log(np.maximum(pair["lp"], 1e-30) / np.maximum(pair["lq"], 1e-30)))
        z = np.where(np.isfinite(noise), ratio / np.where(np.isfinite(noise), noise, 1.0), 0.0)
        return np.exp(-svgf_x(pair) - np.maximum(z - dead_zone, 0.0) / scale)
    return weight


def pair_noise(k: float) -> Weight:
    """The guide bounded by k (var_p + var_q): the pair's own noise."""
    return lambda pair: np.exp(-svgf_x(pair, np.minimum(pair["vp_blur"],
                                                         k * (pair["vp"] + pair["vq"]))))


def steep_tail(knee: float) -> Weight:
    """exp(-x - max(x - knee, 0)^2): SVGF's up to the knee, Gaussian beyond."""
    def weight(pair: Pair) -> np.ndarray:
        x = svgf_x(pair)
        return np.exp(-x - np.maximum(x - knee, 0.0) ** 2)
    return weight


CANDIDATES: dict[str, Weight] = {
    "luma_stop_own 0 (SVGF's blur)": lambda pair: np.exp(-svgf_x(pair)),
    "pair noise, k = 1": pair_noise(1.0),
    "steep tail beyond x = 1": steep_tail(1.0),
    "steep tail beyond x = 2": steep_tail(2.0),
    "log-luma, scale 4": log_stop(4.0),
    "log-luma, dead zone 6": log_stop(1.0, 6.0),
    "min(blur, 16 var_p) (stop 19's)": plain_own_bound(16.0),
    "own, k = 16": own_bound(16.0),
    "own, k = 8": own_bound(8.0),
    "own, k = 4": own_bound(4.0),
    "own, k = 8, widened (r = 0.5)": own_bound(8.0, 0.5),
    "own, k = 8, widened (r = 0.5), history >= 8": own_bound(8.0, 0.5, LUMA_STOP_MIN_HISTORY),
    "default: own, k = 4, widened (r = 0.2), history >= 8": own_bound(
        RenderSettings().luma_stop_own, LUMA_STOP_RELATIVE, LUMA_STOP_MIN_HISTORY),
}


def grid() -> dict[str, Weight]:
    return {f"own, k = {k:g}, widened (r = {r:g}), history >= 8":
            own_bound(k, r, LUMA_STOP_MIN_HISTORY)
            for k in (4.0, 5.0, 6.0, 8.0) for r in (0.2, 0.25, 0.35, 0.5)}


def chain_final(data: dict[str, np.ndarray], ref: dict[str, np.ndarray],
                irradiance: np.ndarray) -> float:
    """The final image's relMSE with this irradiance: the resolve's albedo / pi x E plus
    emission, i.e. the GPU's beauty moved by albedo / pi x the change of irradiance."""
    beauty = (data["beauty"][..., :3]
              + data["albedo"][..., :3] / np.pi * (irradiance - data["irradiance_gpu"]))
    covered = ref["covered"]
    return rel_mse(beauty[covered], ref["beauty"][covered])


def atrous_ms(ctx, name: str, size: int, frames: int) -> dict[str, float]:
    """The a-trous steps' GPU time per frame (GL timer queries, median over frames), the
    default luma_stop_own and 0 rendering alternate frames in one run."""
    scene = load_scene(SCENE_DIR / f"{name}.toml")
    base = dataclasses.replace(scene.settings, width=size, height=size)
    renderers = {own: Renderer(ctx, scene, dataclasses.replace(base, luma_stop_own=own))
                 for own in (base.luma_stop_own, 0.0)}
    try:
        for index in range(frames):
            for renderer in renderers.values():
                renderer.render(index / scene.settings.fps)
        return {f"luma_stop_own {own:g}": sum(ms for p, ms in r.timers.median_ms().items()
                                              if p.startswith("atrous"))
                for own, r in renderers.items()}
    finally:
        for renderer in renderers.values():
            renderer.release()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("scenes", nargs="+")
    parser.add_argument("--size", type=int, default=96)
    parser.add_argument("--spp", type=int, default=512, help="the cached truth's")
    parser.add_argument("--grid", action="store_true", help="the widened bound's k x r grid")
    parser.add_argument("--timing", type=int, metavar="FRAMES",
                        help="only the a-trous GPU time, with and without the bound")
    args = parser.parse_args()
    ctx = create_context()
    if args.timing:
        for name in args.scenes:
            print(name, {k: round(v, 2) for k, v in
                         atrous_ms(ctx, name, args.size, args.timing).items()})
        return
    scored = {}
    for name in args.scenes:
        data, settings = capture(ctx, name, args.size)
        scene = load_scene(SCENE_DIR / f"{name}.toml")
        time = (DEFAULTS["frames"] - 1) / scene.settings.fps if scene.animated else 0.0
        scored[name] = (data, settings, truth(ctx, scene, args.size, args.spp, time))
    print("| candidate | " + " | ".join(f"{n} final (x SVGF's) / lighting" for n in args.scenes)
          + " | lighting after steps 0..5, " + args.scenes[0]
          + " | largest rise: step on step / over any fewer steps |\n|"
          + "---|" * (len(args.scenes) + 3))
    svgf = CANDIDATES["luma_stop_own 0 (SVGF's blur)"]
    base = {name: chain_final(data, ref, chain(data, settings, svgf)[-1])
            for name, (data, settings, ref) in scored.items()}
    for label, weight in (grid() if args.grid else CANDIDATES).items():
        cells, steps = [], []
        for name, (data, settings, ref) in scored.items():
            covered = ref["covered"]
            irradiances = chain(data, settings, weight)
            lighting = [rel_mse(e[covered], ref["irradiance"][covered]) for e in irradiances]
            last = chain_final(data, ref, irradiances[-1])
            cells.append(f"{last:.4g} ({last / base[name]:.3f}) / {lighting[-1]:.4g}")
            steps = steps or lighting
        rise = max(b / a for a, b in zip(steps, steps[1:], strict=False))
        over_fewer = max(steps[n] / min(steps[:n]) for n in range(1, len(steps)))
        print(f"| {label} | " + " | ".join(cells) + " | "
              + " ".join(f"{x:.3g}" for x in steps) + f" | {rise:.3f} / {over_fewer:.3f} |",
              flush=True)
    for name, (data, settings, ref) in scored.items():
        covered = ref["covered"]
        gpu = rel_mse(data["irradiance_gpu"][covered], ref["irradiance"][covered])
        mirror = chain(data, settings, svgf)[-1]
        print(f"check {name}: GPU lighting {gpu:.5g}, numpy "
              f"{rel_mse(mirror[covered], ref['irradiance'][covered]):.5g}")


if __name__ == "__main__":
    main()
