"""Temporal accumulation (compute): reprojected history blended with this frame's signal."""

from __future__ import annotations

import moderngl
import numpy as np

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
from app.passes.gradient import ALPHA, ALPHA_FORMAT
from app.passes.signal import (
    SCALAR_FORMAT,
    signal_defines,
    signal_formats,
    signal_inputs,
    signal_outputs,
    signal_uniforms,
)
from app.settings import RenderSettings
from app.shared import SSBO_BINDINGS

# The G-buffer targets this frame's pixel is read from; last frame's depth, normal and mesh
# are the G-buffer's edges then, swapped into this pass's history (previous_edges).
_GBUFFER = {"edges": EDGES_FORMAT, "depth_derivative": "r16f", "normal_geometric": "rg16",
            "position": "rgba32f"}


# The image height that `alpha_motion` is stated at. A moving pixel's history is resampled
# at a sub-pixel shift each frame, a blur of a fixed fraction of a pixel; the features of a
# taller image span more pixels, so the same blur costs them less and a longer history pays
# (the animated scene's optimum: 0.5 at 96 and 128 pixels, about 0.35 at 192 and 256;
# docs/denoiser.md, "The moving pixel's floor by image size").
ALPHA_MOTION_HEIGHT = 128


def motion_floor(alpha_motion: float, height: int) -> float:
    """The blend floor where the pixel moved in an image `height` pixels high: alpha_motion,
    times sqrt(ALPHA_MOTION_HEIGHT / height) above ALPHA_MOTION_HEIGHT (unchanged at and
    below it). From the texture pool's size when the pass runs, so a resize follows."""
    return alpha_motion * min(1.0, ALPHA_MOTION_HEIGHT / height) ** 0.5


# The moments in the signal's precision (include/moments.glsl), and the names that hold
# them encoded (the test harness decodes them).
MOMENTS_FORMAT = {"fp16": "rg16f", "fp32": "rg32f"}
ENCODED_MOMENTS = ("moments", "moments_history")


