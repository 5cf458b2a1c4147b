"""Variance estimate (compute) that guides the a-trous filter: SVGF's moments or the
document's estimate from T."""

from __future__ import annotations

import moderngl

from app.gl.shaders import ProgramCache
from app.passes.base import FrameState, Pass, Resource, TexturePool, groups, set_uniforms
from app.passes.gbuffer import EDGES_FORMAT
from app.passes.signal import signal_defines, signal_inputs
from app.passes.temporal import MOMENTS_FORMAT, SCALAR_FORMAT, motion_floor
from app.settings import RenderSettings
from app.shared import ASVGF_ALPHA_MIN, enum_define


class VariancePass(Pass):
    name = "variance"
    # The document's estimate reads only T (its v_I) and the mesh id; the moments' estimate
    # reads the moments, the history length and, for its spatial fallback with edge-stopping
    # weights, the G-buffer's packed edges and the depth derivative.
    # Scaled to the blended mean's variance, either estimate reads the blend's alpha floor;
    # both read the history length (variance_history_boost).
    compiled_out = {
        "temporal_v_I": "VARIANCE_SOURCE == VARIANCE_SOURCE_MOMENTS",
        **dict.fromkeys(("u_sigma_n", "u_sigma_z", "u_fallback_radius", "moments_in",
                         "gb_depth_derivative", "gb_edges"),
                      "VARIANCE_SOURCE == VARIANCE_SOURCE_T"),
        **dict.fromkeys(("u_alpha", "u_alpha_motion"), "VARIANCE_SCALE == VARIANCE_SCALE_SAMPLE")}

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache,
                 settings: RenderSettings, source: str = "T_temporal",
                 target: str = "variance") -> None:
        enc, prec = settings.encoding, settings.precision
        self.source, self.target = source, target
        self.outputs = {target: Resource(SCALAR_FORMAT[prec], "luminance variance; in fp16 "
                                         "as its fourth root (include/moments.glsl): the "
                                         "variance overflows fp16 for bright light, "
                                         "the deviation underflows it after filtering")}
        self.images = {"out_variance": target}
        self.ctx = ctx
        self.shader = programs.compute("variance/variance_estimate.comp", {
            **signal_defines(enc, prec, chroma=settings.chroma, projection=settings.projection,
                             sh_irradiance=settings.sh_irradiance),
            **enum_define("VARIANCE_SOURCE", settings.variance),
            **enum_define("VARIANCE_SCALE", settings.variance_scale)})
        # The spatial estimate's taps read the G-buffer's packed edges.
        gbuffer = {"depth_derivative": "r16f", "edges": EDGES_FORMAT, "position": "rgba32f"}
        self.declare_reads(
            {"temporal_v_I": f"{source}.v_I", "moments_in": "moments",
             "history_length_in": "history_length", "gb_motion": "motion",
             **{f"gb_{name}": name for name in gbuffer}},
            {**signal_inputs(source, enc, prec), "moments": MOMENTS_FORMAT[prec],
             "history_length": SCALAR_FORMAT[prec], "motion": "rg16f", **gbuffer})
        # The blend's floor: with asvgf the gradient's, down to ASVGF_ALPHA_MIN, and there the
        # history is capped at 1 / alpha, so that alpha is 1/n (the running mean's) wherever
        # the gradient acts; svgf's `alpha` would overstate a long history's variance up
        # to 7x and open the luminance stop (docs/denoiser.md, "A-SVGF as the default").
        floor = ASVGF_ALPHA_MIN if settings.temporal == "asvgf" else settings.alpha
        self._alpha_motion = settings.alpha_motion
        self._uniforms = {"u_sigma_n": settings.sigma_n, "u_sigma_z": settings.sigma_z,
                          "u_alpha": floor,
                          "u_motion_scale": settings.variance_motion_scale,
                          "u_fallback_radius": settings.variance_fallback_radius,
                          "u_history_boost": settings.variance_history_boost}

    def run(self, pool: TexturePool, frame: FrameState) -> None:
        set_uniforms(self.shader, {**self._uniforms, "u_alpha_motion": motion_floor(
            self._alpha_motion, pool.size[1])}, self.compiled_out)
        self.bind(pool)
        self.shader.run(*groups(pool.size))
        self.ctx.memory_barrier()
