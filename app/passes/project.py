"""Projection pass (compute), on demand: a stored signal as irradiance on the shading normal.

Not part of the frame: the renderer runs it when the EXR's per-stage layers (noisy,
temporal, denoised) are read, so that they come from the renderer's own GLSL projection
(the one the resolve uses), not from the numpy mirror.
"""

from __future__ import annotations

import moderngl

from app.gl.shaders import ProgramCache
from app.passes.base import FrameState, Pass, Resource, TexturePool, groups, set_uniforms
from app.passes.signal import signal_defines, signal_inputs, signal_units
from app.settings import RenderSettings


class ProjectPass(Pass):
    name = "project"

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache, settings: RenderSettings,
                 exposure: float, source: str, source_precision: str,
                 target: str = "projected") -> None:
        """source: the signal to project; target: where the irradiance goes."""
        self.ctx = ctx
        self.encoding = settings.encoding
        self.source, self.target = source, target
        self.inputs = {**signal_inputs(source, settings.encoding, source_precision),
                       "normal_geometric": "rgba16f", "normal_shading": "rgba16f"}
        # fp32 as the resolve's irradiance: physical units (the pre-exposure divided out)
        # reach 1e5 under a sun, past fp16's 65504; the layer is written as float32.
        self.outputs = {target: Resource("rgba32f", f"{source} as irradiance on the shading "
                                         "normal, physical units")}
        self.shader = programs.compute("project/project_signal.comp", signal_defines(
            settings.encoding, source_precision, settings.projection))
        self._uniforms = {"u_inverse_exposure": 1.0 / exposure}

    def run(self, pool: TexturePool, frame: FrameState | None = None) -> None:
        set_uniforms(self.shader, self._uniforms)
        pool.use_textures(*signal_units(self.source, self.encoding), "normal_geometric",
                          "normal_shading")
        pool[self.target].bind_to_image(0, read=False, write=True)
        self.shader.run(*groups(pool.size))
        self.ctx.memory_barrier()
