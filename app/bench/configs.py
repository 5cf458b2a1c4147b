"""The configurations `tlight bench` measures: the defaults, each axis varied alone, and
combinations. Defaults and the choices of each string axis come from the RenderSettings
declarations (app/settings.py); the numeric axes are the bench's own sample points."""

from __future__ import annotations

from dataclasses import dataclass

from app.settings import default, setting

BENCH_FRAMES = 16  # the default frame count of a configuration (RenderSettings' is 1)
_NAMES = ("encoding", "projection", "spp", "frames", "atrous_iterations", "precision",
          "variance", "temporal", "sampling")
DEFAULTS = {name: default(name) for name in _NAMES} | {"frames": BENCH_FRAMES}
AXES = {
    "encoding": list(setting("encoding").choices),
    "projection": list(setting("projection").choices),
    "spp": [1, 2, 4],
    "frames": [1, 4, 16, 64],
    "atrous_iterations": list(range(DEFAULTS["atrous_iterations"] + 1)),
    "precision": list(setting("precision").choices),
    "variance": list(setting("variance").choices),
    "temporal": list(setting("temporal").choices),  # svgf's constant floor vs A-SVGF
    "sampling": list(setting("sampling").choices),  # the primary hemisphere strategy
}
# the document's projection beside the default, so the quick run still compares them
QUICK_AXES = {"encoding": AXES["encoding"], "projection": ["document"], "frames": [1, 4]}


@dataclass(frozen=True)
class Config:
    label: str
    axis: str
    values: dict           # the DEFAULTS keys, all set
    method: str = "svgf"   # "svgf", "accumulate" (no denoiser) or "oidn" (the peer)

    @property
    def frames(self) -> int:
        return int(self.values["frames"])

    def settings_changes(self) -> dict:
        changes = {k: v for k, v in self.values.items() if k != "frames"}
        changes["denoise"] = "svgf" if self.method == "svgf" else "none"
        return changes


def _label(values: dict, method: str) -> str:
    encoding = values["encoding"]
    if encoding == "t":
        encoding = f"t/{values['projection']}"
    parts = [encoding, f"{values['frames']}f"]
    if method == "svgf":
        parts.append(f"a{values['atrous_iterations']}")
    else:
        parts.append(method)
    for key in ("spp", "precision", "variance", "temporal", "sampling"):
        if values[key] != DEFAULTS[key]:
            parts.append(f"{key}={values[key]}")
    return " ".join(parts)


def configurations(quick: bool, oidn: bool) -> list[Config]:
    """The defaults, each axis varied alone, then combinations for the Pareto front, plain
    accumulation, and the OIDN peer."""
    seen: dict[str, Config] = {}

    def add(axis: str, method: str = "svgf", **changes: object) -> None:
        values = {**DEFAULTS, **changes}
        if values["encoding"] != "t":
            values["projection"] = "document"  # projections are t's axis only
            if values["variance"] == "t" and values["encoding"] == "rgb":
                return
        label = _label(values, method)
        seen.setdefault(label, Config(label, axis, values, method))

    add("defaults")
    for axis, options in (QUICK_AXES if quick else AXES).items():
        for option in options:
            add(axis, **{axis: option})
    if not quick:
        for encoding, projection in (("t", DEFAULTS["projection"]), ("t", "hemisphere"),
                                     ("t", "document"), ("sh", "document"), ("rgb", "document")):
            for frames in (4, 16):
                for iterations in (2, 5):
                    add("combined", encoding=encoding, projection=projection, frames=frames,
                        atrous_iterations=iterations)
        for frames in (1, 4, 16, 64):
            add("accumulation", "accumulate", encoding="rgb", frames=frames)
    else:
        add("accumulation", "accumulate", encoding="rgb", frames=4)
    if oidn:
        add("peer", "oidn", encoding="rgb", frames=1)
    return list(seen.values())
