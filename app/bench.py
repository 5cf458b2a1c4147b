"""`tlight bench`: what accuracy costs in time, per scene, encoding and setting.

For each scene: a cached ground truth (app/reference.py: the unbiased rgb encoding
accumulated over many frames) and each encoding's converged accumulation (its bias); every
configuration rendered, the truth refined until its own noise is far below their errors,
then each scored (relMSE, PSNR, SSIM, FLIP on the final image; relMSE on the
demodulated lighting) and timed (GL timer queries per pass, wall time per frame; median
over the measured frames, after warm-up frames on the same renderer). Writes results.csv,
report.md and one error-vs-time plot per scene.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import time as wallclock
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from tqdm import tqdm

from app.metrics import psnr, rel_mse
from app.output import tonemap
from app.paths import SCENE_DIR
from app.reference import Reference, reference, refine
from app.renderer import Renderer
from app.scene import Scene, load_scene
from app.shared import PROJECTIONS

DEFAULTS = {"encoding": "t", "projection": "document", "spp": 1, "frames": 16,
            "atrous_iterations": 5, "precision": "fp16", "variance": "moments"}
AXES = {
    "encoding": ["t", "sh", "rgb"],
    "projection": list(PROJECTIONS),
    "spp": [1, 2, 4],
    "frames": [1, 4, 16, 64],
    "atrous_iterations": [0, 1, 2, 3, 4, 5],
    "precision": ["fp16", "fp32"],
    "variance": ["moments", "t"],
}
QUICK_AXES = {"encoding": ["t", "sh", "rgb"], "frames": [1, 4]}
FLICKER_FRAMES = 4  # the animated scene's last frames scored for temporal flicker
# The ground truth is refined until its own noise is this many times below the smallest
# error it scores (on the final image and on the lighting), so it adds under 10% to each.
NOISE_MARGIN = 10.0


@dataclass(frozen=True)
class Config:
    label: str
    axis: str
    values: dict           # the DEFAULTS keys, all set
    method: str = "svgf"   # "svgf", "accumulate" (no denoiser) or "oidn" (the peer)

    @property
    def frames(self) -> int:
        return int(self.values["frames"])

    def settings_changes(self) -> dict:
        changes = {k: v for k, v in self.values.items() if k != "frames"}
        changes["denoise"] = "svgf" if self.method == "svgf" else "none"
        return changes


def _label(values: dict, method: str) -> str:
    encoding = values["encoding"]
    if encoding == "t":
        encoding = f"t/{values['projection']}"
    parts = [encoding, f"{values['frames']}f"]
    if method == "svgf":
        parts.append(f"a{values['atrous_iterations']}")
    else:
        parts.append(method)
    for key in ("spp", "precision", "variance"):
        if values[key] != DEFAULTS[key]:
            parts.append(f"{key}={values[key]}")
    return " ".join(parts)


def configurations(quick: bool, oidn: bool) -> list[Config]:
    """The defaults, each axis varied alone, then combinations for the Pareto front, plain
    accumulation, and the OIDN peer."""
    seen: dict[str, Config] = {}

    def add(axis: str, method: str = "svgf", **changes: object) -> None:
        values = {**DEFAULTS, **changes}
        if values["encoding"] != "t":
            values["projection"] = "document"  # projections are t's axis only
            if values["variance"] == "t" and values["encoding"] == "rgb":
                return
        label = _label(values, method)
        seen.setdefault(label, Config(label, axis, values, method))

    add("defaults")
    for axis, options in (QUICK_AXES if quick else AXES).items():
        for option in options:
            add(axis, **{axis: option})
    if not quick:
        for encoding, projection in (("t", "hemisphere"), ("t", "document"), ("sh", "document"),
                                     ("rgb", "document")):
            for frames in (4, 16):
                for iterations in (2, 5):
                    add("combined", encoding=encoding, projection=projection, frames=frames,
                        atrous_iterations=iterations)
        for frames in (1, 4, 16, 64):
            add("accumulation", "accumulate", encoding="rgb", frames=frames)
    else:
        add("accumulation", "accumulate", encoding="rgb", frames=4)
    if oidn:
        add("peer", "oidn", encoding="rgb", frames=1)
    return list(seen.values())


# --- one configuration ---------------------------------------------------------------------

def image_metrics(image: np.ndarray, reference: np.ndarray, covered: np.ndarray) -> dict:
    from flip_evaluator import evaluate as flip
    from skimage.metrics import structural_similarity

    display, display_ref = tonemap(image) / 255.0, tonemap(reference) / 255.0
    return {
        "rel_mse": rel_mse(image[covered], reference[covered]),
        "psnr": psnr(image[covered], reference[covered]),
        "ssim": float(structural_similarity(display, display_ref, channel_axis=-1,
                                            data_range=1.0)),
        "flip": float(flip(np.ascontiguousarray(reference, np.float32),
                           np.ascontiguousarray(np.maximum(image, 0), np.float32), "HDR")[1]),
    }


def _flicker(frames: list[np.ndarray], references: list[np.ndarray]) -> float:
    """Mean frame-to-frame change of the result minus that of the reference sequence,
    relative to the reference's mean."""
    def mean_change(sequence: list[np.ndarray]) -> float:
        return float(np.mean([np.abs(b - a).mean() for a, b in itertools.pairwise(sequence)]))

    return (mean_change(frames) - mean_change(references)) / float(np.mean(references))


