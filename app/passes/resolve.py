"""Resolve pass (compute): T projected on the shading normal, times albedo, plus emission."""

from __future__ import annotations

import moderngl

from app.camera import gl_matrix
from app.gl.shaders import ProgramCache
from app.gpu_scene import GpuScene
from app.passes.base import FrameState, Pass, Resource, TexturePool, groups, set_uniforms
from app.passes.signal import signal_defines, signal_inputs, signal_units
from app.settings import RenderSettings

_GBUFFER = ("position", "normal_geometric", "normal_shading", "albedo", "emission")


class ResolvePass(Pass):
    name = "resolve"
    outputs = {
        "beauty": Resource("rgba32f", "final linear radiance, written to the EXR as is"),
        "irradiance": Resource("rgba32f", "demodulated lighting, for error metrics"),
    }

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache, t_source: str | None,
                 source_precision: str, settings: RenderSettings, scene: GpuScene,
                 exposure: float) -> None:
        """t_source: the signal to project ("T_noisy", "T_mean", ...), None if no light."""
        self.ctx = ctx
        self.t_source = t_source
        self.encoding = settings.encoding
        self.inputs = {"position": "rgba32f", "normal_geometric": "rgba16f",
                       "normal_shading": "rgba16f", "albedo": "rgba16f", "emission": "rgba16f"}
        if t_source is not None:
            self.inputs |= signal_inputs(t_source, settings.encoding, source_precision)
        self.shader = programs.compute("resolve/resolve.comp", {
            **signal_defines(settings.encoding, source_precision, settings.projection),
            "STOCHASTIC": int(t_source is not None), "HAS_SKY": int(scene.scene.sky is not None)})
        self._uniforms = {"u_inverse_exposure": 1.0 / exposure, **scene.sky_uniforms()}

    def run(self, pool: TexturePool, frame: FrameState) -> None:
        signal = (signal_units(self.t_source, self.encoding) if self.t_source is not None
                  else (None, None))
        pool.use_textures(*signal, *_GBUFFER)
        set_uniforms(self.shader, self._uniforms)
        if "u_inverse_view_projection" in self.shader:
            self.shader["u_inverse_view_projection"].write(
                gl_matrix(frame.view.inverse_view_projection))
        pool["beauty"].bind_to_image(0, read=False, write=True)
        pool["irradiance"].bind_to_image(1, read=False, write=True)
        self.shader.run(*groups(pool.size))
        self.ctx.memory_barrier()
