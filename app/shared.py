"""What Python and GLSL share, declared once.

Enumerations are named here, in order; the value of a name is its index. Python code reads
the tuples (settings choices, `tmath`) and passes permutation values by name (`enum_define`);
app/gl/shaders.py injects every enumeration into every program as `#define <ENUM>_<NAME>
<index>`, so shaders compare by name (`#if ENCODING == ENCODING_RGB`), never spell an index,
and end each chain of comparisons with `#else #error unknown <ENUM>`.

The constants below are injected the same way (`glsl_defines`), and Python reads them here:
no number in this file is written again in app/ or shaders/.
"""

from __future__ import annotations

import numpy as np

# enumeration -> its names; the GLSL define of a value is f"{ENUM}_{NAME.upper()}"
ENUMS: dict[str, tuple[str, ...]] = {
    "ENCODING": ("t", "sh", "rgb"),
    "PROJECTION": ("document", "quarter", "hemisphere", "document_scale_free",
                   "hemisphere_ring"),
    "VARIANCE_SOURCE": ("moments", "t"),
    # how T's CoCg weights each sample (ALGORITHM.md section 4c): as Y does (the document),
    # or by the sample's cosine to Ng (so the colour on N = Ng is the irradiance's own)
    "CHROMA": ("document", "irradiance"),
    # sh's irradiance from its L1 coefficients (shaders/include/signal.glsl): Geomerics'
    # non-linear reconstruction, or the linear clamped-cosine convolution (Quake II RTX's)
    "SH_IRRADIANCE": ("nonlinear", "linear"),
    # the a-trous guide: the variance of the temporally blended mean, or of one sample
    "VARIANCE_SCALE": ("mean", "sample"),
    # an a-trous step's taps: SVGF's 5x5 B3 spline, or the 3x3 binomial (twice is the B3)
    "ATROUS_KERNEL": ("5x5", "3x3"),
    "NORMAL_MAP": ("none", "bumps", "texture"),
    # the primary hit's hemisphere rays (shaders/include/primary_sampling.glsl)
    "SAMPLING": ("cosine", "uniform", "guided", "guided_histogram"),
    # what the viewer's display.frag draws (app/viewer/display.py VIEWS pick one each)
    "DISPLAY_MODE": ("final", "signal", "albedo", "normal", "direction", "ambient_fraction",
                     "variance", "history_length", "motion"),
}

ENCODINGS = ENUMS["ENCODING"]
PROJECTIONS = ENUMS["PROJECTION"]
CHROMAS = ENUMS["CHROMA"]
SH_IRRADIANCES = ENUMS["SH_IRRADIANCE"]
VARIANCE_SOURCES = ENUMS["VARIANCE_SOURCE"]
VARIANCE_SCALES = ENUMS["VARIANCE_SCALE"]
ATROUS_KERNELS = ENUMS["ATROUS_KERNEL"]
# The temporal blend's floor: SVGF's constant alpha, or A-SVGF's per-pixel alpha. Not an
# enumeration: shaders see only ADAPTIVE_ALPHA (temporal) and GRADIENT_SAMPLES (lighting).
TEMPORAL_FILTERS = ("svgf", "asvgf")
NORMAL_MAP_KINDS = ENUMS["NORMAL_MAP"]
SAMPLINGS = ENUMS["SAMPLING"]
GUIDED_SAMPLINGS = ("guided", "guided_histogram")  # those that read last frame's guide
DISPLAY_MODES = ENUMS["DISPLAY_MODE"]
PRECISIONS = ("fp16", "fp32")  # T storage; GLSL sees T_PRECISION_FP32 = 0 or 1