@dataclass
class Rendered:
    row: dict                       # the configuration, its times, memory and flicker
    beauty: np.ndarray
    irradiance: np.ndarray | None   # None for the peer, which denoises the beauty only


def run_config(ctx, scene: Scene, size, config: Config, flicker_reference: list[np.ndarray],
               warmup: int, truth_time: float) -> Rendered:
    """Renders and times one configuration; `score` measures it against the truth.
    truth_time: the animation time of the ground truth. SVGF runs frames 0..n-1 at
    i / fps (n is the default frame count on animated scenes, so the last frame is at
    truth_time); accumulation and the peer render every frame at truth_time."""
    accumulate = config.method == "accumulate"
    settings = dataclasses.replace(scene.settings, width=size[0], height=size[1],
                                   **config.settings_changes())
    renderer = Renderer(ctx, scene, settings, accumulate=accumulate)
    fps = scene.settings.fps
    kept: list[np.ndarray] = []
    try:
        renderer.run(warmup, time=0.0)  # JIT and uploads, then a fresh history
        renderer.reset_history()
        if accumulate:
            renderer.configure(settings)  # the mean restarts too
        renderer.timers.frames.clear()
        renderer.stats.wall_ms.clear()
        for index in range(config.frames):
            renderer.render(truth_time if config.method != "svgf" else index / fps)
            if index >= config.frames - FLICKER_FRAMES:
                kept.append(renderer.read("beauty")[..., :3])
        layers = {k: v for k, (v, _) in renderer.layers().items()}
        per_pass = renderer.timers.median_ms(skip_warmup=False)
        wall_ms = float(np.median(renderer.stats.wall_ms))
        memory = sum(t.width * t.height * t.components * (2 if t.dtype == "f2" else 4)
                     for t in renderer.pool.textures.values()) / (size[0] * size[1])
    finally:
        renderer.release()
    beauty, irradiance = layers["beauty"], layers["irradiance"]
    gpu_ms = sum(per_pass.values())
    if config.method == "oidn":
        import pyoidn

        start = wallclock.perf_counter()
        beauty = pyoidn.denoise(np.ascontiguousarray(beauty, np.float32),
                                albedo=np.ascontiguousarray(layers["albedo"], np.float32),
                                normal=np.ascontiguousarray(layers["normal"], np.float32),
                                hdr=True)
        per_pass["oidn (CPU)"] = (wallclock.perf_counter() - start) * 1e3
        wall_ms += per_pass["oidn (CPU)"]
        irradiance = None
    row = {"label": config.label, "axis": config.axis, "method": config.method,
           **config.values, "gpu_ms": gpu_ms, "wall_ms": wall_ms,
           "bytes_per_pixel": memory,
           "passes_ms": json.dumps({k: round(v, 3) for k, v in per_pass.items()})}
    if flicker_reference and config.frames == DEFAULTS["frames"] and not accumulate:
        row["flicker"] = _flicker(kept, flicker_reference)
    return Rendered(row, beauty, irradiance)