class TemporalPass(Pass):
    name = "temporal"
    # Settings at their "off" value compile their code out (the shader says why).
    compiled_out = {"u_history_clamp": "HISTORY_CLAMP == 0",
                    "u_firefly_clamp": "FIREFLY_CLAMP == 0",
                    "u_history_rescale": "ADAPTIVE_ALPHA == 0"}  # svgf has no gradient

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache, settings: RenderSettings,
                 feedback: str, source: str = "T_noisy", target: str = "T_temporal") -> None:
        """feedback: the signal that becomes next frame's history (the plan's history_source:
        T_temporal or T_feedback); source: this frame's signal; target: the blend."""
        enc, prec = settings.encoding, settings.precision
        self.source, self.target = source, target
        self.inputs = {**signal_inputs(source, enc, prec), "motion": "rg16f",
                       **_GBUFFER}
        self.outputs = {
            **signal_outputs(target, enc, prec, "temporally accumulated signal"),
            "moments": Resource(MOMENTS_FORMAT[prec], "E[l] and E[l^2] as the mean and the "
                                "standard deviation (include/moments.glsl): E[l^2] overflows "
                                "fp16, the deviation keeps its relative precision"),
            "history_length": Resource(SCALAR_FORMAT[prec], "frames of history per pixel, "
                                       "at most 64: fp16 has them exactly (1/32 steps of a "
                                       "blended length near 64)"),
        }
        self.history = {
            **signal_outputs("T_history", enc, prec, "last frame's filtered signal"),
            "moments_history": Resource(MOMENTS_FORMAT[prec], "as moments"),
            "history_length_history": Resource(SCALAR_FORMAT[prec], "as history_length"),
            "previous_edges": Resource(EDGES_FORMAT, "last frame's G-buffer edges, for "
                                       "reprojection"),
        }
        self.samplers = {**signal_uniforms("current", source, enc),
                         **signal_uniforms("history", "T_history", enc),
                         "history_moments": "moments_history",
                         "history_length_in": "history_length_history",
                         **{f"gb_{name}": name for name in (*_GBUFFER, "motion")},
                         "previous_edges": "previous_edges"}
        self.images = {**signal_uniforms("out", target, enc), "out_moments": "moments",
                       "out_history_length": "history_length"}
        self.feedback = feedback
        # What begin_frame swaps into history: read next frame (the edges are the G-buffer's).
        self.carried = frozenset({*signal_inputs(feedback, enc, prec), "moments",
                                  "history_length", "edges"})
        self.ctx = ctx
        # A-SVGF (--temporal asvgf): the blend floor is the gradient pass's per-pixel alpha.
        adaptive = settings.temporal == "asvgf"
        if adaptive:
            self.inputs = {**self.inputs, ALPHA: ALPHA_FORMAT}
            self.samplers = {**self.samplers, "adaptive_alpha": ALPHA}
        defines = {**signal_defines(enc, prec, chroma=settings.chroma,
                                    projection=settings.projection,
                                    sh_irradiance=settings.sh_irradiance),
                   "ADAPTIVE_ALPHA": int(adaptive), "FALLBACK_GROUP": WORKGROUP ** 2,
                   "CATMULL_ROM": int(settings.history_resampling == "catmull_rom"),
                   "HISTORY_CLAMP": int(settings.history_clamp > 0.0),
                   "FIREFLY_CLAMP": int(settings.firefly_clamp > 0.0)}
        self.shader = programs.compute("temporal/temporal_accumulate.comp",
                                       {**defines, "TEMPORAL_FALLBACK": 0})
        # Without the clamps (their 3x3 of this frame's signal) the blend reads the signal
        # only at the texel it writes, and the 3x3 search's dispatch re-reads the texels the
        # first wrote as the signal itself (no history: stored as read): the blend may take
        # the signal's memory (app/passes/lifetimes.py in_place), 12 bytes a pixel at fp16.
        if not (defines["HISTORY_CLAMP"] or defines["FIREFLY_CLAMP"]):
            self.in_place = {f"{target}.{part}": f"{source}.{part}"
                             for part in signal_formats(enc, prec)}
        # The 3x3 search, over only the pixels the main dispatch lists (indirect dispatch).
        self.fallback = programs.compute("temporal/temporal_accumulate.comp",
                                         {**defines, "TEMPORAL_FALLBACK": 1})
        self._fallback_pixels: moderngl.Buffer | None = None
        self._alpha_motion = settings.alpha_motion
        self._uniforms = {"u_alpha": settings.alpha, "u_alpha_moments": settings.alpha_moments,
                          "u_history_clamp": settings.history_clamp,
                          "u_firefly_clamp": settings.firefly_clamp,
                          "u_moments_nearest": settings.moments_reprojection == "nearest",
                          "u_history_rescale": settings.history_rescale == "gradient"}
        self._reset = True

    def begin_frame(self, pool: TexturePool, reset: bool) -> None:
        self._reset = reset
        if reset:
            return
        pairs = [(f"T_history.{part}", f"{self.feedback}.{part}")
                 for part in ("v_I", "CoCg") if f"T_history.{part}" in self.history]
        pairs += [("moments_history", "moments"), ("history_length_history", "history_length")]
        pairs.append(("previous_edges", "edges"))
        for a, b in pairs:
            pool.swap(a, b)

    def sampled(self) -> list[tuple[moderngl.ComputeShader, set[str]]]:
        return [(program, set(self.samplers)) for program in (self.shader, self.fallback)]

    def on_resize(self) -> None:
        self.release()  # the list is sized for the old pixel count

    def release(self) -> None:
        if self._fallback_pixels is not None:
            self._fallback_pixels.release()
            self._fallback_pixels = None

    def _pixel_list(self, size: tuple[int, int]) -> moderngl.Buffer:
        """(groups x, y, z, count) and room for every pixel, groups and count zeroed."""
        if self._fallback_pixels is None:
            self._fallback_pixels = self.ctx.buffer(reserve=16 + 4 * size[0] * size[1])
        self._fallback_pixels.write(np.array([0, 1, 1, 0], np.uint32).tobytes())
        return self._fallback_pixels

    def run(self, pool: TexturePool, frame: FrameState) -> None:
        pixels = self._pixel_list(pool.size)
        pixels.bind_to_storage_buffer(SSBO_BINDINGS["TEMPORAL_FALLBACK"])
        for shader in (self.shader, self.fallback):
            set_uniforms(shader, {**self._uniforms, "u_reset": self._reset,
                                  "u_alpha_motion": motion_floor(self._alpha_motion,
                                                                 pool.size[1])},
                         self.compiled_out)
        self.bind(pool)
        self.shader.run(*groups(pool.size))
        self.ctx.memory_barrier()
        if self._reset:  # no history, no search (nor its compilation on the first frame)
            return
        self.bind(pool, self.fallback)
        self.fallback.run_indirect(pixels)
        self.ctx.memory_barrier()
