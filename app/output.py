"""Writing results: multi-layer EXR and tonemapped sRGB PNG, atomically (temp then rename)."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import OpenEXR
from PIL import Image

from app.shared import aces_filmic, linear_to_srgb

# Channel names per layer, by component count.
_CHANNELS = {1: ("Z",), 2: ("X", "Y"), 3: ("R", "G", "B"), 4: ("R", "G", "B", "A")}


def _atomic_target(path: Path) -> Path:
    """A temporary file beside `path` (same filesystem, so the rename is atomic)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix,
                                dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(name, 0o666 & ~umask)  # mkstemp makes 0600; results are ordinary files
    return Path(name)


def write_exr(path: Path, layers: Mapping[str, tuple[np.ndarray, tuple[str, ...] | None]]) -> None:
    """layers: name -> ((H, W, C) float32, channel names or None for the default names)."""
    channels: dict[str, np.ndarray] = {}
    for layer, (pixels, names) in layers.items():
        names = names or _CHANNELS[pixels.shape[2]]
        for index, channel in enumerate(names):
            channels[f"{layer}.{channel}"] = np.ascontiguousarray(pixels[..., index], np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    tmp = _atomic_target(path)
    try:
        OpenEXR.File(header, channels).write(str(tmp))
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def read_exr(path: Path) -> dict[str, np.ndarray]:
    """Every channel of an EXR by full name ("beauty.R", ...)."""
    with OpenEXR.File(str(path), separate_channels=True) as exr:
        return {name: np.array(ch.pixels) for name, ch in exr.parts[0].channels.items()}


def read_layer(channels: Mapping[str, np.ndarray], layer: str) -> np.ndarray:
    names = sorted((n for n in channels if n.rsplit(".", 1)[0] == layer),
                   key=lambda n: "RGBAXYZ".find(n.rsplit(".", 1)[1]))
    return np.stack([channels[n] for n in names], axis=-1)


def tonemap(radiance: np.ndarray, exposure: float = 1.0) -> np.ndarray:
    """ACES filmic (Narkowicz 2015 fit) then the sRGB transfer curve, as 8-bit."""
    x = np.nan_to_num(radiance[..., :3] * exposure, nan=0.0, posinf=1e4, neginf=0.0)
    x = np.clip(x, 0.0, None)
    srgb = linear_to_srgb(aces_filmic(x))
    return (srgb * 255.0 + 0.5).astype(np.uint8)


def write_png(path: Path, rgb8: np.ndarray) -> None:
    tmp = _atomic_target(path)
    try:
        Image.fromarray(rgb8).save(tmp, format="PNG")
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
