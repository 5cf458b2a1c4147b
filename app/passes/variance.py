"""Variance estimate (compute) that guides the a-trous filter: SVGF's moments or the
document's estimate from T."""

from __future__ import annotations

import moderngl

from app.gl.shaders import ProgramCache
from app.passes.base import FrameState, Pass, Resource, TexturePool, groups, set_uniforms
from app.passes.signal import signal_defines, signal_inputs, signal_units
from app.settings import RenderSettings
from app.shared import VARIANCE_SOURCES


class VariancePass(Pass):
    name = "variance"

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache,
                 settings: RenderSettings, source: str = "T_temporal",
                 target: str = "variance") -> None:
        enc, prec = settings.encoding, settings.precision
        self.encoding = enc
        self.source, self.target = source, target
        self.outputs = {target: Resource("r32f", "luminance variance, squared units: fp16 "
                                         "overflows for bright light")}
        self.inputs = {**signal_inputs(source, enc, prec), "moments": "rg32f",
                       "history_length": "r32f", "linear_depth": "rg32f",
                       "normal_geometric": "rgba16f", "position": "rgba32f"}
        self.ctx = ctx
        self.shader = programs.compute("variance/variance_estimate.comp", {
            **signal_defines(enc, prec, settings.projection),
            "VARIANCE_SOURCE": VARIANCE_SOURCES.index(settings.variance)})
        self._uniforms = {"u_sigma_n": settings.sigma_n, "u_sigma_z": settings.sigma_z}

    def run(self, pool: TexturePool, frame: FrameState) -> None:
        set_uniforms(self.shader, self._uniforms)
        pool.use_textures(*signal_units(self.source, self.encoding), "moments",
                          "history_length", "linear_depth", "normal_geometric", "position")
        pool[self.target].bind_to_image(0, read=False, write=True)
        self.shader.run(*groups(pool.size))
        self.ctx.memory_barrier()
