"""One pipeline for every front end: the frame is a short list of passes chosen by the scene."""

from __future__ import annotations

import dataclasses
import time as wallclock
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import moderngl
import numpy as np

from app import packing
from app.camera import CameraState, camera_state, jittered, pixel_jitter
from app.features import PassSpec, PlanError, default_jitter, plan_frame
from app.gl.shaders import ProgramCache
from app.gpu_scene import GpuScene
from app.passes.accumulate import AccumulatePass
from app.passes.atrous import AtrousStep
from app.passes.base import (
    FrameState,
    GpuTimers,
    Pass,
    RunningStat,
    TexturePool,
    scaled_size,
    texture_bytes,
)
from app.passes.gbuffer import OCTAHEDRAL_NORMALS, GBufferPass
from app.passes.gradient import GradientPass
from app.passes.lifetimes import aliases
from app.passes.lighting import LightingPass, SampleBudgetError, auto_exposure
from app.passes.project import ProjectPass
from app.passes.resolve import ResolvePass
from app.passes.temporal import ENCODED_MOMENTS, TemporalPass
from app.passes.variance import VariancePass
from app.scene import Scene
from app.settings import RenderSettings

# Textures that layers() reads whatever the frame (besides the T signal it holds), and
# the signals of the denoiser's stage layers (stage_layers).
BASE_LAYER_TEXTURES = ("beauty", "irradiance", "albedo", "normal_shading", "normal_geometric",
                       "position", "edges", "motion")
STAGE_SIGNALS = ("T_noisy", "T_temporal")


class RenderError(RuntimeError):
    """The renderer cannot do what was asked; one line naming the argument."""


# The most the frame's textures may take unless the caller allows more (--max-memory).
DEFAULT_MAX_MEMORY = 4 * 2**30


@dataclass
class FrameStats:
    wall_ms: RunningStat  # bounded: the last frames' wall times, for a running median
    rays: int


