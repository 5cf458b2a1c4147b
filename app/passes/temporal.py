"""Temporal accumulation (compute): reprojected history blended with this frame's signal."""

from __future__ import annotations

import moderngl

from app.gl.shaders import ProgramCache
from app.passes.base import FrameState, Pass, Resource, TexturePool, groups, set_uniforms
from app.passes.signal import signal_defines, signal_inputs, signal_outputs, signal_uniforms
from app.settings import RenderSettings

# G-buffer targets the reprojection compares with their previous-frame versions.
_GBUFFER_HISTORY = {"linear_depth": "rg32f", "normal_geometric": "rgba16f",
                    "position": "rgba32f"}


class TemporalPass(Pass):
    name = "temporal"

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache, settings: RenderSettings,
                 feedback: str, source: str = "T_noisy", target: str = "T_temporal") -> None:
        """feedback: the signal that becomes next frame's history (the plan's history_source:
        T_temporal or T_feedback); source: this frame's signal; target: the blend."""
        enc, prec = settings.encoding, settings.precision
        self.source, self.target = source, target
        self.inputs = {**signal_inputs(source, enc, prec), "motion": "rg16f",
                       **_GBUFFER_HISTORY}
        self.outputs = {
            **signal_outputs(target, enc, prec, "temporally accumulated signal"),
            "moments": Resource("rg32f", "E[l] and E[l^2]: l^2 of bright light overflows fp16"),
            "history_length": Resource("r32f", "frames of history per pixel"),
        }
        self.history = {
            **signal_outputs("T_history", enc, prec, "last frame's filtered signal"),
            "moments_history": Resource("rg32f", "as moments"),
            "history_length_history": Resource("r32f", "as history_length"),
            **{f"previous_{name}": Resource(fmt, f"last frame's {name}, for reprojection")
               for name, fmt in _GBUFFER_HISTORY.items()},
        }
        self.samplers = {**signal_uniforms("current", source, enc),
                         **signal_uniforms("history", "T_history", enc),
                         "history_moments": "moments_history",
                         "history_length_in": "history_length_history",
                         **{f"gb_{name}": name for name in (*_GBUFFER_HISTORY, "motion")},
                         **{f"previous_{name}": f"previous_{name}" for name in _GBUFFER_HISTORY}}
        self.images = {**signal_uniforms("out", target, enc), "out_moments": "moments",
                       "out_history_length": "history_length"}
        self.feedback = feedback
        self.ctx = ctx
        # A-SVGF (--temporal asvgf): the blend floor is the gradient pass's per-pixel alpha.
        adaptive = settings.temporal == "asvgf"
        if adaptive:
            self.inputs = {**self.inputs, "asvgf_alpha": "r32f"}
            self.samplers = {**self.samplers, "adaptive_alpha": "asvgf_alpha"}
        self.shader = programs.compute("temporal/temporal_accumulate.comp",
                                       {**signal_defines(enc, prec, chroma=settings.chroma,
                                                        projection=settings.projection),
                                        "ADAPTIVE_ALPHA": int(adaptive)})
        self._uniforms = {"u_alpha": settings.alpha, "u_alpha_moments": settings.alpha_moments,
                          "u_alpha_motion": settings.alpha_motion,
                          "u_history_clamp": settings.history_clamp,
                          "u_firefly_clamp": settings.firefly_clamp,
                          "u_moments_nearest": settings.moments_reprojection == "nearest",
                          "u_catmull_rom": settings.history_resampling == "catmull_rom"}
        self._reset = True

    def begin_frame(self, pool: TexturePool, reset: bool) -> None:
        self._reset = reset
        if reset:
            return
        pairs = [(f"T_history.{part}", f"{self.feedback}.{part}")
                 for part in ("v_I", "CoCg") if f"T_history.{part}" in self.history]
        pairs += [("moments_history", "moments"), ("history_length_history", "history_length")]
        pairs += [(f"previous_{name}", name) for name in _GBUFFER_HISTORY]
        for a, b in pairs:
            pool.swap(a, b)

    def run(self, pool: TexturePool, frame: FrameState) -> None:
        set_uniforms(self.shader, {**self._uniforms, "u_reset": self._reset})
        self.bind(pool)
        self.shader.run(*groups(pool.size))
        self.ctx.memory_barrier()
