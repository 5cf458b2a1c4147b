"""One a-trous step of SVGF (compute); a frame runs several with growing step sizes."""

from __future__ import annotations

import math

import moderngl

from app.gl.shaders import ProgramCache
from app.passes.base import (
    WORKGROUP,
    FrameState,
    Pass,
    Resource,
    TexturePool,
    groups,
    set_uniforms,
)
from app.passes.gbuffer import EDGES_FORMAT
from app.passes.signal import signal_defines, signal_inputs, signal_outputs, signal_uniforms
from app.passes.temporal import SCALAR_FORMAT
from app.settings import RenderSettings
from app.shared import enum_define

# Steps whose taps reach at most this far (the kernel's radius x the spacing) filter 2x2
# pixels per invocation, and with atrous_staging = "shared" stage them in shared memory: the
# tile is the workgroup's 16x16 pixels plus this on each side, 48 bytes a texel (27 KiB at
# 4, within GL's 32 KiB minimum); wider ones would stage more texels than their pixels read.
MAX_TILED_HALO = 4
KERNEL_RADIUS = {"5x5": 2, "3x3": 1}


def normal_squarings(sigma_n: float) -> int:
    """k where sigma_n is 2^k exactly (1 <= k <= 10): the shader's pow(n, sigma_n) is then k
    squarings (include/edge_stopping.glsl); 0 otherwise."""
    k = math.frexp(sigma_n)[1] - 1
    return k if 1 <= k <= 10 and sigma_n == 2.0 ** k else 0


class AtrousStep(Pass):
    compiled_out = {"u_sigma_n": "NORMAL_SQUARINGS > 0"}

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache, settings: RenderSettings,
                 iteration: int, source: str, target: str, variance_source: str,
                 variance_target: str) -> None:
        enc, prec = settings.encoding, settings.precision
        self.name = f"atrous[{iteration}]"
        self.source, self.target = source, target
        self.variance_source, self.variance_target = variance_source, variance_target
        # The taps' depth, normal and mesh in one texel (the G-buffer's `edges`); the
        # depth derivative and the history length (luma_stop_own's) only at the centre.
        gbuffer = {"depth_derivative": "r16f", "edges": EDGES_FORMAT}
        self.inputs = {**signal_inputs(source, enc, prec), variance_source: SCALAR_FORMAT[prec],
                       "history_length": SCALAR_FORMAT[prec], **gbuffer}
        self.samplers = {**signal_uniforms("in", source, enc), "in_variance": variance_source,
                         "in_history_length": "history_length",
                         **{f"gb_{name}": name for name in gbuffer}}
        self.images = {**signal_uniforms("out", target, enc), "out_variance": variance_target}
        self.outputs = {**signal_outputs(target, enc, prec, f"after a-trous step {iteration}"),
                        variance_target: Resource(SCALAR_FORMAT[prec], "variance filtered "
                                                  "with the signal, stored as the variance "
                                                  "pass's")}
        self.ctx = ctx
        step = min(1 << iteration, settings.atrous_max_spacing)
        # (and whose spacing divides the workgroup: the shader's 2x2 blocks tile it)
        self._blocks = (step * KERNEL_RADIUS[settings.atrous_kernel] <= MAX_TILED_HALO
                        and WORKGROUP % step == 0)
        self.shader = programs.compute("atrous/atrous_step.comp",
                                       {**signal_defines(enc, prec, chroma=settings.chroma,
                                                         projection=settings.projection,
                                                         sh_irradiance=settings.sh_irradiance),
                                        **enum_define("ATROUS_KERNEL", settings.atrous_kernel),
                                        "NORMAL_SQUARINGS": normal_squarings(settings.sigma_n),
                                        "ATROUS_BLOCK": step if self._blocks else 0,
                                        "ATROUS_TILE": int(self._blocks and
                                                           settings.atrous_staging == "shared")})
        self._uniforms = {"u_step": step,
                          "u_sigma_z": settings.sigma_z, "u_sigma_n": settings.sigma_n,
                          "u_sigma_l": settings.sigma_l,
                          "u_luma_stop_own": settings.luma_stop_own}

    def run(self, pool: TexturePool, frame: FrameState) -> None:
        set_uniforms(self.shader, self._uniforms, self.compiled_out)
        self.bind(pool)
        # with blocks an invocation filters 2x2 pixels (the shader's BLOCK)
        self.shader.run(*groups(pool.size, 2 if self._blocks else 1))
        self.ctx.memory_barrier()

