"""What Python and GLSL share, declared once.

Enumerations are named here, in order; the value of a name is its index. Python code reads
the tuples (settings choices, `tmath`), and app/gl/shaders.py injects every enumeration into
every program as `#define <ENUM>_<NAME> <index>`, so shaders compare by name
(`#if ENCODING == ENCODING_RGB`) and never spell an index.
"""

from __future__ import annotations

# enumeration -> its names; the GLSL define of a value is f"{ENUM}_{NAME.upper()}"
ENUMS: dict[str, tuple[str, ...]] = {
    "ENCODING": ("t", "sh", "rgb"),
    "PROJECTION": ("document", "quarter", "hemisphere", "document_scale_free",
                   "hemisphere_ring"),
    "VARIANCE_SOURCE": ("moments", "t"),
    "NORMAL_MAP": ("none", "bumps", "texture"),
}

ENCODINGS = ENUMS["ENCODING"]
PROJECTIONS = ENUMS["PROJECTION"]
VARIANCE_SOURCES = ENUMS["VARIANCE_SOURCE"]
NORMAL_MAP_KINDS = ENUMS["NORMAL_MAP"]
PRECISIONS = ("fp16", "fp32")  # T storage; GLSL sees T_PRECISION_FP32 = 0 or 1


def enum_value(enum: str, name: str) -> int:
    """The index GLSL sees for `name` in enumeration `enum`."""
    return ENUMS[enum].index(name)
