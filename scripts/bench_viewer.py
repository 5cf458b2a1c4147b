"""Viewer frame rate: frames per second of `tlight view` for each shipped scene at 320x180
and 640x360 (scale 1, the scene's own settings, SVGF on), measured in the viewer's own
process as wall time per rendered-and-presented frame, median of --frames after 2 warm-up
frames.

    xvfb-run -a .venv/bin/python scripts/bench_viewer.py [--out docs/bench] [--frames 5]

Prints the table and writes viewer_fps.md and viewer_fps.json to --out.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from app.paths import SHIPPED_SCENES, shipped_scene
from app.scene import load_scene
from app.viewer.app import Viewer

SIZES = ((320, 180), (640, 360))


def measure(name: str, size: tuple[int, int], frames: int) -> tuple[float, str]:
    scene = load_scene(shipped_scene(name))
    viewer = Viewer(scene, scene.settings, size)
    try:
        viewer.run_script([{"frames": 2}])
        times = []
        for _ in range(frames):
            start = time.perf_counter()
            viewer.run_script([{"frames": 1}])
            times.append(time.perf_counter() - start)
        device = viewer.ctx.info["GL_RENDERER"]
    finally:
        viewer.release()
    return 1.0 / statistics.median(times), device


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/bench"))
    parser.add_argument("--frames", type=int, default=5)
    args = parser.parse_args()
    results, device = {}, ""
    for name in SHIPPED_SCENES:
        for w, h in SIZES:
            fps, device = measure(name, (w, h), args.frames)
            results[f"{name}/{w}x{h}"] = fps
            print(f"{name} {w}x{h}: {fps:.2f} fps")
    lines = [f"# Viewer frame rate ({device})", "",
             "Made by `xvfb-run -a .venv/bin/python scripts/bench_viewer.py`: frames per "
             f"second, median of {args.frames} frames after 2 warm-up frames, SVGF on.", "",
             "| scene | " + " | ".join(f"{w}x{h}" for w, h in SIZES) + " |",
             "|---" * (len(SIZES) + 1) + "|"]
    for name in SHIPPED_SCENES:
        lines.append(f"| {name} | " + " | ".join(f"{results[f'{name}/{w}x{h}']:.2f}"
                                                   for w, h in SIZES) + " |")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "viewer_fps.md").write_text("\n".join(lines) + "\n")
    (args.out / "viewer_fps.json").write_text(json.dumps({"device": device, "fps": results},
                                                         indent=1))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