def score(rendered: Rendered, truth: Reference) -> dict:
    """The four metrics on the final image and on the demodulated lighting (NaN for the
    peer, which has no lighting of its own)."""
    covered = truth.covered
    lighting = (image_metrics(rendered.irradiance, truth.irradiance, covered)
                if rendered.irradiance is not None
                else dict.fromkeys(("rel_mse", "psnr", "ssim", "flip"), float("nan")))
    return {**rendered.row,
            **{f"final_{k}": v for k, v in image_metrics(rendered.beauty, truth.beauty,
                                                         covered).items()},
            **{f"lighting_{k}": v for k, v in lighting.items()}}


def noise_ratios(truth: Reference, rendered: list[Rendered]) -> dict[str, float]:
    """The smallest error of the configurations over the truth's own noise, on the final
    image ("beauty") and on the lighting ("irradiance")."""
    covered = truth.covered
    smallest = {
        "beauty": min(rel_mse(r.beauty[covered], truth.beauty[covered]) for r in rendered),
        "irradiance": min(rel_mse(r.irradiance[covered], truth.irradiance[covered])
                          for r in rendered if r.irradiance is not None)}
    return {k: v / max(truth.noise(k), 1e-30) for k, v in smallest.items()}


def converge(ctx, scene: Scene, truth: Reference, rendered: list[Rendered], max_spp: int,
             progress: tqdm) -> Reference:
    """Doubles the truth's samples until its noise is NOISE_MARGIN times below the smallest
    error on both quantities, or until another doubling would pass max_spp."""
    while min(noise_ratios(truth, rendered).values()) < NOISE_MARGIN \
            and 2 * truth.spp <= max_spp:
        progress.set_postfix_str(f"{scene.path.stem}: ground truth to {2 * truth.spp} spp")
        truth = refine(ctx, scene, truth)
    return truth


# --- scaling -------------------------------------------------------------------------------

def _frame_ms(ctx, scene: Scene, size, frames: int = 3, **changes) -> dict[str, float]:
    renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, width=size[0],
                                                        height=size[1], **changes))
    try:
        renderer.run(frames + 1)
        passes = renderer.timers.median_ms()
        return {"frame": sum(passes.values()), **passes}
    finally:
        renderer.release()


# (name, mesh file, scale, times split in four). The bunnies are one shape at 16k to 278k
# triangles, so their rows isolate the triangle count from screen coverage.
MESHES = (("teapot", "../meshes/teapot/teapot.obj", 0.35, 0),
          ("bunny_16k", "../meshes/bunny/bunny_16k.ply", 6.0, 0),
          ("sponza", "../meshes/sponza/sponza.obj", 0.1, 0),
          ("bunny_69k", "../meshes/bunny/stanford-bunny.obj", 6.0, 0),
          ("bunny_278k", "../meshes/bunny/stanford-bunny.obj", 6.0, 1))
TRIANGLE_SCENE = """
[render]
bounces = 1
[camera]
position = [0.0, 1.5, 3.0]
target = [0.0, 0.5, 0.0]
fov = 50.0
[materials.grey]
albedo = [0.6, 0.6, 0.6]
[[meshes]]
primitive = "plane"
size = [8.0, 8.0]
material = "grey"
[[meshes]]
file = "{file}"
scale = {scale}
material = "grey"
[sun]
direction = [0.3, 1.0, 0.2]
irradiance = [3.0, 3.0, 3.0]
[sky]
type = "constant"
radiance = [0.2, 0.25, 0.3]
"""