# Compute passes run WORKGROUP_SIZE x WORKGROUP_SIZE invocations per group.
WORKGROUP_SIZE = 8
# No BVH leaf is deeper than this (the root is depth 0): the GLSL traversal stack's size.
BVH_MAX_DEPTH = 40
# |det| at or below this is a ray parallel to (or a degenerate) triangle.
BVH_DET_EPSILON = 1e-30
# The BVH's nodes and triangles reach the shaders as rgba32ui textures this many texels wide
# (a power of two; app/gpu_scene.py bvh_textures, shaders/include/bvh.glsl).
BVH_TEXTURE_WIDTH = 4096
# Ray origins (shaders/include/ray_offset.glsl, docs/ray_offset.md): each coordinate moves
# RAY_OFFSET_ULPS x n_i of its own float steps towards the normal's side, and at least
# RAY_OFFSET_FLOOR x the scene's extent x n_i (rounded to a power of two) near 0. Both
# powers of two, which keeps the shader's products exact (its mirror is bit for bit).
RAY_OFFSET_ULPS = 256
RAY_OFFSET_FLOOR = 2.0 ** -21
# Largest |component| written to T storage, and the relative rounding of stored values, per
# precision: fp16 tops out at 65504 (ALGORITHM.md section 3), its ulp is 2^-11; fp32's 2^-24.
T_STORAGE_MAX = {"fp16": 60000.0, "fp32": 1e30}
FP16_MAX = 65504.0  # fp16's largest finite value: what a half texture's writes clamp to
T_STORAGE_ULP = {"fp16": 4.88e-4, "fp32": 5.96e-8}
# |v| is kept this far (relative) below Y, so that any fp32 evaluation of length(v), which
# may round differently by an ulp or two, still finds Y - |v| >= 0.
T_LENGTH_MARGIN = 4.8e-7
# Temporal accumulation keeps at most this many frames of history per pixel.
MAX_HISTORY = 64.0
# The a-trous luminance stop's bound by the centre's own variance (settings.luma_stop_own,
# docs/denoiser.md "Stop 20"): k x var x (1 + var / (LUMA_STOP_RELATIVE x luma)^2). A mean
# whose deviation is a large part of it rests on a few samples, which say little of its
# noise (Sponza's rarely lit pixels hold means 10-30x below their truth): its bound widens.
LUMA_STOP_RELATIVE = 0.2
# ... and only where the pixel's moments hold at least this many frames: fewer samples'
# variance says little of the noise (the dynamic scene's lit-anew pixels, 4-8 frames).
LUMA_STOP_MIN_HISTORY = 8.0
# A pixel whose motion vector is longer than this (pixels) moved: alpha_motion and
# variance_motion_scale act on it (docs/denoiser.md, "Motion").
MOVED_MIN_PIXELS = 1e-3
# A-SVGF (--temporal asvgf, app/passes/gradient.py): one gradient sample per stratum of
# GRADIENT_STRATUM x GRADIENT_STRATUM pixels, GRADIENT_ATROUS_STEPS a-trous steps over the
# stratum grid, alpha = clamp(GRADIENT_SCALE x filtered |delta luma| / filtered
# max(luma now, luma before), ASVGF_ALPHA_MIN, 1). ASVGF_ALPHA_MIN = 1/MAX_HISTORY: static
# pixels keep up to 64 frames of history.
GRADIENT_STRATUM = 3
GRADIENT_ATROUS_STEPS = 3
GRADIENT_SCALE = 8.0
ASVGF_ALPHA_MIN = 1.0 / 64.0
# history_rescale = gradient: the history is multiplied by the stratum's filtered luma ratio
# now / before, bounded to [1 / GRADIENT_RATIO_MAX, GRADIENT_RATIO_MAX] (a light switched off
# has ratio 0, and alpha 1 there replaces the history anyway).
GRADIENT_RATIO_MAX = 2.0
# A gradient pixel repeats last frame's sample (its random numbers) at its history: not where
# that history is shorter than this, where the blend weighs the repeat as 1/n of the mean
# (a 2-frame history would hold one sample's noise) and alpha is >= 1/4 without a gradient.
GRADIENT_MIN_HISTORY = 2.0
# --sampling guided (ALGORITHM.md section 6): at least SAMPLING_DEFENSIVE of the mixture is
# cosine, the lobe's concentration is at most SAMPLING_KAPPA_MAX (a cone of 8.4 degrees
# holds half of it), and the guide is a running mean of at most SAMPLING_GUIDE_FRAMES frames.
SAMPLING_DEFENSIVE = 0.5
SAMPLING_KAPPA_MAX = 64.0
SAMPLING_GUIDE_FRAMES = 32.0
# --sampling guided_histogram (ALGORITHM.md section 6): GUIDE_RINGS x GUIDE_SECTORS bins of
# equal cosine measure (16: four rgba16f texels), the shares' posterior mean under
# SAMPLING_GUIDE_PRIOR pseudo-samples of effective sample size, at least SAMPLING_DEFENSIVE
# of the histogram even (cosine), and where the shading normal leans from Ng by more than
# acos(SAMPLING_TILT_COS) = 1 degree, SAMPLING_UNIFORM_SHARE of the samples uniform on the
# hemisphere, which bounds their weight L cos_s / pdf (cosine's is not there).
# The shape from scripts/guide_study.py (4 x 4 and 2 x 8 fit the animated scene's sky alike,
# 8 x 8 learns too slowly from 144 samples), the shares from docs/bench/sampling.md (stop 25).
GUIDE_RINGS = 4
GUIDE_SECTORS = 4
SAMPLING_GUIDE_PRIOR = 16.0
SAMPLING_UNIFORM_SHARE = 0.25
SAMPLING_TILT_COS = 0.99985
# The Y of YCoCg: irradiance_to_T's luma weights for (R, G, B).
LUMA = (0.25, 0.5, 0.25)
# The sRGB transfer curve (IEC 61966-2-1): linear segment below the thresholds, else a power.
SRGB_DECODE_THRESHOLD = 0.04045   # encoded value where the curve's power part starts
SRGB_ENCODE_THRESHOLD = 0.0031308  # the same point in linear values
SRGB_SLOPE = 12.92
SRGB_OFFSET = 0.055
SRGB_SCALE = 1.055  # 1 + SRGB_OFFSET, written out: the curve is specified with it
SRGB_GAMMA = 2.4
# The display transform's ACES filmic fit (Narkowicz 2015):
# x (A x + B) / (x (C x + D) + E), clamped to [0, 1].
ACES_FIT = {"A": 2.51, "B": 0.03, "C": 2.43, "D": 0.59, "E": 0.14}
# What a row of the lighting pass's material buffer is (app/gpu_scene.py _material_block):
# data, not a permutation, so not in ENUMS; GLSL sees MATERIAL_KIND_<NAME> = index.
MATERIAL_KINDS = ("surface", "light")
# Storage buffer bindings of the lighting pass (shaders/include/lights.glsl,
# lighting.comp); app/passes/lighting.py binds the buffers by these.
# ENVIRONMENT_CDF: the environment sky's sampling CDFs (shaders/include/environment_sampling.glsl).
# TEMPORAL_FALLBACK: the temporal pass's list of pixels for its 3x3 search (temporal.py).
SSBO_BINDINGS = {"MATERIALS": 6, "LIGHTS": 7,
                 "RAY_COUNTER": 8, "TRUNCATED": 10, "ENVIRONMENT_CDF": 11,
                 "TEMPORAL_FALLBACK": 12}
