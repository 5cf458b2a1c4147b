"""Accumulation pass (compute): the running mean of T over frames, in fp32."""

from __future__ import annotations

import moderngl

from app.gl.shaders import ProgramCache
from app.passes.base import FrameState, Pass, Resource, TexturePool, groups, set_uniforms
from app.passes.signal import signal_defines, signal_inputs, signal_outputs, signal_uniforms


class AccumulatePass(Pass):
    name = "accumulate"

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache, encoding: str,
                 precision: str, source: str = "T_noisy", target: str = "T_mean") -> None:
        self.source, self.target = source, target
        self.inputs = {**signal_inputs(source, encoding, precision), "position": "rgba32f"}
        self.samplers = {**signal_uniforms("in", source, encoding), "gb_position": "position"}
        # A mean over thousands of frames needs fp32: fp16's 11-bit mantissa stalls 1/n.
        self.outputs = {
            **signal_outputs(target, encoding, "fp32", "running mean, fp32"),
            f"{target}_frames": Resource("r32f", "frames whose sample hit a surface, the "
                                         "mean's count (exact in fp32 to 2^24)")}
        self.carried = frozenset(self.outputs)  # the mean so far, read next frame
        self.images = {**signal_uniforms("mean", target, encoding),
                       "mean_frames": f"{target}_frames"}
        self.ctx = ctx
        self.shader = programs.compute("accumulate/accumulate.comp",
                                       signal_defines(encoding, precision))
        self.frames = 0

    def on_reset(self) -> None:
        self.frames = 0  # the running mean starts over (also after a resize)

    def run(self, pool: TexturePool, frame: FrameState) -> None:
        self.frames += 1
        set_uniforms(self.shader, {"u_first_frame": self.frames == 1})
        self.bind(pool)
        self.shader.run(*groups(pool.size))
        self.ctx.memory_barrier()
