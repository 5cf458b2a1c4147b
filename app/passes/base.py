"""What every pass shares: declared resources, a texture pool, binding by name, strict
uniforms, GPU timers, dispatch sizes."""

from __future__ import annotations

import ast
import operator
from collections import deque
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field

import moderngl
import numpy as np

from app.camera import CameraState
from app.shared import WORKGROUP_SIZE

# Texture formats by name: (components, moderngl dtype): the dtype the host reads them as.
FORMATS: dict[str, tuple[int, str]] = {
    "rgba32f": (4, "f4"), "rgba16f": (4, "f2"), "rg32f": (2, "f4"), "rg16f": (2, "f2"),
    "r32f": (1, "f4"), "r16f": (1, "f2"), "rgb10_a2": (4, "f4"), "rg16": (2, "f4"),
    "r11f_g11f_b10f": (3, "f4"), "depth": (1, "depth"),
}
# Formats whose GL internal format is not the one moderngl derives from the dtype, and
# their bytes per texel: 10-bit unsigned normalised RGB in 32 bits, two 16-bit unsigned
# normalised values, three small floats in 32 bits (all read as float32).
INTERNAL_FORMATS = {"rgb10_a2": 0x8059, "rg16": 0x822C,  # GL_RGB10_A2, GL_RG16,
                    "r11f_g11f_b10f": 0x8C3A}  # GL_R11F_G11F_B10F
PACKED_BYTES = {"rgb10_a2": 4, "rg16": 4, "r11f_g11f_b10f": 4}
WORKGROUP = WORKGROUP_SIZE  # compute passes' local_size, square (app/shared.py)


@dataclass(frozen=True)
class Resource:
    """A per-frame texture a pass writes: its format and why that format, and its size:
    `scale` 1 is the frame's, n a grid of ceil(size / n) texels each way (A-SVGF's strata)."""

    format: str
    reason: str
    scale: int = 1


