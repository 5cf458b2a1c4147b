"""What every pass shares: declared resources, a texture pool, GPU timers, dispatch sizes."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import moderngl
import numpy as np

from app.camera import CameraState

# Texture formats by name: (components, moderngl dtype).
FORMATS: dict[str, tuple[int, str]] = {
    "rgba32f": (4, "f4"), "rgba16f": (4, "f2"), "rg32f": (2, "f4"), "rg16f": (2, "f2"),
    "r32f": (1, "f4"), "depth": (1, "depth"),
}
WORKGROUP = 8  # compute passes run 8x8 invocations per group (local_size in their shaders)


@dataclass(frozen=True)
class Resource:
    """A per-frame texture a pass writes: its format and why that format."""

    format: str
    reason: str


@dataclass
class TexturePool:
    """Named textures of one size; passes look inputs up by name."""

    ctx: moderngl.Context
    size: tuple[int, int]
    textures: dict[str, moderngl.Texture] = field(default_factory=dict)
    formats: dict[str, str] = field(default_factory=dict)

    def allocate(self, name: str, fmt: str) -> moderngl.Texture:
        if name in self.textures:
            if self.formats[name] != fmt:
                raise ValueError(f"texture {name}: declared as {self.formats[name]} and {fmt}")
            return self.textures[name]
        components, dtype = FORMATS[fmt]
        if dtype == "depth":
            texture = self.ctx.depth_texture(self.size)
        else:
            texture = self.ctx.texture(self.size, components, dtype=dtype)
        texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        texture.repeat_x = texture.repeat_y = False
        self.textures[name] = texture
        self.formats[name] = fmt
        return texture

    def __getitem__(self, name: str) -> moderngl.Texture:
        return self.textures[name]

    def use_textures(self, *names: str | None) -> None:
        """Bind inputs to texture units 0, 1, ... in order (shaders fix units by binding);
        None leaves a unit the permutation does not read."""
        for unit, name in enumerate(names):
            if name is not None:
                self.textures[name].use(unit)

    def swap(self, a: str, b: str) -> None:
        """Ping-pong by swapping references, never by copying."""
        self.textures[a], self.textures[b] = self.textures[b], self.textures[a]

    def release(self) -> None:
        for texture in self.textures.values():
            texture.release()
        self.textures.clear()


class Pass:
    """A render pass. Subclasses set `name`, `inputs` (name -> format) and `outputs`."""

    name: str = ""
    inputs: Mapping[str, str] = {}
    outputs: Mapping[str, Resource] = {}
    history: Mapping[str, Resource] = {}  # kept between frames, allocated (zeroed) once

    def begin_frame(self, pool: TexturePool, reset: bool) -> None:
        """Before any pass runs: turn last frame's outputs into history (swap references)."""

    def run(self, pool: TexturePool, frame: FrameState) -> None:
        raise NotImplementedError

    def on_resize(self) -> None:
        """The pool's textures are about to be replaced: drop what refers to them."""

    def release(self) -> None:
        """Free GL objects the pass owns (textures in the pool are freed by the pool)."""


@dataclass
class FrameState:
    """What changes per frame and is read by several passes."""

    index: int                   # frames rendered since the start (the RNG stream)
    time: float                  # animation time, seconds
    previous_time: float         # the previous frame's, for motion vectors
    view: CameraState
    previous_view: CameraState | None  # None on the first frame or after a cut


def set_uniforms(program: moderngl.ComputeShader | moderngl.Program,
                 values: Mapping[str, object]) -> None:
    """Set the uniforms a permutation uses; ones compiled out are skipped."""
    for name, value in values.items():
        if name in program:
            program[name].value = value


def groups(size: tuple[int, int]) -> tuple[int, int]:
    """Workgroups that cover an image of `size`, odd sizes included."""
    return (size[0] + WORKGROUP - 1) // WORKGROUP, (size[1] + WORKGROUP - 1) // WORKGROUP


class GpuTimers:
    """GL timer queries per pass, kept per frame (milliseconds)."""

    # What some drivers (llvmpipe) report for a query whose result never became valid.
    _INVALID_NS = 2**32 - 1

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self._queries: dict[str, moderngl.Query] = {}
        self._used: list[str] = []
        self.frames: list[dict[str, float]] = []

    def measure(self, name: str) -> moderngl.Query:
        if name not in self._queries:
            self._queries[name] = self.ctx.query(time=True)
        self._used.append(name)
        return self._queries[name]

    def collect(self) -> None:
        """Read the queries used this frame (waits for the GPU)."""
        frame = {}
        for name in self._used:
            elapsed = self._queries[name].elapsed
            frame[name] = float("nan") if elapsed >= self._INVALID_NS else elapsed / 1e6
        self.frames.append(frame)
        self._used.clear()

    def median_ms(self, skip_warmup: bool = True) -> dict[str, float]:
        """Per pass, the median over frames; the first frame (shader JIT, uploads) is left
        out when there are others."""
        frames = self.frames[1:] if skip_warmup and len(self.frames) > 1 else self.frames
        names = dict.fromkeys(name for frame in frames for name in frame)
        return {name: float(np.nanmedian([f.get(name, np.nan) for f in frames]))
                for name in names}

    def release(self) -> None:
        self._queries.clear()  # moderngl queries are freed with their context