class Renderer:
    def __init__(self, ctx: moderngl.Context, scene: Scene, settings: RenderSettings,
                 accumulate: bool = False, interactive: bool = False,
                 jitter: bool | None = None, max_memory: int = DEFAULT_MAX_MEMORY,
                 stage_layers: bool = True, keep: Iterable[str] = ()) -> None:
        """interactive: the camera may move at any time (the viewer), so motion vectors
        are always computed. jitter: each frame samples its own point of every pixel (a box
        filter over frames); by default only where frames are averaged and the encoding is
        rgb (features.default_jitter); the denoised path samples pixel centres. max_memory:
        bytes the frame's textures may take (estimated from the passes' declared formats
        before anything is allocated). stage_layers: layers() has the denoiser's stages
        (noisy, temporal, variance, history length), whose textures then live to the frame's
        end; without, a later pass may reuse their memory (app/passes/lifetimes.py). keep:
        other textures the caller reads after the frame (a pass's intermediate)."""
        self.max_memory = max_memory
        self.stage_layers = stage_layers
        self._keep = frozenset(keep)
        self.ctx = ctx
        self.scene = scene
        self.accumulate = accumulate
        self._jitter_asked = jitter
        self.interactive = interactive
        self.programs = ProgramCache(ctx)
        self.gpu_scene = GpuScene(ctx, scene)
        self.passes: list[Pass] = []
        self._projections: dict[str, ProjectPass] = {}  # on demand, by signal: layers()
        self.pool: TexturePool | None = None
        self.frame_index = 0
        self.stats = FrameStats(RunningStat(), 0)
        self.configure(settings)

    def configure(self, settings: RenderSettings) -> None:
        """(Re)build the frame for new settings; the scene and compiled programs are kept,
        history starts over."""
        size = (settings.width, settings.height)
        _check_size(self.ctx, size)
        try:
            jitter = (default_jitter(settings, self.accumulate) if self._jitter_asked is None
                      else self._jitter_asked)
            plan = plan_frame(self.scene, settings, self.accumulate, self.interactive, jitter)
        except PlanError as exc:
            raise RenderError(str(exc)) from None
        self._release_frame()
        self.settings, self.size, self.plan, self.jitter = settings, size, plan, jitter
        self.exposure = settings.exposure or auto_exposure(self.scene)
        self.pool = TexturePool(self.ctx, self.size)
        self.passes = self._build_passes()
        self._allocate_and_check()
        self.timers = GpuTimers(self.ctx)
        self._previous: tuple[float, CameraState] | None = None

    def _release_frame(self) -> None:
        for p in [*self.passes, *self._projections.values()]:
            p.release()
        self._projections = {}
        if self.pool is not None:
            self.pool.release()

    def _build_passes(self) -> list[Pass]:
        """The plan's passes, in order, each built from its spec."""
        build = self._constructors()
        passes = []
        for spec in self.plan.passes:
            p = build[spec.kind](spec)
            p.name = spec.name  # GPU timers and --explain use the plan's name
            passes.append(p)
        self.lighting = next((p for p in passes if isinstance(p, LightingPass)), None)
        return passes

    def _constructors(self) -> dict[str, Callable[[PassSpec], Pass]]:
        """Pass kind -> its constructor: the spec says what the plan decided (signals,
        parameters); settings, the scene and the exposure are the frame's."""
        ctx, programs, s = self.ctx, self.programs, self.settings
        scene, exposure = self.gpu_scene, self.exposure
        return {
            "gbuffer": lambda p: GBufferPass(ctx, programs, scene, p.params["motion_vectors"]),
            "lighting": lambda p: LightingPass(ctx, programs, scene, p.params["defines"], s,
                                               exposure, target=p.target),
            "accumulate": lambda p: AccumulatePass(ctx, programs, s.encoding, s.precision,
                                                   p.source, p.target),
            "gradient": lambda p: GradientPass(ctx, programs, s.precision),
            "temporal": lambda p: TemporalPass(ctx, programs, s, p.history_source, p.source,
                                               p.target),
            "variance": lambda p: VariancePass(ctx, programs, s, p.source, p.variance_target),
            "atrous": lambda p: AtrousStep(ctx, programs, s, p.params["iteration"], p.source,
                                           p.target, p.variance_source, p.variance_target),
            "resolve": lambda p: ResolvePass(ctx, programs, p.source,
                                             p.params["source_precision"], s, scene, exposure,
                                             p.params["running_mean"]),
        }

    @property
    def t_source(self) -> str | None:
        """The signal the EXR's T layers hold (None: no stochastic light)."""
        return self.plan.signal_source

    def kept(self) -> set[str]:
        """The textures the host reads after the frame (layers()): they live to its end."""
        signal = [] if self.t_source is None else [f"{self.t_source}.{part}"
                                                   for part in ("v_I", "CoCg")]
        kept = {*BASE_LAYER_TEXTURES, *signal, *self._keep}
        if self.stage_layers:
            kept |= {f"{name}.{part}" for name in STAGE_SIGNALS for part in ("v_I", "CoCg")}
            kept |= {"variance", "history_length"}
        return kept

    def _allocate_and_check(self) -> None:
        """Allocate every declared output, aliased where lifetimes allow; every input must
        have a producer of its format."""
        # History is last frame's: any pass may read it, before the pass that keeps it too.
        produced = {name: r.format for p in self.passes for name, r in p.history.items()}
        alias = aliases(self.passes, self.kept())
        _check_memory(self.passes, alias, self.size, self.max_memory)
        try:
            for p in self.passes:
                for name, fmt in p.inputs.items():
                    if produced.get(name) != fmt:
                        raise RuntimeError(f"pass {p.name}: input {name} ({fmt}) has no producer "
                                           f"(have {produced.get(name)})")
                for name, resource in {**p.outputs, **p.history}.items():
                    self.pool.allocate(name, resource.format, alias.get(name), resource.scale)
                    produced[name] = resource.format
        except moderngl.Error as exc:
            raise RenderError(f"--size {self.size[0]}x{self.size[1]}: the GL implementation "
                              f"cannot allocate the frame's textures ({exc})") from None

    def resize(self, width: int, height: int) -> None:
        """New image size: every texture is reallocated and history starts over."""
        _check_size(self.ctx, (width, height))
        for p in self.passes:
            p.on_resize()
        self.pool.release()
        self.size = (width, height)
        self.settings = dataclasses.replace(self.settings, width=width, height=height)
        self.pool = TexturePool(self.ctx, self.size)
        self._allocate_and_check()
        self.reset_history()

    def reset_history(self) -> None:
        """A camera cut: the next frame starts every pixel's history over, and the renderer
        then renders exactly as a fresh one (the bench's warm-up relies on it): the RNG
        stream (frame index), the gradient pixels' choice and the running mean restart
        too."""
        self._previous = None
        self.frame_index = 0
        for p in self.passes:
            p.on_reset()

    def camera_at(self, time: float) -> CameraState:
        cam = self.scene.camera
        position, target = cam.at(time)
        return camera_state(position, target, cam.up, cam.fov_y_deg,
                            self.size[0] / self.size[1], cam.near, cam.far)

    def render(self, time: float, view: CameraState | None = None) -> None:
        """Render one frame at animation time `time` (seconds), from the scene's camera or
        from `view` (the viewer's)."""
        start = wallclock.perf_counter()
        view = view or self.camera_at(time)
        previous_time, previous_view = self._previous or (time, None)
        frame = FrameState(self.frame_index, time, previous_time, view, previous_view)
        if self.jitter:
            # Both views move by this frame's offset: motion vectors stay the scene's.
            offset = pixel_jitter(self.frame_index, self.settings.seed)
            frame.view = jittered(view, offset, self.size)
            if previous_view is not None:
                frame.previous_view = jittered(previous_view, offset, self.size)
        for p in self.passes:
            p.begin_frame(self.pool, reset=previous_view is None)
        try:
            for p in self.passes:
                with self.timers.measure(p.name):
                    p.run(self.pool, frame)
        except SampleBudgetError as exc:
            raise RenderError(str(exc)) from None
        self.ctx.finish()
        self.timers.collect()
        if self.lighting is not None:
            self.stats.rays += self.lighting.collect_rays()
        self.stats.wall_ms.append((wallclock.perf_counter() - start) * 1e3)
        self._previous = (time, view)
        self.frame_index += 1

    def run(self, frames: int, time: float | None = None,
            on_frame: Callable[[int], object] | None = None) -> None:
        """Render `frames` frames: at frame_index / fps, or all at `time` (accumulation).
        on_frame(index) runs after each."""
        for index in range(frames):
            self.render(time if time is not None else index / self.settings.fps)
            if on_frame is not None:
                on_frame(index)

    def read(self, name: str) -> np.ndarray:
        """A pool texture as a float32 (H, W, C) array, top row first, its packing undone
        (app/packing.py): a normal target as its unit vectors (H, W, 3), -z where no
        surface; the moments as (E[l], E[l^2]); a variance as the variance."""
        texture = self.pool[name]
        dtype = np.float16 if texture.dtype == "f2" else np.float32
        data = np.frombuffer(texture.read(), dtype).astype(np.float32)
        w, h = texture.size
        image = data.reshape(h, w, texture.components)[::-1]
        if name in OCTAHEDRAL_NORMALS:
            return packing.decode_normal_texels(image)
        if name in ENCODED_MOMENTS:
            return packing.decode_moments(image).astype(np.float32)
        if name in self._variances():
            return packing.decode_variance(image, self.settings.precision)
        return image

    def _variances(self) -> set[str]:
        """The textures holding a luminance variance: the variance pass's, the a-trous'."""
        return ({p.target for p in self.passes if isinstance(p, VariancePass)}
                | {p.variance_target for p in self.passes if isinstance(p, AtrousStep)})

    def _signal(self, name: str | None) -> tuple[np.ndarray, np.ndarray]:
        """A signal's v_I and CoCg in physical units (pre-exposure divided out)."""
        h, w = self.size[1], self.size[0]
        if name is None:
            return np.zeros((h, w, 4), np.float32), np.zeros((h, w, 2), np.float32)
        v_I = self.read(f"{name}.v_I") / self.exposure
        cocg = f"{name}.CoCg"
        CoCg = (self.read(cocg) / self.exposure if cocg in self.pool
                else np.zeros((h, w, 2), np.float32))
        return v_I, CoCg

    def layers(self) -> dict[str, tuple[np.ndarray, tuple[str, ...] | None]]:
        """Every layer the EXR holds, float32 (H, W, C), top row first."""
        read = self.read
        v_I, CoCg = self._signal(self.t_source)
        position = read("position")
        surface = position[..., 3:4] > 0.0  # the normals' layers are 0 elsewhere, as before
        layers: dict[str, tuple[np.ndarray, tuple[str, ...] | None]] = {
            "beauty": (read("beauty")[..., :3], None),
            "T.v_I": (v_I, ("X", "Y", "Z", "W")),
            "T.CoCg": (CoCg, ("Co", "Cg")),
            "irradiance": (self.irradiance(), None),
            "albedo": (read("albedo")[..., :3], None),
            "normal": (read("normal_shading") * surface, ("X", "Y", "Z")),
            "normal_geometric": (read("normal_geometric") * surface, ("X", "Y", "Z")),
            "position": (position[..., :3], ("X", "Y", "Z")),
            "depth": (packing.edge_depths(read("edges"))[..., None], ("Z",)),
            # GL keeps y up; the layer is in the EXR's row order (y down), so that this
            # frame's pixel (x, y) saw last frame at (x + 0.5 + X, y + 0.5 + Y)
            "motion": (read("motion") * np.array([1.0, -1.0], np.float32), None),
            "mesh_id": (position[..., 3:4] - 1.0, None),  # -1 where no surface
        }
        # Stages of the denoiser, as irradiance on the shading normal.
        stages = {"noisy": "T_noisy", "temporal": "T_temporal", "denoised": self.t_source}
        if self.plan.has("temporal") and self.stage_layers:
            for layer, name in stages.items():
                layers[layer] = (self.project_signal(name), None)
            layers["variance"] = (read("variance"), None)
            layers["history_length"] = (read("history_length"), None)
        return layers

    def irradiance(self) -> np.ndarray:
        """The last frame's demodulated lighting, (H, W, 3) float32 in physical units, top
        row first, 0 where no surface: the resolve's running mean where it keeps one, else
        the projection of the signal it resolved (the resolve's, run now)."""
        if "irradiance" in self.pool:
            return self.read("irradiance")[..., :3]
        h, w = self.size[1], self.size[0]
        if self.t_source is None:
            return np.zeros((h, w, 3), np.float32)
        covered = self.read("position")[..., 3:4] > 0.0
        return np.where(covered, self.project_signal(self.t_source), 0.0).astype(np.float32)

    def project_signal(self, name: str) -> np.ndarray:
        """A signal of the last frame (T_noisy, T_temporal, ...) as irradiance on the shading
        normal, (H, W, 3) float32 in physical units, top row first: the projection pass
        runs now, on the GPU, with the resolve's projection (not every frame)."""
        if name not in self._projections:
            fp32 = self.pool.formats[f"{name}.v_I"] == "rgba32f"
            self._projections[name] = ProjectPass(self.ctx, self.programs, self.settings,
                                                  self.exposure, name,
                                                  "fp32" if fp32 else "fp16")
        projection = self._projections[name]
        for output, resource in projection.outputs.items():
            self.pool.allocate(output, resource.format)  # once per pool (size)
        projection.run(self.pool)
        return self.read(projection.target)[..., :3]

    def release(self) -> None:
        self._release_frame()
        self.gpu_scene.release()
        self.programs.release()
        self.timers.release()


