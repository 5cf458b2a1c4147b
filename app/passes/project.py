"""Projection pass (compute), on demand: a stored signal as irradiance on the shading normal.

Not part of the frame: the renderer runs it when the EXR's per-stage layers (noisy,
temporal, denoised) are read, so that they come from the renderer's own GLSL projection
(the one the resolve uses), not from the numpy mirror.
"""

from __future__ import annotations

import moderngl

from app.gl.shaders import ProgramCache
from app.passes.base import FrameState, Pass, Resource, TexturePool, groups, set_uniforms
from app.passes.signal import (
    NO_GEOMETRIC_NORMAL,
    NO_SHADING_NORMAL,
    signal_defines,
    signal_inputs,
    signal_uniforms,
)
from app.settings import RenderSettings


class ProjectPass(Pass):
    name = "project"
    compiled_out = {"gb_normal_shading": NO_SHADING_NORMAL,
                    "gb_normal_geometric": NO_GEOMETRIC_NORMAL}

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache, settings: RenderSettings,
                 exposure: float, source: str, source_precision: str,
                 target: str = "projected") -> None:
        """source: the signal to project; target: where the irradiance goes."""
        self.ctx = ctx
        self.source, self.target = source, target
        # fp32 as the resolve's irradiance: physical units (the pre-exposure divided out)
        # reach 1e5 under a sun, past fp16's 65504; the layer is written as float32.
        self.outputs = {target: Resource("rgba32f", f"{source} as irradiance on the shading "
                                         "normal, physical units")}
        self.images = {"out_irradiance": target}
        self.shader = programs.compute("project/project_signal.comp", signal_defines(
            settings.encoding, source_precision, chroma=settings.chroma,
            projection=settings.projection, sh_irradiance=settings.sh_irradiance))
        normals = {"normal_geometric": "rg16", "normal_shading": "rg16"}
        self.declare_reads(
            {**signal_uniforms("in", source, settings.encoding),
             **{f"gb_{name}": name for name in normals}},
            {**signal_inputs(source, settings.encoding, source_precision), **normals})
        self._uniforms = {"u_inverse_exposure": 1.0 / exposure}

    def run(self, pool: TexturePool, frame: FrameState | None = None) -> None:
        set_uniforms(self.shader, self._uniforms)
        self.bind(pool)
        self.shader.run(*groups(pool.size))
        self.ctx.memory_barrier()
