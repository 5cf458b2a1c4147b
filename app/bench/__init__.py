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

import json
from pathlib import Path

from tqdm import tqdm

from app.bench.configs import DEFAULTS, configurations
from app.bench.report import update_readme, write_report
from app.bench.run import FLICKER_FRAMES, converge, run_config, score
from app.bench.scaling import scaling
from app.output import write_text
from app.reference import Reference, reference
from app.scene import load_scene

__all__ = ["run_bench"]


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
    write_text(out / "scaling.json", json.dumps(scaling_results, indent=1))
    head = write_report(out, results, truths, scaling_results, size,
                        ctx.info["GL_RENDERER"], command, threshold=0.05)
    if readme is not None:
        update_readme(readme, head, command)
    return out / "report.md"
