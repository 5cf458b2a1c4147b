"""Run one pass on chosen input images (GL row order) and read its outputs back."""

from __future__ import annotations

from collections.abc import Mapping

import moderngl
import numpy as np

from app import packing
from app.camera import camera_state
from app.passes.base import FORMATS, FrameState, Pass, TexturePool
from app.passes.gbuffer import OCTAHEDRAL_NORMALS
from app.passes.temporal import ENCODED_MOMENTS


def fill(pool: TexturePool, name: str, image: np.ndarray) -> None:
    """A normal target from unit vectors (H, W, 3+) as the G-buffer encodes them, the
    moments from (E[l], E[l^2]) as the temporal pass does."""
    if name in OCTAHEDRAL_NORMALS:
        image = packing.normal_texels(image[..., :3])
    elif name in ENCODED_MOMENTS:
        image = packing.moments_texels(image[..., :2])
    texture = pool[name]
    components, dtype = FORMATS[pool.formats[name]]
    data = np.zeros((*image.shape[:2], components))
    data[..., :image.shape[-1]] = image
    texture.write(data.astype(np.float16 if dtype == "f2" else np.float32).tobytes())


def read(pool: TexturePool, name: str) -> np.ndarray:
    texture = pool[name]
    dtype = np.float16 if texture.dtype == "f2" else np.float32
    w, h = texture.size
    image = np.frombuffer(texture.read(), dtype).astype(np.float64).reshape(h, w, -1)
    if name in OCTAHEDRAL_NORMALS:
        return packing.decode_normal_texels(image).astype(np.float64)
    return packing.decode_moments(image[..., :2]) if name in ENCODED_MOMENTS else image


def allocate(ctx: moderngl.Context, size: tuple[int, int], *passes: Pass) -> TexturePool:
    pool = TexturePool(ctx, size)
    for p in passes:  # at their declared sizes first, then the inputs no pass here writes
        for name, resource in {**p.outputs, **p.history}.items():
            pool.allocate(name, resource.format, scale=resource.scale)
    for p in passes:
        for name, fmt in p.inputs.items():
            pool.allocate(name, fmt, scale=pool.scales.get(name, 1))
    return pool


def run(pool: TexturePool, p: Pass, images: Mapping[str, np.ndarray]) -> None:
    for name, image in images.items():
        fill(pool, name, image)
    view = camera_state(np.array([0.0, 0.0, 1.0]), np.zeros(3), np.array([0.0, 1.0, 0.0]),
                        45.0, 1.0, 0.1, 10.0)
    p.run(pool, FrameState(0, 0.0, 0.0, view, None))