def _check_size(ctx: moderngl.Context, size: tuple[int, int]) -> None:
    """Each side within GL_MAX_TEXTURE_SIZE and GL_MAX_FRAMEBUFFER_WIDTH/HEIGHT."""
    info = ctx.info
    texture = int(info["GL_MAX_TEXTURE_SIZE"])
    limits = (min(texture, int(info.get("GL_MAX_FRAMEBUFFER_WIDTH", texture))),
              min(texture, int(info.get("GL_MAX_FRAMEBUFFER_HEIGHT", texture))))
    w, h = size
    if not (1 <= w <= limits[0] and 1 <= h <= limits[1]):
        raise RenderError(f"--size {w}x{h}: at most {limits[0]}x{limits[1]} on this GL "
                          "implementation (GL_MAX_TEXTURE_SIZE, GL_MAX_FRAMEBUFFER_WIDTH/HEIGHT)")


def _check_memory(passes: list[Pass], alias: dict[str, str], size: tuple[int, int],
                  limit: int) -> None:
    """Refuse a frame whose declared textures (outputs and history, those that alias
    another counted once) would take more than `limit` bytes."""
    resources = {name: resource for p in passes
                 for name, resource in {**p.outputs, **p.history}.items() if name not in alias}
    estimate = sum(texture_bytes(r.format, scaled_size(size, r.scale))
                   for r in resources.values())
    if estimate > limit:
        raise RenderError(f"--size {size[0]}x{size[1]}: the frame's textures would take "
                          f"{_bytes_text(estimate)}, over the limit of {_bytes_text(limit)} "
                          "(--max-memory raises it)")


def _bytes_text(count: int) -> str:
    return f"{count / 2**30:.2f} GiB" if count >= 2**30 else f"{count / 2**20:.1f} MiB"
