"""Rendering, timing and scoring one bench configuration, and refining the ground truth
until its own noise is far below the errors it scores."""

from __future__ import annotations

import dataclasses
import itertools
import json
import time as wallclock
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from app.bench.configs import DEFAULTS, Config
from app.metrics import psnr, rel_mse, rel_mse_trimmed
from app.output import tonemap
from app.reference import Reference, refine
from app.renderer import Renderer
from app.scene import Scene

FLICKER_FRAMES = 4  # the animated scene's last frames scored for temporal flicker
# The ground truth is refined until its own noise is this many times below the smallest
# error it scores (on the final image and on the lighting), so it adds under 10% to each.
NOISE_MARGIN = 10.0


def image_metrics(image: np.ndarray, reference: np.ndarray, covered: np.ndarray) -> dict:
    from flip_evaluator import evaluate as flip
    from skimage.metrics import structural_similarity

    display, display_ref = tonemap(image) / 255.0, tonemap(reference) / 255.0
    return {
        "rel_mse": rel_mse(image[covered], reference[covered]),
        "rel_mse_trimmed": rel_mse_trimmed(image[covered], reference[covered]),
        "psnr": psnr(image[covered], reference[covered]),
        "ssim": float(structural_similarity(display, display_ref, channel_axis=-1,
                                            data_range=1.0)),
        "flip": float(flip(np.ascontiguousarray(reference, np.float32),
                           np.ascontiguousarray(np.maximum(image, 0), np.float32), "HDR")[1]),
    }


def temporal_flicker(frames: list[np.ndarray], references: list[np.ndarray]) -> float:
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
    # Pixel centres, as the truth (app/reference.py) samples them.
    # No stage layers: the bench reads the final layers, G-buffer and irradiance only.
    renderer = Renderer(ctx, scene, settings, accumulate=accumulate, jitter=False,
                        stage_layers=False)
    fps = scene.settings.fps
    kept: list[np.ndarray] = []
    try:
        renderer.run(warmup, time=0.0)  # JIT and uploads
        renderer.reset_history()  # then renders exactly as a fresh renderer (its test)
        renderer.timers.clear()
        renderer.stats.wall_ms.clear()
        for index in range(config.frames):
            renderer.render(truth_time if config.method != "svgf" else index / fps)
            if index >= config.frames - FLICKER_FRAMES:
                kept.append(renderer.read("beauty")[..., :3])
        memory = renderer.pool.bytes_per_pixel()  # before layers() adds its projection's
        layers = {k: v for k, (v, _) in renderer.layers().items()}
        per_pass = renderer.timers.median_ms(skip_warmup=False)
        wall_ms = renderer.stats.wall_ms.median()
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
        row["flicker"] = temporal_flicker(kept, flicker_reference)
    return Rendered(row, beauty, irradiance)


def score(rendered: Rendered, truth: Reference) -> dict:
    """image_metrics on the final image and on the demodulated lighting (NaN for the
    peer, which has no lighting of its own)."""
    covered = truth.covered
    lighting = (image_metrics(rendered.irradiance, truth.irradiance, covered)
                if rendered.irradiance is not None
                else dict.fromkeys(("rel_mse", "rel_mse_trimmed", "psnr", "ssim", "flip"),
                                   float("nan")))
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