# The albedo textures bounce rays read are resized to one size to make one texture array:
# the largest width and height among them, each at most this.
BOUNCE_TEXTURE_MAX_SIZE = 2048


def enum_value(enum: str, name: str) -> int:
    """The index GLSL sees for `name` in enumeration `enum`."""
    return ENUMS[enum].index(name)


def enum_define(enum: str, name: str) -> dict[str, int]:
    """A permutation define by name: enum_define("ENCODING", "rgb") -> {"ENCODING": 2}."""
    return {enum: enum_value(enum, name)}


def _vec3(values: tuple[float, ...]) -> str:
    return f"vec3({', '.join(repr(float(v)) for v in values)})"


def glsl_defines() -> dict[str, int | float | str]:
    """Every shared name as GLSL sees it; emitted first in every composed program."""
    defines: dict[str, int | float | str] = {
        f"{enum}_{name.upper()}": index
        for enum, names in ENUMS.items() for index, name in enumerate(names)}
    defines.update({
        **{f"MATERIAL_KIND_{name.upper()}": i for i, name in enumerate(MATERIAL_KINDS)},
        "WORKGROUP_SIZE": WORKGROUP_SIZE,
        "BVH_MAX_DEPTH": BVH_MAX_DEPTH, "BVH_DET_EPSILON": BVH_DET_EPSILON,
        "BVH_TEXTURE_WIDTH": BVH_TEXTURE_WIDTH,
        "RAY_OFFSET_ULPS": RAY_OFFSET_ULPS,
        **{f"T_STORAGE_MAX_{p.upper()}": v for p, v in T_STORAGE_MAX.items()},
        "FP16_MAX": FP16_MAX,
        **{f"T_STORAGE_ULP_{p.upper()}": v for p, v in T_STORAGE_ULP.items()},
        "T_LENGTH_MARGIN": T_LENGTH_MARGIN, "MAX_HISTORY": MAX_HISTORY,
        "LUMA_STOP_RELATIVE": LUMA_STOP_RELATIVE,
        "LUMA_STOP_MIN_HISTORY": LUMA_STOP_MIN_HISTORY,
        "MOVED_MIN_PIXELS": MOVED_MIN_PIXELS,
        "GRADIENT_STRATUM": GRADIENT_STRATUM, "GRADIENT_SCALE": GRADIENT_SCALE,
        "ASVGF_ALPHA_MIN": ASVGF_ALPHA_MIN, "GRADIENT_MIN_HISTORY": GRADIENT_MIN_HISTORY,
        "GRADIENT_RATIO_MAX": GRADIENT_RATIO_MAX,
        "SAMPLING_DEFENSIVE": SAMPLING_DEFENSIVE, "SAMPLING_KAPPA_MAX": SAMPLING_KAPPA_MAX,
        "SAMPLING_GUIDE_FRAMES": SAMPLING_GUIDE_FRAMES, "GUIDE_RINGS": GUIDE_RINGS,
        "GUIDE_SECTORS": GUIDE_SECTORS, "SAMPLING_GUIDE_PRIOR": SAMPLING_GUIDE_PRIOR,
        "SAMPLING_UNIFORM_SHARE": SAMPLING_UNIFORM_SHARE, "SAMPLING_TILT_COS": SAMPLING_TILT_COS,
        "LUMA_WEIGHTS": _vec3(LUMA),
        "SRGB_DECODE_THRESHOLD": SRGB_DECODE_THRESHOLD,
        "SRGB_ENCODE_THRESHOLD": SRGB_ENCODE_THRESHOLD,
        "SRGB_SLOPE": SRGB_SLOPE, "SRGB_OFFSET": SRGB_OFFSET, "SRGB_SCALE": SRGB_SCALE,
        "SRGB_GAMMA": SRGB_GAMMA,
        **{f"ACES_{k}": v for k, v in ACES_FIT.items()},
        **{f"{name}_BINDING": binding for name, binding in SSBO_BINDINGS.items()},
    })
    return defines


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """The sRGB decode, as shaders/include/color.glsl has it."""
    c = np.asarray(c)
    return np.where(c <= SRGB_DECODE_THRESHOLD, c / SRGB_SLOPE,
                    ((c + SRGB_OFFSET) / SRGB_SCALE) ** SRGB_GAMMA)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """The sRGB encode, as shaders/include/tonemap.glsl has it."""
    c = np.asarray(c)
    return np.where(c <= SRGB_ENCODE_THRESHOLD, SRGB_SLOPE * c,
                    SRGB_SCALE * c ** (1 / SRGB_GAMMA) - SRGB_OFFSET)


def aces_filmic(x: np.ndarray) -> np.ndarray:
    """The ACES fit, as shaders/include/tonemap.glsl has it (x >= 0)."""
    a, b, c, d, e = (ACES_FIT[k] for k in "ABCDE")
    return np.clip((x * (a * x + b)) / (x * (c * x + d) + e), 0.0, 1.0)
