"""Images for the README, made from the renderer (never edited by hand).

    xvfb-run -a .venv/bin/python scripts/make_screenshots.py [--size 256] [--frames 16]

Writes screenshots/<scene>.png for each shipped scene (SVGF, t encoding, the scene's own
settings, the last of --frames frames); screenshots/encodings_normalmap.png: the
normal-mapped scene's noisy frame, then t, sh and rgb after SVGF, side by side;
screenshots/encodings_noisy_denoised.png: for each encoding (rows t, sh, rgb) its noisy
input and its SVGF result; screenshots/projections_cornell.png: the Cornell box at one
bounce converged (--accumulate), t with the document's projection, t with the default
projection, and the rgb encoding (the reference), side by side; and, through the viewer
(hence the X display), screenshots/views/normalmap_<view>.png for every view mode plus
views_normalmap.png.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

from app.gl.context import create_context
from app.output import tonemap, write_png
from app.paths import SHIPPED_SCENES, shipped_scene
from app.renderer import Renderer
from app.scene import load_scene
from app.settings import default
from app.shared import ENCODINGS

OUT = Path(__file__).resolve().parent.parent / "screenshots"


def render(ctx, scene, frames: int, accumulate: bool = False, **changes
           ) -> dict[str, np.ndarray]:
    renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, **changes),
                        accumulate=accumulate)
    try:
        renderer.run(frames, time=0.0 if accumulate else None)
        return {name: pixels for name, (pixels, _) in renderer.layers().items()}
    finally:
        renderer.release()


def noisy_beauty(layers: dict[str, np.ndarray]) -> np.ndarray:
    """What the frame would look like without the denoiser (same resolve, noisy signal)."""
    surface = layers["mesh_id"][..., :1] >= 0
    lit = layers["albedo"] / np.pi * layers["noisy"]
    emission = layers["beauty"] - layers["albedo"] / np.pi * layers["irradiance"]
    return np.where(surface, lit + emission, layers["beauty"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--views-only", action="store_true", help="only the viewer's views")
    args = parser.parse_args()
    if not args.views_only:
        render_screenshots(args.size, args.frames)
    view_screenshots(shipped_scene("normalmap"), args.size, args.frames)


def render_screenshots(size_px: int, frames: int) -> None:
    ctx = create_context("auto")
    size = {"width": size_px, "height": size_px}
    for name in SHIPPED_SCENES:
        scene = load_scene(shipped_scene(name))
        layers = render(ctx, scene, frames, **size)
        write_png(OUT / f"{name}.png", tonemap(layers["beauty"]))
        print(f"wrote screenshots/{name}.png")
    scene = load_scene(shipped_scene("normalmap"))
    noisy, denoised = [], []
    for encoding in ENCODINGS:
        layers = render(ctx, scene, frames, encoding=encoding, **size)
        noisy.append(tonemap(noisy_beauty(layers)))
        denoised.append(tonemap(layers["beauty"]))
    write_png(OUT / "encodings_normalmap.png", np.concatenate([noisy[0], *denoised], axis=1))
    print("wrote screenshots/encodings_normalmap.png (noisy | t | sh | rgb)")
    rows = [np.concatenate(pair, axis=1) for pair in zip(noisy, denoised, strict=True)]
    write_png(OUT / "encodings_noisy_denoised.png", np.concatenate(rows, axis=0))
    print("wrote screenshots/encodings_noisy_denoised.png (rows t, sh, rgb: noisy | SVGF)")
    projection_screenshot(ctx, size)


def projection_screenshot(ctx, size: dict[str, int]) -> None:
    """document | default projection | rgb, converged, where the document's is furthest off."""
    scene = load_scene(shipped_scene("cornell"))
    converged = {"accumulate": True, "bounces": 1, "spp": 16, "precision": "fp32", **size}
    # the document's T as written (its chroma too), the defaults, and rgb
    tiles = [render(ctx, scene, 64, encoding=encoding, projection=projection, chroma=chroma,
                    **converged)
             for encoding, projection, chroma in (
                 ("t", "document", "document"),
                 ("t", default("projection"), default("chroma")),
                 ("rgb", default("projection"), default("chroma")))]
    write_png(OUT / "projections_cornell.png",
              np.concatenate([tonemap(t["beauty"]) for t in tiles], axis=1))
    print(f"wrote screenshots/projections_cornell.png (document | {default('projection')} | "
          "rgb, converged)")


def _file_name(view_name: str) -> str:
    return view_name.split(" (")[0].replace(" ", "_").replace("/", "")


def view_screenshots(scene_path: Path, size: int, frames: int) -> None:
    """Every view mode, through the viewer itself (in its own process: a GLX window and
    this process's EGL context do not mix)."""
    from app.viewer.display import VIEWS

    paths = [OUT / "views" / f"normalmap_{_file_name(v.name)}.png" for v in VIEWS]
    actions = [{"frames": frames}, {"key": "SPACE"}]
    for view, path in zip(VIEWS, paths, strict=True):
        actions += [{"key": view.key}, {"screenshot": str(path)}]
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as script:
        json.dump(actions, script)
    subprocess.run([sys.executable, "-m", "app.cli", "view", str(scene_path), "--size",
                    f"{size}x{size}", "--script", script.name], check=True)
    Path(script.name).unlink()
    tiles = [np.asarray(Image.open(path).convert("RGB")) for path in paths]
    grid = np.concatenate([np.concatenate(tiles[i:i + 4], axis=1) for i in range(0, 12, 4)])
    write_png(OUT / "views_normalmap.png", grid)
    print("wrote screenshots/views_normalmap.png (rows of four, in key order 1-9, 0, -, =)")


if __name__ == "__main__":
    main()
