"""The bench's outputs: results.csv, report.md, one error-vs-time plot per scene, and the
headline table in a README."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from app.bench.configs import DEFAULTS
from app.bench.run import NOISE_MARGIN
from app.metrics import REL_MSE_TRIM
from app.output import write_text
from app.reference import Reference
from app.settings import setting

ENCODINGS = setting("encoding").choices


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
    colours = dict(zip(ENCODINGS, ("tab:blue", "tab:orange", "tab:green"), strict=True))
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
    key = ", ".join(f"{c.removeprefix('tab:')} {e}" for e, c in colours.items())
    ax.set_title(f"{scene}: error vs time per frame (o SVGF, s no denoiser / OIDN; "
                 f"{key}, red OIDN)", fontsize=9)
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
        for encoding in ENCODINGS:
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
            f"halves (and in t's two accumulations for the biases, on the first half's "
            f"samples). Its own noise (relMSE of the "
            f"halves' difference / 4): final image {truth.noise('beauty'):.2e}, lighting "
            f"{truth.noise('irradiance'):.2e}. The smallest errors reported are "
            f"{smallest['beauty']:.2e} (final, {ratios['beauty']:.0f}x the noise) and "
            f"{smallest['irradiance']:.2e} (lighting, {ratios['irradiance']:.0f}x). "
            + (f"Criterion, at least {NOISE_MARGIN:.0f}x on both: met." if met else
               f"Criterion, at least {NOISE_MARGIN:.0f}x on both: NOT met, the "
               "--max-reference-spp cap stopped the refinement; rankings below "
               f"{NOISE_MARGIN:.0f}x the noise are not resolved.")]


def _is_default(row: dict, **allowed: object) -> bool:
    """Whether a row is the default configuration but for its encoding (with the projection
    the bench gives it, configs.py) and `allowed`."""
    projection = DEFAULTS["projection"] if row["encoding"] == "t" else "document"
    values = {**DEFAULTS, "projection": projection, "encoding": row["encoding"], **allowed}
    return all(str(row[k]) == str(v) for k, v in values.items())


def _verdict(value: float | None, limit: float, strict: bool = False) -> str:
    if value is None or not np.isfinite(value):
        return "-"
    met = value < limit if strict else value <= limit
    return f"{value:.2f} {'met' if met else '**not met**'}"


def step_rise(rows: list[dict], key: str) -> float | None:
    """The most that `key` of a step count exceeds the smallest of any fewer steps (None
    for fewer than two step counts, or where a row lacks the key: an older results.csv)."""
    steps = sorted((int(r["atrous_iterations"]), r.get(key)) for r in rows)
    if len(steps) < 2 or any(v is None for _, v in steps):
        return None
    return max(b / min(a for _, a in steps[:i]) for i, (_, b) in enumerate(steps) if i)


def _value(value: float | None) -> str:
    return "-" if value is None or not np.isfinite(value) else f"{value:.2f}"


def denoiser_criteria(results: dict[str, list[dict]]) -> list[str]:
    """Issue 12's criteria, per scene and encoding, from the rows measured: the default's
    denoised lighting against the noisy input (rgb, one frame, no denoiser), the most that
    more a-trous steps raise it over fewer (and the same on rel_mse_trimmed), the 16-frame
    final image against the one-frame OIDN peer and (static scenes) 64 frames against 16,
    these two for the default encoding (the issue's "default configuration")."""
    lines = ["| scene | encoding | lighting: default / noisy (<= 0.5) | a-trous: most a step "
             "count exceeds a smaller one (<= 1.05) | the same without the largest "
             f"{REL_MSE_TRIM:.2%} of pixel errors | final 16f / OIDN 1f (<= 1) | "
             "final 64f / 16f (< 1) |", "|---|---|---|---|---|---|---|"]
    for scene, rows in results.items():
        noisy = next((r for r in rows if r["method"] == "accumulate" and r["frames"] == 1),
                     None)
        oidn = next((r for r in rows if r["method"] == "oidn"), None)
        for encoding in ENCODINGS:
            mine = [r for r in rows if r["encoding"] == encoding and r["method"] == "svgf"]
            default = next((r for r in mine if _is_default(r)), None)
            if default is None:
                continue
            steps = [r for r in mine if _is_default(r, atrous_iterations=r["atrous_iterations"])]
            long = next((r for r in mine if _is_default(r, frames=64)), None)
            headline_encoding = encoding == DEFAULTS["encoding"]  # the peer's criteria

            lines.append(
                f"| {scene} | {encoding} | "
                + _verdict(default["lighting_rel_mse"] / noisy["lighting_rel_mse"]
                       if noisy else None, 0.5) + " | "
                + _verdict(step_rise(steps, "lighting_rel_mse"), 1.05) + " | "
                + _value(step_rise(steps, "lighting_rel_mse_trimmed")) + " | "
                + _verdict(default["final_rel_mse"] / oidn["final_rel_mse"]
                       if oidn and headline_encoding else None, 1.0) + " | "
                + _verdict(long["final_rel_mse"] / default["final_rel_mse"]
                       if long and headline_encoding else None, 1.0, strict=True) + " |")
    return lines


PASS_COLUMNS = ("gbuffer", "lighting", "gradient", "temporal", "variance", "atrous",
                "accumulate", "resolve", "oidn (CPU)")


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
    table = io.StringIO(newline="")
    writer = csv.DictWriter(table, fieldnames=["scene", *columns])
    writer.writeheader()
    for scene, scene_rows in results.items():
        for r in scene_rows:
            writer.writerow({"scene": scene, **r})
    write_text(out / "results.csv", table.getvalue())
    head = headline(results, threshold)
    lines = [f"# tlight bench ({device})", "", f"Made by `{command}`, {size[0]}x{size[1]}. "
             "Errors are against the ground truth (the rgb encoding accumulated; its own noise "
             "is given per scene); times are medians over the measured frames after warm-up "
             "frames on the same renderer, wall clock per frame and GL timer queries per "
             "pass. relMSE and PSNR on covered pixels, SSIM on the tonemapped image, FLIP "
             "(HDR) on the linear image.", "", "## Headline", "", *head, "",
             "## The denoiser's criteria (issue 12)", "",
             "Ratios of the relMSEs in the scenes' tables below; the noisy input is the rgb "
             "encoding's single frame without a denoiser; a step count's rise is against "
             "the smallest error of any smaller step count (only the encodings whose step "
             "counts were measured); animated scenes are measured at the default frame "
             "count only. The rise is also given without each image's largest "
             f"{REL_MSE_TRIM:.2%} of per-pixel errors (at least one pixel; app/metrics.py "
             "rel_mse_trimmed, no criterion of its own): a heavy-tailed pixel on a dark "
             "surface can outweigh all others in a relMSE.", "", *denoiser_criteria(results),
             ""]
    for scene, scene_rows in results.items():
        truth = truths[scene]
        biases = ", ".join(f"{k} {v:.5f}" for k, v in truth.biases().items())
        lines += [f"## {scene}", "", f"![{scene}]({scene}.png)", "",
                  *truth_lines(truth, scene_rows), "",
                  "Converged bias of each encoding/projection (its own accumulation vs the "
                  "ground truth's first half, which used the same samples, relMSE of the "
                  f"lighting): {biases}", "",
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
    lines += ["", "Memory per pixel (bytes; textures whose lifetimes do not overlap share "
              "memory, app/passes/lifetimes.py): the signal's textures (noisy, history, "
              "temporal, a-trous ping-pong), those and the denoiser's own (moments, "
              "variance, history length, edges, A-SVGF's gradients), every texture of the "
              "frame, and every texture when the EXR's denoiser stage layers are kept "
              "(tlight render); a texture on A-SVGF's stratum grid counts 1/9; the rows "
              "t/fp16/svgf and t/fp16/asvgf are the t/fp16 frame with each temporal "
              "filter:", "",
              "| encoding/precision | signal | signal + denoiser | all | all, with stage "
              "layers |", "|---|---|---|---|---|"]
    for key, m in scaling_results["memory_per_pixel"].items():
        lines.append(f"| {key} | {m['signal_bytes']} | {m['denoiser_bytes']} | "
                     f"{m['all_bytes']} | {m['all_with_stages_bytes']} |")
    write_text(out / "report.md", "\n".join(lines) + "\n")
    return head


def write_tables(out: Path, stem: str, lines: list[str], results: object) -> None:
    """A bench script's outputs: its table as out/<stem>.md and its figures as
    out/<stem>.json."""
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / f"{stem}.md", "\n".join(lines) + "\n")
    write_text(out / f"{stem}.json", json.dumps(results, indent=1))


def update_readme(readme: Path, head: list[str], command: str, section: str = "bench") -> None:
    """Replace the README's section between the `section` markers (bench: the headline
    table; peers: `tlight bench --peers`'s) with `head`."""
    begin, end = f"<!-- {section}:begin -->", f"<!-- {section}:end -->"
    text = readme.read_text()
    if begin not in text or end not in text:
        raise ValueError(f"{readme}: no {begin} ... {end} section to update")
    section = "\n".join([begin, f"*Generated by `{command}`; do not edit by hand.*", "",
                          *head, "", end])
    write_text(readme, text[:text.index(begin)] + section + text[text.index(end) + len(end):])