def _subdivided(source: Path, splits: int, out: Path) -> Path:
    """The mesh with every triangle split in four `splits` times: same shape, 4^n faces.
    Returns the absolute path: a scene resolves relative mesh paths from its own folder."""
    mesh = trimesh.load(source, force="mesh", process=False)
    for _ in range(splits):
        mesh = mesh.subdivide()
    tmp = out.with_suffix(".tmp.ply")
    mesh.export(tmp)
    tmp.replace(out)
    return out.resolve()


def scaling(ctx, quick: bool, work: Path) -> dict:
    """Frame time against pixel count (Cornell box) and the lighting pass against triangle
    count (one mesh on a floor under sun and sky, one bounce)."""
    cornell = load_scene(SCENE_DIR / "cornell.toml")
    sides = (64, 128) if quick else (128, 256, 512, 1024)
    pixels = {side: _frame_ms(ctx, cornell, (side, side), frames=1 if side > 512 else 3)
              for side in tqdm(sides, desc="pixel scaling", leave=False)}
    triangles = {}
    for name, file, scale, splits in tqdm(MESHES[:1] if quick else MESHES,
                                          desc="triangle scaling", leave=False):
        path = work / "cache" / f"triangles_{name}.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        mesh = (SCENE_DIR / file).resolve()
        if splits:
            mesh = _subdivided(mesh, splits, path.with_suffix(".ply"))
        path.write_text(TRIANGLE_SCENE.format(file=mesh, scale=scale))
        scene = load_scene(path)
        triangles[name] = {"triangles": scene.triangle_count,
                           "lighting_ms": _frame_ms(ctx, scene, (128, 128), denoise="none")[
                               "lighting"]}
    memory = {}
    for encoding in AXES["encoding"]:
        for precision in AXES["precision"]:
            renderer = Renderer(ctx, cornell, dataclasses.replace(
                cornell.settings, width=8, height=8, encoding=encoding, precision=precision))
            signal = sum(renderer.pool[n].components * (2 if renderer.pool[n].dtype == "f2"
                                                         else 4)
                         for n in renderer.pool.textures if n.startswith("T_"))
            total = sum(t.components * (2 if t.dtype == "f2" else 4)
                        for t in renderer.pool.textures.values())
            memory[f"{encoding}/{precision}"] = {"signal_bytes": signal, "all_bytes": total}
            renderer.release()
    return {"pixels": pixels, "triangles": triangles, "memory_per_pixel": memory}


# --- report --------------------------------------------------------------------------------

def pareto(rows: list[dict], x: str, y: str) -> list[dict]:
    """Rows no other row beats on both x and y (lower is better), by x."""
    front, best = [], float("inf")
    for row in sorted(rows, key=lambda r: (r[x], r[y])):
        if row[y] < best:
            front.append(row)
            best = row[y]
    return front


