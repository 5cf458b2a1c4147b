"""Where the G-buffer pass's time goes at many triangles (issue 15, item 4).

    PYTHONPATH=. .venv/bin/python scripts/bench_raster.py [--frames 6] [--rounds 3]
        [--out docs/bench/raster]

The bench's 278k-triangle bunny (the Stanford bunny split in four once, on a plane:
app/bench/scaling.py) with no denoiser, GL timer queries of the G-buffer pass, median over
the frames and then over interleaved rounds, at 128x128 and at 16x16 (where fragments cost
next to nothing), drawn as today (every material two-sided: back faces rasterised and
depth-tested) and with the back faces culled (every material single-sided, as a glTF
material with doubleSided false is drawn). Writes OUT.md and OUT.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import tempfile
from pathlib import Path

from app.bench.scaling import MESHES, TRIANGLE_SCENE, subdivided
from app.gl.context import create_context, describe
from app.paths import SCENE_DIR
from app.renderer import Renderer
from app.scene import Scene, load_scene

SIZES = (128, 16)
CULLING = ("two-sided", "back faces culled")


def gbuffer_ms(ctx, scene: Scene, size: int, frames: int) -> float:
    settings = dataclasses.replace(scene.settings, width=size, height=size, denoise="none")
    renderer = Renderer(ctx, scene, settings)
    try:
        renderer.run(frames + 1)  # the first frame is skipped as warm-up
        return renderer.timers.median_ms()["gbuffer"]
    finally:
        renderer.release()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=6)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("docs/bench/raster"))
    args = parser.parse_args()
    ctx = create_context("auto")
    name, mesh_file, scale, splits = MESHES[-1]
    with tempfile.TemporaryDirectory() as folder:
        mesh = subdivided((SCENE_DIR / mesh_file).resolve(), splits, Path(folder) / "mesh.ply")
        scene_file = Path(folder) / "scene.toml"
        scene_file.write_text(TRIANGLE_SCENE.format(file=mesh.as_posix(), scale=scale))
        two_sided = load_scene(scene_file)
    triangles = sum(len(m.indices) for m in two_sided.meshes)  # (n, 3) each
    culled = dataclasses.replace(two_sided, materials=tuple(
        dataclasses.replace(m, double_sided=False) for m in two_sided.materials))
    times: dict[str, list[float]] = {f"{c} {s}": [] for c in CULLING for s in SIZES}
    for _ in range(args.rounds):
        for culling, scene in zip(CULLING, (two_sided, culled), strict=True):
            for size in SIZES:
                times[f"{culling} {size}"].append(gbuffer_ms(ctx, scene, size, args.frames))
    medians = {k: statistics.median(v) for k, v in times.items()}
    command = (f"PYTHONPATH=. .venv/bin/python scripts/bench_raster.py --frames {args.frames} "
               f"--rounds {args.rounds}")
    lines = [f"# The G-buffer pass at {triangles} triangles ({describe(ctx)})", "",
             f"Made by `{command}`: the {name} scene of app/bench/scaling.py, no denoiser, "
             "G-buffer GPU ms (timer queries), median over frames and interleaved rounds.", "",
             "| drawn | " + " | ".join(f"{s}x{s}" for s in SIZES) + " |",
             "|---|" + "---|" * len(SIZES)]
    for culling in CULLING:
        lines.append(f"| {culling} | "
                     + " | ".join(f"{medians[f'{culling} {s}']:.2f}" for s in SIZES) + " |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    args.out.with_suffix(".json").write_text(json.dumps(
        {"command": command, "triangles": triangles, "ms": times, "medians": medians},
        indent=1) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