def scaled_size(size: tuple[int, int], scale: int) -> tuple[int, int]:
    """The size of a texture of `scale` (Resource) in a frame of `size`."""
    return -(-size[0] // scale), -(-size[1] // scale)


@dataclass
class TexturePool:
    """Named textures of the frame's size (or a coarser grid of it, Resource.scale);
    passes look inputs up by name. A name may alias an earlier one of its format and scale
    (app/passes/lifetimes.py): it is backed by that name's texture, and follows it through
    swaps."""

    ctx: moderngl.Context
    size: tuple[int, int]
    textures: dict[str, moderngl.Texture] = field(default_factory=dict)  # own memory
    formats: dict[str, str] = field(default_factory=dict)  # every name, aliases too
    aliases: dict[str, str] = field(default_factory=dict)  # name -> the name it borrows
    scales: dict[str, int] = field(default_factory=dict)  # every name's Resource.scale

    def allocate(self, name: str, fmt: str, alias_of: str | None = None,
                 scale: int = 1) -> moderngl.Texture:
        if name in self.formats:
            if (self.formats[name], self.scales[name]) != (fmt, scale):
                raise ValueError(f"texture {name}: declared as {self.formats[name]} (scale "
                                 f"{self.scales[name]}) and {fmt} (scale {scale})")
            return self[name]
        if alias_of is not None:
            if ((self.formats[alias_of], self.scales[alias_of]) != (fmt, scale)
                    or alias_of in self.aliases):
                raise ValueError(f"texture {name} ({fmt}, scale {scale}): cannot alias "
                                 f"{alias_of} ({self.formats[alias_of]}, scale "
                                 f"{self.scales[alias_of]})")
            self.aliases[name] = alias_of
            self.formats[name], self.scales[name] = fmt, scale
            return self[name]
        components, dtype = FORMATS[fmt]
        size = scaled_size(self.size, scale)
        if dtype == "depth":
            texture = self.ctx.depth_texture(size)
        else:
            texture = self.ctx.texture(size, components, dtype=dtype,
                                       internal_format=INTERNAL_FORMATS.get(fmt))
        texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        texture.repeat_x = texture.repeat_y = False
        self.textures[name] = texture
        self.formats[name], self.scales[name] = fmt, scale
        return texture

    def __getitem__(self, name: str) -> moderngl.Texture:
        return self.textures[self.aliases.get(name, name)]

    def __contains__(self, name: str) -> bool:
        return name in self.formats

    @property
    def names(self) -> list[str]:
        """Every texture name, aliases included."""
        return list(self.formats)

    def swap(self, a: str, b: str) -> None:
        """Ping-pong by swapping references, never by copying; the names that alias each
        follow it (their lifetimes never overlap theirs, in either texture)."""
        a, b = self.aliases.get(a, a), self.aliases.get(b, b)
        self.textures[a], self.textures[b] = self.textures[b], self.textures[a]

    def bytes_per_pixel(self, names: Iterable[str] | None = None) -> float:
        """Bytes per pixel of the memory behind `names` (default all), each texture once; a
        texture of scale n counts 1/n^2 of its texel's bytes (the rate of a large frame,
        where the grid's rounding up is negligible)."""
        owners = {self.aliases.get(n, n) for n in (self.names if names is None else names)}
        return sum(texture_bytes(self.formats[n], (1, 1)) / self.scales[n] ** 2
                   for n in owners)

    def release(self) -> None:
        for texture in self.textures.values():
            texture.release()
        self.textures.clear()
        self.formats.clear()
        self.aliases.clear()
        self.scales.clear()


GlProgram = moderngl.ComputeShader | moderngl.Program


class Pass:
    """A render pass. Subclasses set `name`, `inputs` (name -> format), `outputs`, and how
    their program reads and writes them: `samplers` (sampler uniform -> the input or history
    texture it reads) and `images` (image uniform -> the output it writes). `bind` gives
    each a unit of its own and sets the uniform by name; the shaders declare no binding.
    `compiled_out` (uniform -> condition on the program's defines) says which uniforms the
    pass sets that a permutation may compile out; any other missing uniform is an error."""

    name: str = ""
    inputs: Mapping[str, str] = {}
    outputs: Mapping[str, Resource] = {}
    history: Mapping[str, Resource] = {}  # kept between frames, allocated (zeroed) once
    # Textures (this pass's outputs or another's) whose content this pass reads next frame:
    # swapped into its history or accumulated in place. They are never aliased.
    carried: frozenset[str] = frozenset()
    # Output -> an input whose texture it may take (written in place): the pass reads that
    # input only at the texel it writes, before writing it. app/passes/lifetimes.py applies
    # it where nothing reads the input after this pass.
    in_place: Mapping[str, str] = {}
    samplers: Mapping[str, str] = {}
    # Sampler uniform -> a texture that is not the pool's (the scene's own, e.g. albedo
    # textures), bound beside `samplers`.
    scene_textures: Mapping[str, moderngl.Texture] = {}
    images: Mapping[str, str] = {}
    compiled_out: Mapping[str, str] = {}
    shader: GlProgram

    def sampled(self) -> list[tuple[GlProgram, set[str]]]:
        """Each program the pass runs, with the sampler uniforms it declares it reads."""
        return [(self.shader, set(self.samplers) | set(self.scene_textures))]

    def declare_reads(self, samplers: Mapping[str, str], inputs: Mapping[str, str]) -> None:
        """Set `samplers` and `inputs` to what self.shader's permutation reads: a sampler
        that `compiled_out` says the defines compile out is dropped, and with it the input
        only it reads."""
        self.samplers = compiled_in(self.shader, samplers, self.compiled_out)
        read = set(self.samplers.values())
        self.inputs = {t: fmt for t, fmt in inputs.items() if t in read}

    def bind(self, pool: TexturePool, program: GlProgram | None = None) -> None:
        """This pass's declared textures, bound by uniform name to `program` (default
        self.shader; a pass with two dispatches of one shader's permutations binds both)."""
        program = program or self.shader
        bind_samplers(program, {**{u: pool[t] for u, t in self.samplers.items()},
                                **self.scene_textures})
        bind_images(program, {u: pool[t] for u, t in self.images.items()})

    def begin_frame(self, pool: TexturePool, reset: bool) -> None:
        """Before any pass runs: turn last frame's outputs into history (swap references)."""

    def run(self, pool: TexturePool, frame: FrameState) -> None:
        raise NotImplementedError

    def on_resize(self) -> None:
        """The pool's textures are about to be replaced: drop what refers to them."""

    def on_reset(self) -> None:
        """History starts over (Renderer.reset_history): drop state kept across frames
        that begin_frame's reset does not (a running count)."""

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


class UniformError(RuntimeError):
    """A pass sets a uniform its program does not have (a rename, or a wrong permutation)."""


def _program_name(program: GlProgram) -> str:
    info = program.extra
    return ", ".join(f"shaders/{f}" for f in info.files) if info is not None else "a program"


def uniform(program: GlProgram, name: str) -> moderngl.Uniform:
    """The uniform `name` of `program`; an error if the program has none of that name."""
    if name not in program:
        raise UniformError(f"{_program_name(program)}: no active uniform {name} (renamed in "
                           "the shader, or unused there?)")
    return program[name]


def set_uniforms(program: GlProgram, values: Mapping[str, object],
                 compiled_out: Mapping[str, str] | None = None) -> None:
    """Set uniforms by name (bytes are written as they are: matrices). A name the program
    lacks is an error unless `compiled_out` says the program's defines compile it out."""
    for name, value in values.items():
        if name not in program and name in (compiled_out or {}):
            if condition_holds(compiled_out[name], program.extra.defines):
                continue
        target = uniform(program, name)
        if isinstance(value, bytes):
            target.write(value)
        else:
            target.value = value


def compiled_in(program: GlProgram, uniforms: Mapping[str, object],
                compiled_out: Mapping[str, str]) -> dict[str, object]:
    """The entries of `uniforms` whose uniform the program's defines do not compile out."""
    defines = program.extra.defines
    return {name: value for name, value in uniforms.items()
            if name not in compiled_out or not condition_holds(compiled_out[name], defines)}


def bind_samplers(program: GlProgram, textures: Mapping[str, moderngl.Texture]) -> None:
    """Texture units 0, 1, ... in the mapping's order, each sampler uniform set to its unit."""
    for unit, (name, texture) in enumerate(textures.items()):
        texture.use(unit)
        uniform(program, name).value = unit


def bind_images(program: GlProgram, textures: Mapping[str, moderngl.Texture]) -> None:
    """Image units 0, 1, ... likewise (bound read-write: the shader's qualifier restricts)."""
    for unit, (name, texture) in enumerate(textures.items()):
        texture.bind_to_image(unit, read=True, write=True)
        uniform(program, name).value = unit


_COMPARE = {ast.Eq: operator.eq, ast.NotEq: operator.ne, ast.Lt: operator.lt,
            ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge,
            ast.In: lambda a, b: a in b, ast.NotIn: lambda a, b: a not in b}


def condition_holds(condition: str, defines: Mapping[str, object]) -> bool:
    """Evaluate a condition on defines, written as in GLSL's #if but with Python's
    `and`/`or`/`not`/`in`: "HAS_SKY == 0", "DISPLAY_MODE not in (DISPLAY_MODE_SIGNAL,)"."""

    def value(node: ast.AST) -> object:
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.Name):
            if node.id not in defines:
                raise ValueError(f"condition {condition!r}: {node.id} is not a define")
            return defines[node.id]
        if isinstance(node, ast.Tuple):
            return tuple(value(e) for e in node.elts)
        if isinstance(node, ast.BoolOp):
            results = [bool(value(v)) for v in node.values]
            return all(results) if isinstance(node.op, ast.And) else any(results)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            return not value(node.operand)
        if isinstance(node, ast.Compare):
            left, ok = value(node.left), True
            for op, right_node in zip(node.ops, node.comparators, strict=True):
                right = value(right_node)
                ok = ok and _COMPARE[type(op)](left, right)
                left = right
            return ok
        raise ValueError(f"condition {condition!r}: cannot evaluate {ast.dump(node)}")

    return bool(value(ast.parse(condition, mode="eval").body))


