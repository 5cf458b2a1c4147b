"""Reading texture images: every Pillow mode as floats in [0, 1], 16-bit greyscale included.

Pillow's `convert("RGBA")` clips a 16-bit greyscale PNG (mode I;16, values up to 65535) to
255, so such a texture reads as white; here each mode is scaled by its own range.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

# Integer modes that hold more than 8 bits: the full scale of each.
_WIDE_MODES = {"I;16": 65535.0, "I;16B": 65535.0, "I;16L": 65535.0, "I;16N": 65535.0,
               "I": 65535.0}  # PNG's 16-bit greyscale opens as I;16 or I, by Pillow version


def read_image(path: str | Path) -> np.ndarray:
    """The image as (H, W, 4) float32 RGBA in [0, 1], top row first (greyscale repeated
    into RGB, alpha 1 where the file has none). OSError when Pillow cannot read it."""
    with Image.open(path) as image:
        image.load()
        if image.mode in _WIDE_MODES or image.mode == "F":
            scale = _WIDE_MODES.get(image.mode, 1.0)
            grey = np.asarray(image, dtype=np.float64)
            grey = np.clip(grey / scale, 0.0, 1.0).astype(np.float32)
            return np.dstack([grey, grey, grey, np.ones_like(grey)])
        return np.asarray(image.convert("RGBA"), dtype=np.float32) / 255.0


def rgba8_image(path: str | Path) -> Image.Image:
    """The image as an 8-bit RGBA Pillow image, wide modes scaled (not clipped): what
    `Image.open(path).convert("RGBA")` gives for 8-bit files."""
    with Image.open(path) as image:
        if image.mode not in _WIDE_MODES and image.mode != "F":
            return image.convert("RGBA")
    pixels = (read_image(path) * 255.0 + 0.5).astype(np.uint8)
    return Image.fromarray(pixels, "RGBA")
