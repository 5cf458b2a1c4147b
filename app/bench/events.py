"""`tlight bench --events`: what the temporal filter does when the scene changes (issue 12,
item 6), svgf against asvgf, on a scene with a light that switches off and a moving object
(assets/scenes/dynamic.toml by default).

The events are read from the scene: the switch is the first frame at which a quad or sphere
light's radiance keyframes have stepped to zero; the moving objects are the meshes with
keyframes. Every configuration renders the scene's frames 0..N-1 (its `frames` and `fps`,
pixel centres as the tests do) with the default settings but `temporal` and `encoding`, and
every frame's irradiance (the resolve's, on the shading normal) is scored against that
frame's truth over covered pixels:

- truth: per frame an rgb fp32 `--accumulate` in two independent halves of --reference-spp
  samples each (their mean is the truth; their difference / 4 its own relMSE, reported);
- steady: the mean relMSE over the 8 frames before the switch; lag: frames from the switch
  until the relMSE is back within 1.2x steady (0: already at the switch frame); steady
  after / lag after: the same against the last 8 frames;
- ghost: where a moving object was and is no more, the result's energy (luma summed over
  those pixels, pooled over all frames) over the truth's, minus 1, by how many frames ago
  the object left (age 0: it left this frame), with its standard error (jackknife over the
  frames: the pooled 1-spp input there is heavy-tailed, a few percent at 64x64). "Visible"
  is a mean offset of more than GHOST_VISIBLE there: a change in mean luminance over a
  region that size is about 3x the Weber fraction (1-2%) of a uniform field. Its relMSE
  there is reported too, but that is mostly the noise of a 0-2 frame history, not
  something left behind;
- changed: relMSE over the pixels whose truth luma changed by more than 25% in 2 frames
  (the object's footprint and shadow, the light's sweeping shadows; not on the object);
- flicker: app/bench/run.py's definition on the last 16 frames' irradiance;
- the temporal part's GPU time (GL timer queries: gradient + temporal + variance for asvgf,
  temporal + variance for svgf), both renderers alive at once and their frames interleaved
  so that both see the same load; median over every frame but each round's first.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from app.bench.run import temporal_flicker
from app.metrics import rel_mse
from app.output import write_text
from app.reference import SPP_PER_FRAME, cache_key
from app.renderer import Renderer
from app.scene import Scene
from app.shared import ENCODINGS, TEMPORAL_FILTERS
from app.tmath import LUMA

STEADY_FRAMES = 8
FLICKER_FRAMES = 16
LAG_TOLERANCE = 1.2
GHOST_AGES = (0, 1, 2)
GHOST_VISIBLE = 0.05
CHANGED = 0.25
# The criteria (issue 12, "Done when"), for the default configuration.
MAX_LAG = 4
GHOST_AGE = 2
PARTS = {"svgf": ("temporal", "variance"), "asvgf": ("gradient", "temporal", "variance")}


class EventsError(ValueError):
    """The scene has no event to measure."""


@dataclass(frozen=True)
class Events:
    frames: int
    switch: int                # the first frame rendered with the light off
    moving: tuple[int, ...]    # mesh ids (G-buffer position.w - 1) of the moving objects

    @property
    def steady(self) -> range:
        return range(self.switch - STEADY_FRAMES, self.switch)

    @property
    def steady_after(self) -> range:
        return range(self.frames - STEADY_FRAMES, self.frames)


def scene_events(scene: Scene) -> Events:
    fps, frames = scene.settings.fps, scene.settings.frames
    switches = []
    for light in (*scene.quad_lights, *scene.sphere_lights):
        for key in light.keyframes:
            if key.time > 0 and not np.any(light.radiance_at(key.time)) and np.any(
                    light.radiance_at(0.0)):
                switches.append(math.ceil(key.time * fps - 1e-6))
    moving = tuple(i for i, mesh in enumerate(scene.meshes) if mesh.transform.animated)
    name = scene.path.name
    if not switches:
        raise EventsError(f"{name}: no light switches off (a radiance keyframe stepping to "
                          "0): --events needs one")
    switch = min(switches)
    if not STEADY_FRAMES <= switch <= frames - STEADY_FRAMES:
        raise EventsError(f"{name}: the light switches off at frame {switch}; --events needs "
                          f"{STEADY_FRAMES} frames before it and after it within [render] "
                          f"frames = {frames}")
    if not moving:
        raise EventsError(f"{name}: no mesh moves (mesh keyframes): --events needs one")
    return Events(frames, switch, moving)


def truth_spp(spp: int) -> int:
    """The samples per pixel a half of the truth takes for --reference-spp `spp`."""
    return max(spp // SPP_PER_FRAME, 1) * SPP_PER_FRAME


def truths(ctx, scene: Scene, events: Events, size: tuple[int, int], spp: int,
           cache: Path) -> tuple[np.ndarray, float]:
    """(frames, H, W, 3) truth irradiance, the mean of two independent halves of `spp`
    samples each, and its own relMSE (the halves' difference / 4); cached."""
    key = hashlib.sha256(f"{cache_key(scene, size)}{spp}".encode()).hexdigest()[:16]
    path = cache / f"events_{scene.path.stem}_{size[0]}x{size[1]}_{key}.npz"
    if path.exists():
        with np.load(path) as data:
            return data["truth"], float(data["noise"])
    halves = np.zeros((2, events.frames, size[1], size[0], 3), np.float32)
    chunks = truth_spp(spp) // SPP_PER_FRAME
    for half in range(2):
        settings = dataclasses.replace(scene.settings, width=size[0], height=size[1],
                                       spp=SPP_PER_FRAME, encoding="rgb", precision="fp32",
                                       seed=2001 + half)
        for i in tqdm(range(events.frames), desc=f"truth, half {half + 1}", unit="frame",
                      leave=False):
            r = Renderer(ctx, scene, settings, accumulate=True, jitter=False)
            try:
                r.run(chunks, time=i / scene.settings.fps)
                halves[half, i] = r.irradiance()
            finally:
                r.release()
    truth = halves.mean(0)
    noise = rel_mse(halves[0], halves[1]) / 4
    cache.mkdir(parents=True, exist_ok=True)
    temporary = path.with_suffix(".partial.npz")
    np.savez(temporary, truth=truth, noise=noise)
    temporary.replace(path)
    return truth, noise


def render(ctx, scene: Scene, events: Events, size: tuple[int, int], **settings) -> dict:
    """Every frame's irradiance and mesh ids, and the median GPU ms per pass."""
    r = Renderer(ctx, scene, dataclasses.replace(scene.settings, width=size[0],
                                                 height=size[1], **settings), jitter=False)
    irradiance, mesh = [], []
    try:
        for i in range(events.frames):
            r.render(i / scene.settings.fps)
            irradiance.append(r.irradiance())
            mesh.append(r.read("position")[..., 3] - 1.0)
        timers = r.timers.median_ms()
    finally:
        r.release()
    return {"irradiance": np.stack(irradiance), "mesh": np.stack(mesh), "timers": timers}


def _luma(rgb: np.ndarray) -> np.ndarray:
    return rgb @ np.asarray(LUMA, np.float32)


def _energy_offset(energy: np.ndarray) -> tuple[float, float]:
    """sum(result) / sum(truth) - 1 over (frames, 2) luma sums, and its standard error by
    the jackknife over frames (a frame's pixels share its noise)."""
    total = energy.sum(0)
    offset = total[0] / total[1] - 1
    n = len(energy)
    leave_one_out = (total[0] - energy[:, 0]) / (total[1] - energy[:, 1]) - 1
    se = np.sqrt((n - 1) / n * np.sum((leave_one_out - leave_one_out.mean()) ** 2))
    return float(offset), float(se)


def score(result: dict, truth: np.ndarray, events: Events) -> dict:
    x, mesh = result["irradiance"], result["mesh"]
    covered = mesh >= 0
    on_moving = np.isin(mesh, events.moving)
    err = [rel_mse(x[i][covered[i]], truth[i][covered[i]]) for i in range(events.frames)]
    steady = float(np.mean([err[i] for i in events.steady]))
    steady_after = float(np.mean([err[i] for i in events.steady_after]))

    def lag(level: float) -> int | None:
        return next((k for k in range(events.frames - events.switch)
                     if err[events.switch + k] <= LAG_TOLERANCE * level), None)

    ghost = {}
    for age in GHOST_AGES:
        # Covered by a moving object at frame i - age - 1, by none since.
        xs, ts, energy = [], [], []
        for i in range(age + 1, events.frames):
            left = on_moving[i - age - 1] & ~on_moving[i - age:i + 1].any(0) & covered[i]
            xs.append(x[i][left])
            ts.append(truth[i][left])
            energy.append((_luma(xs[-1]).sum(), _luma(ts[-1]).sum()))
        lx, lt = np.concatenate(xs), np.concatenate(ts)
        if not len(lx):
            raise EventsError("no pixel is left by a moving object within the frames")
        offset, se = _energy_offset(np.array(energy, np.float64))
        ghost[str(age)] = {"offset": offset, "offset_se": se, "relmse": rel_mse(lx, lt),
                           "pixels": len(lx)}
    changed_x, changed_t = [], []
    for i in range(2, events.frames):
        now, before = _luma(truth[i]), _luma(truth[i - 2])
        changed = ((np.abs(now - before) > CHANGED * np.maximum(before, 1e-3)) & covered[i]
                   & ~on_moving[i])
        changed_x.append(x[i][changed])
        changed_t.append(truth[i][changed])
    flicker = range(events.frames - FLICKER_FRAMES, events.frames)
    return {"relmse": err, "steady": steady, "lag": lag(steady),
            "steady_after": steady_after, "lag_after": lag(steady_after),
            "ghost": ghost,
            "changed_relmse": rel_mse(np.concatenate(changed_x), np.concatenate(changed_t)),
            "flicker": temporal_flicker([x[i] for i in flicker], [truth[i] for i in flicker]),
            "gpu_ms": {k: round(v, 3) for k, v in result["timers"].items()}}


def temporal_cost(ctx, scene: Scene, events: Events, size: tuple[int, int],
                  rounds: int) -> dict:
    """The temporal part's GPU ms per frame, svgf's and asvgf's frames interleaved."""
    per_frame: dict[str, list[float]] = {t: [] for t in PARTS}
    for _ in range(rounds):
        renderers = {t: Renderer(ctx, scene, dataclasses.replace(
            scene.settings, width=size[0], height=size[1], temporal=t), jitter=False)
            for t in PARTS}
        try:
            for i in range(events.frames):
                for r in renderers.values():
                    r.render(i / scene.settings.fps)
            for temporal, names in PARTS.items():
                per_frame[temporal] += [sum(frame[n] for n in names)
                                        for frame in list(renderers[temporal].timers.frames)[1:]]
        finally:
            for r in renderers.values():
                r.release()
    medians = {t: float(np.median(v)) for t, v in per_frame.items()}
    return {"median_ms": medians, "frames": {t: len(v) for t, v in per_frame.items()},
            "ratio": medians["asvgf"] / medians["svgf"]}


def run_events(ctx, scene: Scene, events: Events, size: tuple[int, int], out: Path, spp: int,
               rounds: int, command: str) -> Path:
    """events: scene_events(scene), which the caller checks before it opens a context."""
    truth, noise = truths(ctx, scene, events, size, spp, out / "cache")
    results = {}
    for encoding in tqdm(ENCODINGS, desc="configurations", unit="encoding"):
        for temporal in TEMPORAL_FILTERS:
            results[f"{encoding}/{temporal}"] = score(
                render(ctx, scene, events, size, encoding=encoding, temporal=temporal),
                truth, events)
    cost = temporal_cost(ctx, scene, events, size, rounds)
    data = {"command": command, "scene": scene.path.name, "size": list(size),
            "renderer": ctx.info["GL_RENDERER"], "truth_spp": 2 * truth_spp(spp),
            "truth_noise": noise,
            "events": dataclasses.asdict(events), "results": results, "temporal_cost": cost}
    write_text(out / "events.json", json.dumps(data, indent=1))
    report = out / "events.md"
    write_text(report, events_report(data))
    return report


def criteria(data: dict) -> list[tuple[str, str, bool | None]]:
    """(what, measured, met; None: no criterion) for the default configuration (t) and svgf
    beside it."""
    default = data["results"]["t/asvgf"]
    svgf = data["results"]["t/svgf"]
    age = str(GHOST_AGE)

    def lag_text(value: int | None) -> str:
        return "never" if value is None else f"{value} frames"

    lag_met = default["lag"] is not None and default["lag"] <= MAX_LAG
    ghost = default["ghost"][age]["offset"]
    svgf_ghost = svgf["ghost"][age]["offset"]
    beats_lag = default["lag"] is not None and (svgf["lag"] is None
                                                or default["lag"] < svgf["lag"])
    cost = data["temporal_cost"]["ratio"]
    return [
        (f"lag after the switch <= {MAX_LAG} frames", lag_text(default["lag"]), lag_met),
        (f"no ghost visible {GHOST_AGE} frames after the object left (|energy offset| <= "
         f"{GHOST_VISIBLE:.0%})",
         f"{ghost:+.1%} (standard error {default['ghost'][age]['offset_se']:.1%})",
         abs(ghost) <= GHOST_VISIBLE),
        ("asvgf beats svgf on lag", f"{lag_text(default['lag'])} vs {lag_text(svgf['lag'])}",
         beats_lag),
        (f"asvgf beats svgf on the ghost (|offset| at age {GHOST_AGE})",
         f"{ghost:+.1%} vs {svgf_ghost:+.1%}", abs(ghost) < abs(svgf_ghost)),
        ("the temporal part's GPU time, asvgf over svgf on this tree (the issue's 1.5x is "
         "against the issue day's svgf: scripts/temporal_cost.py, docs/denoiser.md stop 21)",
         f"{cost:.2f}x", None),
    ]


def events_report(data: dict) -> str:
    ev, cost = data["events"], data["temporal_cost"]
    lines = [
        f"# The temporal filter under scene changes ({data['renderer']})", "",
        f"Made by `{data['command']}`: {data['scene']} at {data['size'][0]}x{data['size'][1]}, "
        f"{ev['frames']} frames, the light off from frame {ev['switch']}, moving mesh ids "
        f"{', '.join(map(str, ev['moving']))}. Truth per frame: {data['truth_spp']} samples "
        f"per pixel (two halves), its own relMSE {data['truth_noise']:.2e}. Definitions: "
        "app/bench/events.py.", "",
        "## Issue 12's criteria (t, the default configuration)", "",
        "| criterion | measured | |", "|---|---|---|"]
    verdict = {True: "met", False: "**not met**", None: "-"}
    lines += [f"| {what} | {measured} | {verdict[met]} |"
              for what, measured, met in criteria(data)]
    ages = " | ".join(f"ghost age {a}: offset (relMSE)" for a in GHOST_AGES)
    lines += ["", "## Every encoding", "",
              f"| configuration | steady | lag | frames {ev['switch']}-{ev['switch'] + 2} | "
              f"steady after | lag after | {ages} | changed | flicker |",
              "|---" * (8 + len(GHOST_AGES)) + "|"]
    for key, s in data["results"].items():
        after = " ".join(f"{e:.3f}" for e in s["relmse"][ev["switch"]:ev["switch"] + 3])
        ghosts = " | ".join(f"{s['ghost'][str(a)]['offset']:+.1%} "
                            f"({s['ghost'][str(a)]['relmse']:.3f})" for a in GHOST_AGES)
        lines.append(f"| {key} | {s['steady']:.4f} | {s['lag']} | {after} | "
                     f"{s['steady_after']:.4f} | {s['lag_after']} | {ghosts} | "
                     f"{s['changed_relmse']:.4f} | {s['flicker']:.4f} |")
    pixels = " / ".join(str(data["results"]["t/asvgf"]["ghost"][str(a)]["pixels"])
                        for a in GHOST_AGES)
    lines += ["", f"Ghost pixels pooled over the frames, by age: {pixels}.", "",
              "## The temporal part's GPU time", "",
              f"Median ms per frame over {cost['frames']['svgf']} frames each: svgf "
              f"{cost['median_ms']['svgf']:.3f} (temporal + variance), asvgf "
              f"{cost['median_ms']['asvgf']:.3f} (gradient + temporal + variance): "
              f"{cost['ratio']:.2f}x.", ""]
    return "\n".join(lines)