def groups(size: tuple[int, int], block: int = 1) -> tuple[int, int]:
    """Workgroups that cover an image of `size`, odd sizes included, where each invocation
    covers `block` x `block` pixels."""
    cover = block * WORKGROUP
    return (size[0] + cover - 1) // cover, (size[1] + cover - 1) // cover


def texture_bytes(fmt: str, size: tuple[int, int]) -> int:
    """Bytes of one texture of format `fmt` (FORMATS) at `size`."""
    components, dtype = FORMATS[fmt]
    per_component = 4 if dtype in ("f4", "depth") else int(dtype[1:])
    return PACKED_BYTES.get(fmt, components * per_component) * size[0] * size[1]


# How many frames running statistics keep: a median over the last 256 frames.
WINDOW = 256


class RunningStat:
    """The last WINDOW values of a per-frame measurement (bounded however long the run):
    a list-like window with a median."""

    def __init__(self, window: int = WINDOW) -> None:
        self.values: deque[float] = deque(maxlen=window)
        self.count = 0  # values ever added

    def append(self, value: float) -> None:
        self.values.append(value)
        self.count += 1

    def clear(self) -> None:
        self.values.clear()
        self.count = 0

    def median(self, skip_first: bool = False) -> float:
        """The window's median; skip_first leaves out the run's first value (shader JIT)
        while it is still in the window and there are others."""
        values = list(self.values)
        if skip_first and self.count == len(values) and len(values) > 1:
            values = values[1:]
        return float(np.median(values)) if values else float("nan")

    def __len__(self) -> int:
        return len(self.values)

    def __iter__(self) -> Iterator[float]:
        return iter(self.values)

    def __getitem__(self, index):
        return list(self.values)[index]


def _nan_median(values: list[float]) -> float:
    """The median of the values that are numbers; NaN (without a warning) when none is."""
    numbers = [v for v in values if not np.isnan(v)]
    return float(np.median(numbers)) if numbers else float("nan")


class GpuTimers:
    """GL timer queries per pass, kept for the last WINDOW frames (milliseconds)."""

    # What some drivers (llvmpipe) report for a query whose result never became valid.
    _INVALID_NS = 2**32 - 1

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self._queries: dict[str, moderngl.Query] = {}
        self._used: list[str] = []
        self.frames: deque[dict[str, float]] = deque(maxlen=WINDOW)
        self.count = 0  # frames ever collected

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
        self.count += 1
        self._used.clear()

    def clear(self) -> None:
        """Start the statistics over (the next frame counts as a first frame)."""
        self.frames.clear()
        self.count = 0

    def median_ms(self, skip_warmup: bool = True) -> dict[str, float]:
        """Per pass, the median over the window's frames; the run's first frame (shader
        JIT, uploads) is left out while it is in the window and there are others."""
        frames = list(self.frames)
        if skip_warmup and self.count == len(frames) and len(frames) > 1:
            frames = frames[1:]
        names = dict.fromkeys(name for frame in frames for name in frame)
        return {name: _nan_median([f.get(name, np.nan) for f in frames]) for name in names}

    def release(self) -> None:
        self._queries.clear()  # moderngl queries are freed with their context
