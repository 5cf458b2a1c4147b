"""One pipeline for every front end: the frame is a short list of passes chosen by the scene."""

from __future__ import annotations

import time as wallclock
from collections.abc import Callable
from dataclasses import dataclass

import moderngl
import numpy as np

from app.camera import CameraState, camera_state
from app.features import Plan, plan_frame
from app.gl.shaders import ProgramCache
from app.gpu_scene import GpuScene
from app.passes.accumulate import AccumulatePass
from app.passes.base import FrameState, GpuTimers, Pass, TexturePool
from app.passes.gbuffer import GBufferPass
from app.passes.lighting import LightingPass, auto_exposure, t_formats
from app.passes.resolve import ResolvePass
from app.scene import Scene
from app.settings import RenderSettings


class RenderError(RuntimeError):
    """The renderer cannot do what was asked; one line naming the argument."""


@dataclass
class FrameStats:
    wall_ms: list[float]
    rays: int


class Renderer:
    def __init__(self, ctx: moderngl.Context, scene: Scene, settings: RenderSettings,
                 accumulate: bool = False) -> None:
        self.ctx = ctx
        self.scene = scene
        self.settings = settings
        self.size = (settings.width, settings.height)
        _check_size(ctx, self.size)
        self.plan: Plan = plan_frame(scene, settings, accumulate)
        self.programs = ProgramCache(ctx)
        self.gpu_scene = GpuScene(ctx, scene)
        self.exposure = settings.exposure or auto_exposure(scene)
        self.pool = TexturePool(ctx, self.size)
        self.lighting: LightingPass | None = None
        self.passes = self._build_passes(accumulate)
        self._allocate_and_check()
        self.timers = GpuTimers(ctx)
        self.frame_index = 0
        self._previous: tuple[float, CameraState] | None = None
        self.stats = FrameStats([], 0)

    def _build_passes(self, accumulate: bool) -> list[Pass]:
        s, plan = self.settings, self.plan
        passes: list[Pass] = [GBufferPass(self.ctx, self.programs, self.gpu_scene,
                                          plan.motion_vectors)]
        t_source, t_fmt = None, t_formats(s.precision)
        if plan.stochastic:
            self.lighting = LightingPass(self.ctx, self.programs, self.gpu_scene,
                                         plan.lighting_defines, s.precision, s.seed,
                                         self.exposure)
            passes.append(self.lighting)
            t_source = "T_noisy"
            if accumulate:
                passes.append(AccumulatePass(self.ctx, self.programs, s.precision))
                t_source, t_fmt = "T_mean", t_formats("fp32")
        self.t_source = t_source  # the T that the resolve projects: T_noisy, T_mean or None
        passes.append(ResolvePass(self.ctx, self.programs, t_source, t_fmt,
                                  s.projection, self.gpu_scene, self.exposure))
        return passes

    def _allocate_and_check(self) -> None:
        """Allocate every declared output; every input must have a producer of its format."""
        produced: dict[str, str] = {}
        try:
            for p in self.passes:
                for name, fmt in p.inputs.items():
                    if produced.get(name) != fmt:
                        raise RuntimeError(f"pass {p.name}: input {name} ({fmt}) has no producer "
                                           f"(have {produced.get(name)})")
                for name, resource in p.outputs.items():
                    self.pool.allocate(name, resource.format)
                    produced[name] = resource.format
        except moderngl.Error as exc:
            raise RenderError(f"--size {self.size[0]}x{self.size[1]}: the GL implementation "
                              f"cannot allocate the frame's textures ({exc})") from None

    def camera_at(self, time: float) -> CameraState:
        cam = self.scene.camera
        position, target = cam.at(time)
        return camera_state(position, target, cam.up, cam.fov_y_deg,
                            self.size[0] / self.size[1], cam.near, cam.far)

    def render(self, time: float) -> None:
        """Render one frame at animation time `time` (seconds)."""
        start = wallclock.perf_counter()
        view = self.camera_at(time)
        previous_time, previous_view = self._previous or (time, None)
        frame = FrameState(self.frame_index, time, previous_time, view, previous_view)
        for p in self.passes:
            with self.timers.measure(p.name):
                p.run(self.pool, frame)
        self.ctx.finish()
        self.timers.collect()
        if self.lighting is not None:
            self.stats.rays += self.lighting.collect_rays()
        self.stats.wall_ms.append((wallclock.perf_counter() - start) * 1e3)
        self._previous = (time, view)
        self.frame_index += 1

    def run(self, frames: int, time: float | None = None,
            on_frame: Callable[[int], object] | None = None) -> None:
        """Render `frames` frames: at frame_index / fps, or all at `time` (accumulation)."""
        for index in range(frames):
            self.render(time if time is not None else index / self.settings.fps)
            if on_frame is not None:
                on_frame(1)

    def read(self, name: str) -> np.ndarray:
        """A pool texture as a float32 (H, W, C) array, top row first."""
        texture = self.pool[name]
        dtype = np.float16 if texture.dtype == "f2" else np.float32
        data = np.frombuffer(texture.read(), dtype).astype(np.float32)
        w, h = self.size
        return data.reshape(h, w, texture.components)[::-1]

    def layers(self) -> dict[str, tuple[np.ndarray, tuple[str, ...] | None]]:
        """Every layer the EXR holds; T in physical units (pre-exposure divided out)."""
        read = self.read
        h, w = self.size[1], self.size[0]
        t_source = self.t_source
        if t_source is not None:
            v_I = read(f"{t_source}.v_I") / self.exposure
            CoCg = read(f"{t_source}.CoCg") / self.exposure
        else:
            v_I, CoCg = np.zeros((h, w, 4), np.float32), np.zeros((h, w, 2), np.float32)
        position = read("position")
        return {
            "beauty": (read("beauty")[..., :3], None),
            "T.v_I": (v_I, ("X", "Y", "Z", "W")),
            "T.CoCg": (CoCg, ("Co", "Cg")),
            "irradiance": (read("irradiance")[..., :3], None),
            "albedo": (read("albedo")[..., :3], None),
            "normal": (read("normal_shading")[..., :3], ("X", "Y", "Z")),
            "normal_geometric": (read("normal_geometric")[..., :3], ("X", "Y", "Z")),
            "position": (position[..., :3], ("X", "Y", "Z")),
            "depth": (read("linear_depth")[..., :1], None),
            "motion": (read("motion"), None),
            "mesh_id": (position[..., 3:4] - 1.0, ("id",)),  # -1 where no surface
        }

    def release(self) -> None:
        for p in self.passes:
            p.release()
        self.pool.release()
        self.gpu_scene.release()
        self.programs.release()
        self.timers.release()


def _check_size(ctx: moderngl.Context, size: tuple[int, int]) -> None:
    limit = int(ctx.info["GL_MAX_TEXTURE_SIZE"])
    w, h = size
    if w < 1 or h < 1 or w > limit or h > limit:
        raise RenderError(f"--size {w}x{h}: each side must be between 1 and {limit} "
                          "(GL_MAX_TEXTURE_SIZE of this GL implementation)")
