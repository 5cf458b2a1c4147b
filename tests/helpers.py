"""Rendering from tests: a scene (file or TOML text), settings overrides, the layers back."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import moderngl
import numpy as np

from app.renderer import Renderer
from app.scene import Scene, load_scene


def write_scene(tmp_path: Path, text: str, name: str = "scene.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def render_layers(ctx: moderngl.Context, scene: Scene | Path, accumulate: bool = False,
                  time: float | None = None, jitter: bool | None = None,
                  **overrides: object) -> dict[str, np.ndarray]:
    """Render `frames` frames and return every EXR layer as (H, W, C) float32; jitter as
    Renderer's (None: where frames are accumulated)."""
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    settings = dataclasses.replace(scene.settings, **overrides)
    renderer = Renderer(ctx, scene, settings, accumulate=accumulate, jitter=jitter)
    if accumulate and time is None:
        time = 0.0  # a mean over frames at one animation time
    try:
        renderer.run(settings.frames, time=time)
        return {name: pixels for name, (pixels, _) in renderer.layers().items()}
    finally:
        renderer.release()
