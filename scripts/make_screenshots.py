"""Images for the README, made from the renderer (never edited by hand).

    .venv/bin/python scripts/make_screenshots.py [--size 256] [--frames 16]

Writes screenshots/<scene>.png for each shipped scene (SVGF, t encoding, the scene's own
settings, the last of --frames frames) and screenshots/encodings_normalmap.png: the
normal-mapped scene's noisy frame, then t, sh and rgb after SVGF, side by side.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from app.gl.context import create_context
from app.output import tonemap, write_png
from app.paths import SCENE_DIR
from app.renderer import Renderer
from app.scene import load_scene

OUT = Path(__file__).resolve().parent.parent / "screenshots"


def render(ctx, scene, frames: int, **changes) -> dict[str, np.ndarray]:
    renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, **changes))
    try:
        renderer.run(frames)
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
    args = parser.parse_args()
    ctx = create_context("auto")
    size = {"width": args.size, "height": args.size}
    for name in ("cornell", "sponza", "normalmap", "animated"):
        scene = load_scene(SCENE_DIR / f"{name}.toml")
        layers = render(ctx, scene, args.frames, **size)
        write_png(OUT / f"{name}.png", tonemap(layers["beauty"]))
        print(f"wrote screenshots/{name}.png")
    scene = load_scene(SCENE_DIR / "normalmap.toml")
    panels = []
    for encoding in ("t", "sh", "rgb"):
        layers = render(ctx, scene, args.frames, encoding=encoding, **size)
        if not panels:
            panels.append(tonemap(noisy_beauty(layers)))
        panels.append(tonemap(layers["beauty"]))
    write_png(OUT / "encodings_normalmap.png", np.concatenate(panels, axis=1))
    print("wrote screenshots/encodings_normalmap.png (noisy | t | sh | rgb)")


if __name__ == "__main__":
    main()