def plot(scene: str, rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 6))
    colours = {"t": "tab:blue", "sh": "tab:orange", "rgb": "tab:green"}
    for row in rows:
        colour = "tab:red" if row["method"] == "oidn" else colours[row["encoding"]]
        marker = "s" if row["method"] != "svgf" else "o"
        ax.scatter(row["wall_ms"], row["final_rel_mse"], c=colour, marker=marker, s=18)
        ax.annotate(row["label"], (row["wall_ms"], row["final_rel_mse"]), fontsize=6,
                    xytext=(3, 2), textcoords="offset points")
    front = pareto(rows, "wall_ms", "final_rel_mse")
    ax.plot([r["wall_ms"] for r in front], [r["final_rel_mse"] for r in front], "k--", lw=0.8,
            label="Pareto front")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("milliseconds per frame (wall, median)")
    ax.set_ylabel("relMSE of the final image vs ground truth")
    ax.set_title(f"{scene}: error vs time per frame (o SVGF, s no denoiser / OIDN; "
                 "blue t, orange sh, green rgb, red OIDN)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def headline(results: dict[str, list[dict]], threshold: float) -> list[str]:
    """Per scene and encoding: the best error among configurations whose frame costs at most
    1.25x the default 1-spp frame, and the time to reach `threshold` (frames x frame time)."""
    lines = ["| scene | encoding | best relMSE at ~1-spp frame cost | configuration | "
             f"time to relMSE <= {threshold} | configuration |", "|---|---|---|---|---|---|"]
    for scene, rows in results.items():
        default = next(r for r in rows if r["axis"] == "defaults")
        budget = 1.25 * default["wall_ms"]
        for encoding in ("t", "sh", "rgb"):
            mine = [r for r in rows if r["encoding"] == encoding and r["method"] == "svgf"]
            cheap = [r for r in mine if r["wall_ms"] <= budget] or mine
            best = min(cheap, key=lambda r: r["final_rel_mse"])
            reaching = [r for r in mine if r["final_rel_mse"] <= threshold]
            fastest = min(reaching, key=lambda r: r["frames"] * r["wall_ms"], default=None)
            reach = (f"{fastest['frames'] * fastest['wall_ms'] / 1e3:.1f} s | "
                     f"{fastest['label']}" if fastest else "not reached | -")
            lines.append(f"| {scene} | {encoding} | {best['final_rel_mse']:.4f} | "
                         f"{best['label']} | {reach} |")
    return lines


def truth_lines(truth: Reference, rows: list[dict]) -> list[str]:
    """How converged the ground truth is, against the smallest errors it scores."""
    smallest = {"beauty": min(r["final_rel_mse"] for r in rows),
                "irradiance": min(r["lighting_rel_mse"] for r in rows
                                  if np.isfinite(r["lighting_rel_mse"]))}
    ratios = {k: v / max(truth.noise(k), 1e-30) for k, v in smallest.items()}
    met = min(ratios.values()) >= NOISE_MARGIN
    return [f"Ground truth: {truth.spp} samples per pixel in each of two independent rgb "
            f"halves (and in t's accumulation for the biases). Its own noise (relMSE of the "
            f"halves' difference / 4): final image {truth.noise('beauty'):.2e}, lighting "
            f"{truth.noise('irradiance'):.2e}. The smallest errors reported are "
            f"{smallest['beauty']:.2e} (final, {ratios['beauty']:.0f}x the noise) and "
            f"{smallest['irradiance']:.2e} (lighting, {ratios['irradiance']:.0f}x). "
            + (f"Criterion, at least {NOISE_MARGIN:.0f}x on both: met." if met else
               f"Criterion, at least {NOISE_MARGIN:.0f}x on both: NOT met, the "
               "--max-reference-spp cap stopped the refinement; rankings below "
               f"{NOISE_MARGIN:.0f}x the noise are not resolved.")]


PASS_COLUMNS = ("gbuffer", "lighting", "temporal", "variance", "atrous", "accumulate",
                "resolve", "oidn (CPU)")


def pass_table(rows: list[dict]) -> list[str]:
    """GPU ms per pass (timer queries; a-trous summed over its steps) for each encoding at
    the defaults, plain accumulation and the peer."""
    lines = ["GPU ms per pass (median over the measured frames; the peer's OIDN is CPU "
             "time):", "", f"| configuration | {' | '.join(PASS_COLUMNS)} | GPU total | "
             "wall |", "|---|" + "---|" * (len(PASS_COLUMNS) + 2)]
    for r in rows:
        if not (r["axis"] in ("defaults", "encoding", "projection") or r["method"] == "oidn"
                or (r["method"] == "accumulate" and r["frames"] == DEFAULTS["frames"])):
            continue
        passes = json.loads(r["passes_ms"])
        passes["atrous"] = sum(v for k, v in passes.items() if k.startswith("atrous["))
        cells = [f"{passes[k]:.1f}" if passes.get(k) else "-" for k in PASS_COLUMNS]
        lines.append(f"| {r['label']} | {' | '.join(cells)} | {r['gpu_ms']:.1f} | "
                     f"{r['wall_ms']:.1f} |")
    return lines


def write_report(out: Path, results: dict[str, list[dict]], truths: dict[str, Reference],
                 scaling_results: dict, size, device: str, command: str,
                 threshold: float) -> list[str]:
    rows = [r for scene_rows in results.values() for r in scene_rows]
    columns = list(dict.fromkeys(k for r in rows for k in r))
    with (out / "results.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["scene", *columns])
        writer.writeheader()
        for scene, scene_rows in results.items():
            for r in scene_rows:
                writer.writerow({"scene": scene, **r})
    head = headline(results, threshold)
    lines = [f"# tlight bench ({device})", "", f"Made by `{command}`, {size[0]}x{size[1]}. "
             "Errors are against the ground truth (the rgb encoding accumulated; its own noise "
             "is given per scene); times are medians over the measured frames after warm-up "
             "frames on the same renderer, wall clock per frame and GL timer queries per "
             "pass. relMSE and PSNR on covered pixels, SSIM on the tonemapped image, FLIP "
             "(HDR) on the linear image.", "", "## Headline", "", *head, ""]
    for scene, scene_rows in results.items():
        truth = truths[scene]
        covered = truth.covered
        biases = ", ".join(f"{k} {rel_mse(v[covered], truth.irradiance[covered]):.4f}"
                           for k, v in truth.converged().items())
        lines += [f"## {scene}", "", f"![{scene}]({scene}.png)", "",
                  *truth_lines(truth, scene_rows), "",
                  "Converged bias of each encoding/projection (its own accumulation vs the "
                  f"ground truth, relMSE of the lighting): {biases}", "",
                  "Final image and demodulated lighting, each: relMSE, PSNR (dB), SSIM, FLIP.",
                  "",
                  "| configuration | axis | frames | final relMSE | PSNR | SSIM | FLIP | "
                  "lighting relMSE | PSNR | SSIM | FLIP | flicker | GPU ms/frame | "
                  "wall ms/frame |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in scene_rows:
            flicker = f"{r['flicker']:.4f}" if "flicker" in r else "-"
            lines.append(f"| {r['label']} | {r['axis']} | {r['frames']} | "
                         f"{r['final_rel_mse']:.4f} | {r['final_psnr']:.2f} | "
                         f"{r['final_ssim']:.4f} | {r['final_flip']:.4f} | "
                         + " | ".join("-" if np.isnan(r[f"lighting_{k}"]) else
                                      f"{r[f'lighting_{k}']:.{digits}f}"
                                      for k, digits in (("rel_mse", 4), ("psnr", 2),
                                                        ("ssim", 4), ("flip", 4)))
                         + f" | {flicker} | {r['gpu_ms']:.1f} | "
                         f"{r['wall_ms']:.1f} |")
        lines += ["", *pass_table(scene_rows), ""]
        plot(scene, scene_rows, out / f"{scene}.png")
    lines += ["## Scaling", "", "Frame time (GPU ms, default settings) against pixels, "
              "Cornell box:", "", "| size | frame | lighting | denoiser (temporal + variance "
              "+ a-trous) |", "|---|---|---|---|"]
    for side, p in scaling_results["pixels"].items():
        denoiser = sum(v for k, v in p.items() if k in ("temporal", "variance")
                       or k.startswith("atrous"))
        lines.append(f"| {side}x{side} | {p['frame']:.1f} | {p['lighting']:.1f} | "
                     f"{denoiser:.1f} |")
    lines += ["", "Lighting pass (GPU ms at 128x128, one bounce, sun + sky) against "
              "triangles; the bunnies are one shape (bunny_278k is bunny_69k with each "
              "triangle split in four), the other meshes also differ in what they cover:", "",
              "| mesh | triangles | lighting ms |", "|---|---|---|"]
    for name, t in scaling_results["triangles"].items():
        lines.append(f"| {name} | {t['triangles']} | {t['lighting_ms']:.1f} |")
    lines += ["", "Memory per pixel (bytes): the signal's textures (noisy, history, "
              "temporal, a-trous ping-pong) and every texture of the frame:", "",
              "| encoding/precision | signal | all |", "|---|---|---|"]
    for key, m in scaling_results["memory_per_pixel"].items():
        lines.append(f"| {key} | {m['signal_bytes']} | {m['all_bytes']} |")
    (out / "report.md").write_text("\n".join(lines) + "\n")
    return head


def update_readme(readme: Path, head: list[str], command: str) -> None:
    """Replace the README's section between the bench markers with the headline table."""
    begin, end = "<!-- bench:begin -->", "<!-- bench:end -->"
    text = readme.read_text()
    if begin not in text or end not in text:
        raise ValueError(f"{readme}: no {begin} ... {end} section to update")
    section = "\n".join([begin, f"*Generated by `{command}`; do not edit by hand.*", "",
                          *head, "", end])
    readme.write_text(text[:text.index(begin)] + section + text[text.index(end) + len(end):])


def run_bench(ctx, scenes: list[Path], size: tuple[int, int], out: Path, quick: bool,
              command: str, readme: Path | None, reference_spp: int | None = None,
              max_reference_spp: int | None = None) -> Path:
    try:
        import pyoidn  # noqa: F401
        oidn = True
    except ImportError:
        oidn = False
    configs = configurations(quick, oidn)
    reference_spp = reference_spp or (64 if quick else 256)
    max_reference_spp = max(max_reference_spp or (256 if quick else 4096), reference_spp)
    warmup = 1 if quick else 2
    out.mkdir(parents=True, exist_ok=True)
    cache = out / "cache"
    results: dict[str, list[dict]] = {}
    truths: dict[str, Reference] = {}
    progress = tqdm(total=len(configs) * len(scenes), desc="configurations", unit="config")
    for path in scenes:
        scene = load_scene(path)
        name = path.stem
        flicker_times = ([(DEFAULTS["frames"] - FLICKER_FRAMES + i) / scene.settings.fps
                          for i in range(FLICKER_FRAMES)] if scene.animated else [])
        time = (DEFAULTS["frames"] - 1) / scene.settings.fps if scene.animated else 0.0
        progress.set_postfix_str(f"{name}: ground truth")
        truth = reference(ctx, scene, size, reference_spp, time, cache, flicker_times)
        rendered = []
        for config in configs:
            progress.set_postfix_str(f"{name}: {config.label}")
            if (scene.animated and config.method == "svgf"
                    and config.frames != DEFAULTS["frames"]):
                # Only the default frame count ends at the ground truth's animation time.
                progress.update(1)
                continue
            rendered.append(run_config(ctx, scene, size, config, truth.flicker_beauty,
                                       warmup, time))
            progress.update(1)
        truths[name] = converge(ctx, scene, truth, rendered, max_reference_spp, progress)
        results[name] = [score(r, truths[name]) for r in rendered]
    progress.close()
    scaling_results = scaling(ctx, quick, out)
    (out / "scaling.json").write_text(json.dumps(scaling_results, indent=1))
    head = write_report(out, results, truths, scaling_results, size,
                        ctx.info["GL_RENDERER"], command, threshold=0.05)
    if readme is not None:
        update_readme(readme, head, command)
    return out / "report.md"
