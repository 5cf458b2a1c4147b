"""Accumulation pass (compute): the running mean of T over frames, in fp32."""

from __future__ import annotations

import moderngl

from app.gl.shaders import ProgramCache
from app.passes.base import FrameState, Pass, Resource, TexturePool, groups
from app.passes.lighting import t_formats


class AccumulatePass(Pass):
    name = "accumulate"
    outputs = {
        "T_mean.v_I": Resource("rgba32f", "a mean over thousands of frames needs fp32: fp16's "
                               "11-bit mantissa stalls 1/n blending"),
        "T_mean.CoCg": Resource("rg32f", "as T_mean.v_I"),
    }

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache, precision: str) -> None:
        vi, cocg = t_formats(precision)
        self.inputs = {"T_noisy.v_I": vi, "T_noisy.CoCg": cocg}
        self.ctx = ctx
        self.shader = programs.compute("accumulate/accumulate.comp",
                                       {"T_PRECISION_FP32": int(precision == "fp32")})
        self.frames = 0

    def run(self, pool: TexturePool, frame: FrameState) -> None:
        self.frames += 1
        self.shader["u_weight"].value = 1.0 / self.frames
        pool.use_textures("T_noisy.v_I", "T_noisy.CoCg")
        pool["T_mean.v_I"].bind_to_image(0, read=True, write=True)
        pool["T_mean.CoCg"].bind_to_image(1, read=True, write=True)
        self.shader.run(*groups(pool.size))
        self.ctx.memory_barrier()
