"""Resolve pass (compute): T projected on the shading normal, times albedo, plus emission."""

from __future__ import annotations

import moderngl

from app.camera import gl_matrix
from app.gl.shaders import ProgramCache
from app.gpu_scene import GpuScene
from app.passes.base import FrameState, Pass, Resource, TexturePool, groups, set_uniforms
from app.passes.signal import (
    NO_GEOMETRIC_NORMAL,
    NO_SHADING_NORMAL,
    signal_defines,
    signal_inputs,
    signal_uniforms,
)
from app.settings import RenderSettings


class ResolvePass(Pass):
    name = "resolve"
    # Final linear radiance for the EXR and the display, in the precision of the signal it
    # resolves: a half signal's beauty is half (as EXR beauty layers usually are).
    BEAUTY = {"fp16": Resource("rgba16f", "final linear radiance, as precise as the fp16 "
                               "signal it resolves (a 2^-11 step); beyond 65504 clamped"),
              "fp32": Resource("rgba32f", "final linear radiance of an fp32 signal")}
    # The running mean adds 1/n of a frame: fp16 would lose the late frames' share.
    BEAUTY_MEAN = Resource("rgba32f", "the mean of each frame's final linear radiance "
                           "(--accumulate): fp32 keeps the late frames' 1/n share")
    # Only as a running mean: otherwise the signal's projection, computed when asked for.
    IRRADIANCE = Resource("rgba32f", "the mean of each frame's demodulated lighting (error "
                          "metrics, the EXR)")
    # What a permutation compiles out: the sky's ray needs the inverse matrix; without
    # stochastic light only position and emission are read; the normals only by the
    # projections that use them (rgb uses none, sh and the T projections but one Ng).
    compiled_out = {
        "u_inverse_view_projection": "HAS_SKY == 0",
        "u_weight": "RUNNING_MEAN == 0",
        "u_inverse_exposure": "STOCHASTIC == 0",
        "gb_albedo": "STOCHASTIC == 0",
        "gb_normal_shading": f"STOCHASTIC == 0 or {NO_SHADING_NORMAL}",
        "gb_normal_geometric": f"STOCHASTIC == 0 or {NO_GEOMETRIC_NORMAL}"}

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache, t_source: str | None,
                 source_precision: str, settings: RenderSettings, scene: GpuScene,
                 exposure: float, running_mean: bool = False) -> None:
        """t_source: the signal to project ("T_noisy", ...), None if no light.
        running_mean: beauty and irradiance are the mean of every frame's (--accumulate),
        each frame's projected on its own G-buffer."""
        self.ctx = ctx
        environment = scene.scene.sky is not None and scene.scene.sky.environment is not None
        self.shader = programs.compute("resolve/resolve.comp", {
            **signal_defines(settings.encoding, source_precision, chroma=settings.chroma,
                            projection=settings.projection,
                            sh_irradiance=settings.sh_irradiance),
            "STOCHASTIC": int(t_source is not None), "HAS_SKY": int(scene.scene.sky is not None),
            "HAS_ENVIRONMENT": int(environment),
            "RUNNING_MEAN": int(running_mean)})
        self.running_mean = running_mean
        self.outputs = ({"beauty": self.BEAUTY_MEAN, "irradiance": self.IRRADIANCE}
                        if running_mean else {"beauty": self.BEAUTY[source_precision]})
        self.images = {f"out_{name}": name for name in self.outputs}
        # A running mean reads the mean so far next frame.
        self.carried = frozenset(self.outputs if running_mean else ())
        self.frames = 0
        inputs = {"position": "rgba32f", "normal_geometric": "rg16",
                  "normal_shading": "rg16", "albedo": "rgb10_a2",
                  "emission": "r11f_g11f_b10f"}
        samplers = {f"gb_{name}": name for name in inputs}
        if t_source is not None:
            inputs |= signal_inputs(t_source, settings.encoding, source_precision)
            samplers |= signal_uniforms("in", t_source, settings.encoding)
        self.declare_reads(samplers, inputs)
        self._uniforms = {"u_inverse_exposure": 1.0 / exposure, **scene.sky_uniforms()}
        # Not a pool texture: background pixels show the environment.
        self.scene_textures = {"u_environment": scene.environment_texture()} if environment else {}

    def on_reset(self) -> None:
        self.frames = 0  # the running mean starts over (also after a resize)

    def run(self, pool: TexturePool, frame: FrameState) -> None:
        self.frames += 1
        set_uniforms(self.shader, {
            **self._uniforms, "u_weight": 1.0 / self.frames,
            "u_inverse_view_projection": gl_matrix(frame.view.inverse_view_projection)},
            self.compiled_out)
        self.bind(pool)
        self.shader.run(*groups(pool.size))
        self.ctx.memory_barrier()
