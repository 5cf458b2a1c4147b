"""A-SVGF temporal gradients (compute; Schied, Peters, Dachsbacher, HPG 2018): a per-pixel
temporal blend floor from how much this pixel's light changed since last frame.

What is built (a simplification of the paper's forward projection): the lighting pass
(GRADIENT_SAMPLES) picks one pixel p per GRADIENT_STRATUM^2 stratum, finds the pixel q it
reprojects to with the motion vectors, and shades p's current surface again with the random
numbers q used last frame (rng_init(q, frame - 1, seed)). On a static camera p = q and the
surface is the same, so the re-shaded luma differs from q's luma last frame only by what
changed in the scene (a light moved or went off, an occluder moved). Here the samples are
kept where q saw the same mesh, filtered by GRADIENT_ATROUS_STEPS a-trous steps on the
stratum grid (|delta| and max(luma) separately), and turned into
alpha = clamp(GRADIENT_SCALE |delta| / max(luma), ASVGF_ALPHA_MIN, 1) per stratum, which the
temporal pass (ADAPTIVE_ALPHA) takes instead of the constant floor. The per-pixel lumas are
one scalar each (include/gradient_luma.glsl); the mesh test reads the edges' mesh class (last
frame's: previous_edges). The samples, their a-trous ping-pong and the alpha are textures of
the stratum grid's size (Resource scale GRADIENT_STRATUM).
"""

from __future__ import annotations

import moderngl

from app.gl.shaders import ProgramCache
from app.passes.base import (
    FrameState,
    Pass,
    Resource,
    TexturePool,
    bind_images,
    bind_samplers,
    groups,
    scaled_size,
    set_uniforms,
)
from app.passes.gbuffer import EDGES_FORMAT
from app.passes.signal import SCALAR_FORMAT
from app.shared import GRADIENT_ATROUS_STEPS, GRADIENT_STRATUM

GRADIENT_LUMA = "gradient_luma"  # written by the lighting pass (GRADIENT_SAMPLES)
ALPHA = "asvgf_alpha"  # read by the temporal pass (ADAPTIVE_ALPHA)
ALPHA_FORMAT = "rg16f"
# gradient_luma's format by the signal's precision (include/gradient_luma.glsl).
LUMA_FORMAT = SCALAR_FORMAT
LUMA_REASON = ("per pixel its samples' luma (>= 0, within the signal's range), the sign set "
               "at gradient pixels; in the signal's precision: fp16 moves alpha by < 0.01 "
               "and keeps delta = 0 exact; the mesh is the edges' class")


def strata(size: tuple[int, int]) -> tuple[int, int]:
    """The stratum grid of an image of `size`."""
    return scaled_size(size, GRADIENT_STRATUM)


class GradientPass(Pass):
    name = "gradient"

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache, precision: str) -> None:
        self.ctx = ctx
        self.samples = programs.compute("gradient/gradient_samples.comp", {})
        self.atrous = programs.compute("gradient/gradient_atrous.comp", {})
        self.shader = self.samples
        self.inputs = {GRADIENT_LUMA: LUMA_FORMAT[precision], "motion": "rg16f",
                       "position": "rgba32f", "previous_edges": EDGES_FORMAT}
        self.history = {f"{GRADIENT_LUMA}_history": Resource(
            LUMA_FORMAT[precision], f"last frame's gradient_luma ({LUMA_REASON})")}
        # |delta luma| and max luma are at most the lumas' 60000 (fp16's range) and need
        # only the relative precision that alpha = GRADIENT_SCALE |delta| / max does: fp16.
        samples = ("per stratum (|delta luma|, max luma, delta luma, luma before), max -1 "
                   "without a sample: fp16, within its range and alpha's precision")
        self.outputs = {
            "gradient0": Resource("rgba16f", f"gradient samples and a-trous ping-pong: {samples}",
                                  GRADIENT_STRATUM),
            "gradient1": Resource("rgba16f", "a-trous ping-pong, as gradient0", GRADIENT_STRATUM),
            ALPHA: Resource(ALPHA_FORMAT, "per stratum the temporal blend floor in [1/64, 1], "
                            "or -1, and the luma ratio now / before in [1/2, 2]: fp16's "
                            "2^-11 relative step is finer than the blend needs",
                            GRADIENT_STRATUM),
        }
        self.carried = frozenset({GRADIENT_LUMA})  # begin_frame swaps it into history
        self.samplers = {"gradient_luma": GRADIENT_LUMA,
                         "gradient_luma_history": f"{GRADIENT_LUMA}_history",
                         "previous_edges": "previous_edges",
                         "gb_motion": "motion", "gb_position": "position"}
        # The samples program's image (the a-trous program ping-pongs its own, in run).
        self.images = {"out_gradient": "gradient0"}
        self._reset = True

    def sampled(self) -> list[tuple[moderngl.ComputeShader, set[str]]]:
        return [(self.samples, set(self.samplers)), (self.atrous, {"gradient_in"})]

    def begin_frame(self, pool: TexturePool, reset: bool) -> None:
        # Last frame's lumas become the history before the lighting pass writes this one's.
        self._reset = reset
        pool.swap(f"{GRADIENT_LUMA}_history", GRADIENT_LUMA)

    def run(self, pool: TexturePool, frame: FrameState) -> None:
        grid = strata(pool.size)
        set_uniforms(self.samples, {"u_reset": self._reset})
        bind_samplers(self.samples, {u: pool[t] for u, t in self.samplers.items()})
        bind_images(self.samples, {u: pool[t] for u, t in self.images.items()})
        self.samples.run(*groups(grid))
        self.ctx.memory_barrier()
        source, target = "gradient0", "gradient1"
        for step in range(GRADIENT_ATROUS_STEPS):
            set_uniforms(self.atrous, {"u_step": 1 << step,
                                       "u_last": step == GRADIENT_ATROUS_STEPS - 1})
            bind_samplers(self.atrous, {"gradient_in": pool[source]})
            bind_images(self.atrous, {"out_gradient": pool[target], "out_alpha": pool[ALPHA]})
            self.atrous.run(*groups(grid))
            self.ctx.memory_barrier()
            source, target = target, source
