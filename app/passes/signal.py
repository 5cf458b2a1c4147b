"""The lighting signal as textures: v_I always, CoCg unless the encoding is plain rgb."""

from __future__ import annotations

from app.passes.base import Resource
from app.shared import enum_define

# Conditions (app/passes/base.py condition_holds) under which a program that projects the
# signal reads no geometric normal (only the hemisphere projections of T, and the irradiance
# chroma of t and sh, use Ng) and no
# shading normal (rgb holds irradiance on it already): for the passes' compiled_out.
NO_GEOMETRIC_NORMAL = ("ENCODING == ENCODING_RGB or (CHROMA == CHROMA_DOCUMENT and "
                       "(ENCODING == ENCODING_SH or PROJECTION not in "
                       "(PROJECTION_HEMISPHERE, PROJECTION_HEMISPHERE_RING)))")
NO_SHADING_NORMAL = "ENCODING == ENCODING_RGB"
# A per-pixel scalar in the signal's precision: the history length and the variance
# (include/moments.glsl SCALAR_FORMAT), A-SVGF's luma (include/gradient_luma.glsl).
SCALAR_FORMAT = {"fp16": "r16f", "fp32": "r32f"}


def has_cocg(encoding: str) -> bool:
    return encoding != "rgb"


def signal_formats(encoding: str, precision: str) -> dict[str, str]:
    """Channel group -> texture format."""
    vi, cocg = ("rgba32f", "rg32f") if precision == "fp32" else ("rgba16f", "rg16f")
    return {"v_I": vi, "CoCg": cocg} if has_cocg(encoding) else {"v_I": vi}


def signal_inputs(prefix: str, encoding: str, precision: str) -> dict[str, str]:
    return {f"{prefix}.{part}": fmt for part, fmt in signal_formats(encoding, precision).items()}


def signal_outputs(prefix: str, encoding: str, precision: str, why: str) -> dict[str, Resource]:
    reasons = {"v_I": f"{why}: (Y*dir, Y) for t and sh, RGB irradiance for rgb; fp16 is the "
                      "document's mediump layout",
               "CoCg": f"{why}: chroma beside v_I"}
    return {f"{prefix}.{part}": Resource(fmt, reasons[part])
            for part, fmt in signal_formats(encoding, precision).items()}


def signal_uniforms(uniform: str, prefix: str, encoding: str) -> dict[str, str]:
    """Shader uniform -> texture for a signal a shader reads or writes: `<uniform>_v_I`
    and, where the encoding has it, `<uniform>_CoCg` (samplers or images alike)."""
    parts = ("v_I", "CoCg") if has_cocg(encoding) else ("v_I",)
    return {f"{uniform}_{part}": f"{prefix}.{part}" for part in parts}


def signal_defines(encoding: str, precision: str, *, chroma: str | None = None,
                   projection: str | None = None,
                   sh_irradiance: str | None = None) -> dict[str, int]:
    """Defines of a shader that stores the signal; `chroma` for ones that encode samples or
    project the signal, `projection` and `sh_irradiance` (t's and sh's projection) for ones
    that project it (resolve, and SVGF's luminance guide)."""
    if projection is not None and (chroma is None or sh_irradiance is None):
        raise ValueError("signal_defines: projecting the signal needs its chroma weighting "
                         "and sh_irradiance")
    defines = {**enum_define("ENCODING", encoding), "T_PRECISION_FP32": int(precision == "fp32")}
    if chroma is not None:
        defines |= enum_define("CHROMA", chroma)
    if projection is not None:
        defines |= enum_define("PROJECTION", projection)
        defines |= enum_define("SH_IRRADIANCE", sh_irradiance)
    return defines
