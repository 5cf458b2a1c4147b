"""Render settings, declared once.

Each RenderSettings field carries a `Setting` (its help line, its bounds or choices, and the
viewer key that switches it at run time, if any). From those declarations come the
scene's `[render]` reader (here), the flags of `tlight render` and `tlight view`
(app/cli.py), the viewer's switches (app/viewer/app.py), the bench's axes
(app/bench/configs.py) and the table of settings in assets/README.md
(`python -m app.settings --readme assets/README.md` rewrites it). TOML values and
command-line values go through the same readers (app/toml_read.py), so both refuse the
same values with the same words.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.shared import (
    ATROUS_KERNELS,
    CHROMAS,
    ENCODINGS,
    PRECISIONS,
    PROJECTIONS,
    SAMPLINGS,
    SH_IRRADIANCES,
    TEMPORAL_FILTERS,
    VARIANCE_SCALES,
    VARIANCE_SOURCES,
)
from app.toml_read import (
    NON_NEGATIVE,
    POSITIVE,
    UNIT_INTERVAL,
    Bounds,
    check_keys,
    describe_choices,
    read_number,
    read_str,
    read_vector,
)


@dataclass(frozen=True)
class Setting:
    """What the readers, the CLI, the viewer and the settings table know of one field."""

    help: str
    bounds: Bounds | None = None   # numbers: the range a value must lie in
    choices: tuple[str, ...] = ()  # strings: the values allowed, in the viewer's cycle order
    viewer_key: str = ""           # the viewer key that cycles it at run time ("": none)
    key: str = ""                  # its [render] key, when not the field's name (size)
    unset: str = ""                # what None means, for a field that may be None


def _setting(default: Any, help: str, **declaration: Any) -> Any:
    return field(default=default, metadata={"setting": Setting(help, **declaration)})


_SIZE = Bounds(1, 16384)


@dataclass(frozen=True)
class RenderSettings:
    width: int = _setting(256, "image width in pixels", bounds=_SIZE, key="size")
    height: int = _setting(256, "image height in pixels", bounds=_SIZE, key="size")
    spp: int = _setting(1, "lighting samples per pixel per frame", bounds=Bounds(1))
    bounces: int = _setting(1, "diffuse bounces", bounds=Bounds(0, 4))
    environment_sampling: str = _setting("mis", "an environment sky's light: mis, sampled by "
                                         "importance and combined with the hemisphere rays "
                                         "(power heuristic); hemisphere, found by those rays "
                                         "alone", choices=("mis", "hemisphere"))
    seed: int = _setting(0, "random seed (same seed, same image); the shaders hash it as "
                         "a uint", bounds=Bounds(0, 2**32 - 1))
    frames: int = _setting(1, "frames to render; the last is written", bounds=Bounds(1))
    fps: float = _setting(30.0, "frames per second: the animation time of frame i is i / fps",
                          bounds=POSITIVE)
    exposure: float | None = _setting(None, "pre-exposure", bounds=POSITIVE,
                                      unset="automatic")
    projection: str = _setting("hemisphere_ring", "how T is projected onto the normal "
                               "(ALGORITHM.md section 4; document is the document's own)",
                               choices=PROJECTIONS, viewer_key="J")
    chroma: str = _setting("irradiance", "how T's CoCg weights each sample (ALGORITHM.md "
                           "section 4c): document, like Y (by L/pdf, so grazing "
                           "cosine-sampled samples dominate the colour), or irradiance, by "
                           "its cosine to Ng (then the colour on N = Ng is rgb's exactly)",
                           choices=CHROMAS)
    sh_irradiance: str = _setting("nonlinear", "how --encoding sh turns its L1 coefficients "
                                  "into irradiance: nonlinear, Geomerics' reconstruction "
                                  "(Hazel 2010; exact for one direction, never negative), or "
                                  "linear, the clamped-cosine convolution of Quake II RTX "
                                  "(ALGORITHM.md section 4d)", choices=SH_IRRADIANCES)
    sampling: str = _setting("cosine", "the primary hit's hemisphere rays (sky, first "
                             "bounce): cosine or uniform around Ng, guided: a vMF lobe "
                             "fitted to the last frames' hemisphere samples (a T of "
                             "them) and at least half cosine, or guided_histogram: a 4 x 4 "
                             "histogram of them over bins of equal cosine measure and half "
                             "cosine (ALGORITHM.md section 6); deeper bounces stay cosine",
                             choices=SAMPLINGS)
    sampling_guide: str = _setting("hemisphere", "what --sampling guided's lobe (and "
                                   "guided_histogram's bins) is fitted "
                                   "to: hemisphere, the hemisphere rays' samples alone "
                                   "(the sun, area lights and environment sampled by "
                                   "next-event estimation left out), or all, every sample "
                                   "of the pixel's T (ALGORITHM.md section 6)",
                                   choices=("hemisphere", "all"))
    precision: str = _setting("fp16", "T storage precision; fp16 is the document's "
                              "mediump layout", choices=PRECISIONS)
    encoding: str = _setting("t", "lighting signal: t (the document's), sh (SH L1) or rgb",
                             choices=ENCODINGS, viewer_key="T")
    denoise: str = _setting("svgf", "denoiser", choices=("svgf", "none"), viewer_key="N")
    atrous_iterations: int = _setting(5, "a-trous steps of SVGF", bounds=Bounds(0, 8))
    atrous_max_spacing: int = _setting(1, "the largest tap spacing of an a-trous step: step i "
                                       "uses min(2^i, this); 1 filters 5x5 at spacing 1 "
                                       "every step", bounds=Bounds(1, 128))
    atrous_kernel: str = _setting("5x5", "an a-trous step's taps: 5x5, SVGF's B3 spline; "
                                  "3x3, the binomial (1/4, 1/2, 1/4)^2 (two steps of it "
                                  "at spacing 1 are one B3 step), 9 taps instead of 25",
                                  choices=ATROUS_KERNELS)
    atrous_staging: str = _setting("textures", "where an a-trous step's invocation, which "
                                   "filters 2x2 pixels a spacing apart, reads their taps: "
                                   "textures, or a tile staged in shared memory (the same "
                                   "image; which is faster depends on the CPU under "
                                   "llvmpipe, docs/bench/llvmpipe_loads.md)",
                                   choices=("textures", "shared"))
    variance: str = _setting("moments", "SVGF's luminance moments, or t: the document's "
                             "estimate from T", choices=VARIANCE_SOURCES, viewer_key="V")
    variance_scale: str = _setting("mean", "the a-trous luminance stop's variance: of the "
                                   "temporally blended mean (x 1/n, then x alpha/(2-alpha)) "
                                   "or of one sample (SVGF's)", choices=VARIANCE_SCALES)
    variance_fallback_radius: int = _setting(1, "the moments' spatial estimate while the "
                                             "history is shorter than 4 frames: a (2r + "
                                             "1)^2 window (3: SVGF's 7x7)",
                                             bounds=Bounds(1, 3))
    variance_motion_scale: float = _setting(0.12, "the a-trous variance x this where the pixel "
                                            "moved: reprojected moments there hold the "
                                            "signal's spread over the pixel, not only noise "
                                            "(1: off)", bounds=Bounds(0.0, 1.0,
                                                                      low_open=True))
    variance_history_boost: float = _setting(16.0, "the a-trous variance x max(1, this / n) "
                                             "on an n-frame history: a short history (a "
                                             "restart, a light that changes every frame) "
                                             "filters harder (0: off)", bounds=NON_NEGATIVE)
    alpha: float = _setting(0.2, "temporal blend floor for the signal, as in the SVGF paper "
                            "(asvgf: where the gradient has no sample)",
                            bounds=Bounds(0.0, 1.0, low_open=True))
    alpha_motion: float = _setting(0.5, "temporal blend floor where the pixel moved, at an "
                                   "image 128 pixels high (times sqrt(128 / height) on a "
                                   "taller one): its history is resampled at a sub-pixel "
                                   "shift, which spreads it over the pixel (0: alpha's; "
                                   "asvgf: the gradient's alpha around it may raise it)",
                                   bounds=UNIT_INTERVAL)
    temporal: str = _setting("asvgf", "temporal blend floor: svgf, the constant alpha; asvgf, "
                             "a per-pixel alpha from temporal gradients (A-SVGF, HPG 2018): "
                             "1/64 where nothing changes, up to 1 where the light changed "
                             "(a moving pixel: at least alpha_motion)",
                             choices=TEMPORAL_FILTERS)
    alpha_moments: float = _setting(0.2, "temporal blend floor for the luminance moments",
                                    bounds=Bounds(0.0, 1.0, low_open=True))
    sigma_z: float = _setting(1.0, "a-trous edge-stopping on depth", bounds=NON_NEGATIVE)
    sigma_n: float = _setting(128.0, "a-trous edge-stopping exponent on geometric "
                              "normals", bounds=NON_NEGATIVE)
    sigma_l: float = _setting(4.0, "a-trous edge-stopping on luminance, scaled by the "
                              "filtered standard deviation", bounds=POSITIVE)
    luma_stop_own: float = _setting(4.0, "the a-trous luminance stop's variance at most this x "
                                    "the centre's own (widened where its deviation is a "
                                    "large part of its luma), so a bright neighbour's noise "
                                    "does not open the stop of a certain dark pixel; a "
                                    "centre of variance 0 keeps the 3x3 blur (0: off, "
                                    "SVGF's blur alone)", bounds=NON_NEGATIVE)
    feedback: str = _setting("temporal", "the next frame's history: the temporal result, or "
                             "the first a-trous output (SVGF's)",
                             choices=("temporal", "atrous"))
    moments_reprojection: str = _setting("nearest", "the luminance moments' history: the "
                                         "valid tap of largest bilinear weight, or the "
                                         "bilinear mix (SVGF's)",
                                         choices=("nearest", "bilinear"))
    history_resampling: str = _setting("bilinear", "the reprojected history's filter: the "
                                       "2x2 bilinear taps, or the 4x4 Catmull-Rom taps "
                                       "clamped to the bilinear taps' range where all pass "
                                       "the reprojection tests (sharper under motion)",
                                       choices=("bilinear", "catmull_rom"))
    history_rescale: str = _setting("gradient", "asvgf, where the pixel did not move and "
                                    "the gradient has a sample: the reprojected history x "
                                    "the strata's filtered luma ratio now / before "
                                    "(gradient), so it follows a changing light, or as it "
                                    "is (none)", choices=("gradient", "none"))
    history_clamp: float = _setting(0.0, "history rectification: the reprojected history's "
                                    "linear luma clamped to the current 3x3 mean +- this "
                                    "many standard deviations (0: off)", bounds=NON_NEGATIVE)
    firefly_clamp: float = _setting(0.0, "the denoiser's input sample's luma clamped to this "
                                    "x max(history luma, 8-neighbour mean) (0: off; never "
                                    "in --accumulate)", bounds=NON_NEGATIVE)
    poison: float = _setting(0.0, "debug: the fraction of lighting samples replaced by NaN, "
                             "+Inf or -Inf", bounds=UNIT_INTERVAL)


# ---------------------------------------------------------------------------------------
# Options: one [render] key and one command-line flag each, setting one field (two: size)


@dataclass(frozen=True)
class Option:
    key: str                  # the [render] key
    fields: tuple[str, ...]   # the RenderSettings fields it sets
    kind: type                # int, float or str
    optional: bool            # the field may be None (the `unset` meaning)
    setting: Setting

    @property
    def help(self) -> str:
        return "; ".join(_FIELDS[name].metadata["setting"].help for name in self.fields)

    @property
    def flag(self) -> str:
        return "--" + self.key.replace("_", "-")

    @property
    def default(self) -> Any:
        values = tuple(_FIELDS[name].default for name in self.fields)
        return values if len(values) > 1 else values[0]

    @property
    def metavar(self) -> str:
        if self.setting.choices:
            return "{" + ",".join(self.setting.choices) + "}"
        if len(self.fields) == 2:
            return "WxH"
        return "N" if self.kind is int else "X"

    def expected(self) -> str:
        """'an integer in [0, 4]', '"fp16" or "fp32"', '2 integers in [1, 16384]'."""
        if self.setting.choices:
            return describe_choices(self.setting.choices)
        assert self.setting.bounds is not None, self.key
        return self.setting.bounds.describe(len(self.fields), self.kind is int)

    def default_text(self, toml: bool = False) -> str:
        """The default as a scene file writes it (`toml`) or as the command line does."""
        value = self.default
        if value is None:
            return self.setting.unset
        if isinstance(value, tuple):
            return f"[{', '.join(map(str, value))}]" if toml else "x".join(map(str, value))
        if isinstance(value, str):
            return f'"{value}"' if toml else value
        return str(value)

    def read(self, table: dict[str, Any], key: str, where: str) -> dict[str, Any]:
        """The fields this option sets, from table[key]; SceneError('<where.key>: ...')
        when the value is not what `expected` says. The [render] reader and the command
        line both come here."""
        if self.kind is str:
            return {self.fields[0]: read_str(table, key, where, choices=self.setting.choices)}
        integer = self.kind is int
        if len(self.fields) > 1:
            values = read_vector(table, key, where, len(self.fields), self.setting.bounds,
                                 integer=integer)
            return {name: self.kind(v) for name, v in zip(self.fields, values, strict=True)}
        number = read_number(table, key, where, self.setting.bounds, integer=integer)
        return {self.fields[0]: self.kind(number)}

    def from_text(self, text: str) -> Any:
        """A command-line value as TOML would hold it: a number or [W, H] where the text
        spells one, else the text itself, which the reader then refuses by name."""
        if self.kind is str:
            return text
        if len(self.fields) > 1:
            parts = [_number(part) for part in text.lower().split("x")]
            return parts if all(not isinstance(p, str) for p in parts) else text
        return _number(text)


def _number(text: str) -> Any:
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


_FIELDS = {f.name: f for f in dataclasses.fields(RenderSettings)}


def _options() -> tuple[Option, ...]:
    hints = typing.get_type_hints(RenderSettings)
    grouped: dict[str, list[str]] = {}
    for name, f in _FIELDS.items():
        grouped.setdefault(f.metadata["setting"].key or name, []).append(name)
    options = []
    for key, names in grouped.items():
        kinds = [a for a in typing.get_args(hints[names[0]]) if a is not type(None)]
        kind = kinds[0] if kinds else hints[names[0]]
        options.append(Option(key, tuple(names), kind, bool(kinds),
                              _FIELDS[names[0]].metadata["setting"]))
    return tuple(options)


OPTIONS: tuple[Option, ...] = _options()
OPTION_OF_FIELD: dict[str, Option] = {name: o for o in OPTIONS for name in o.fields}


def setting(name: str) -> Setting:
    """The declaration of RenderSettings field `name`."""
    return OPTION_OF_FIELD[name].setting


def default(name: str) -> Any:
    """The RenderSettings default of field `name`."""
    return _FIELDS[name].default


def viewer_switches() -> dict[str, str]:
    """Viewer key -> the field it cycles through its choices."""
    return {o.setting.viewer_key: o.fields[0] for o in OPTIONS if o.setting.viewer_key}


def next_choice(settings: RenderSettings, name: str) -> str:
    """The choice after the current one of field `name`, wrapping around."""
    choices = setting(name).choices
    return choices[(choices.index(getattr(settings, name)) + 1) % len(choices)]


# ---------------------------------------------------------------------------------------
# The [render] table and the command line


def settings_from_table(table: dict[str, Any], where: str) -> RenderSettings:
    """RenderSettings from a scene's [render] table; keys left out keep their defaults."""
    check_keys(table, where, [o.key for o in OPTIONS])
    values: dict[str, Any] = {}
    for option in OPTIONS:
        if option.key in table:
            values.update(option.read(table, option.key, where))
    return RenderSettings(**values)


def add_flags(parser: Any, options: tuple[Option, ...]) -> None:
    """One flag per option on `parser` (an ArgumentParser or a group of one). Values stay
    text here and are read by `changes_from_args`, so a bad value gets the [render]
    reader's one-line message, naming the flag. The help gives the range (choices are in
    the metavar) and the default."""
    for option in options:
        values = "" if option.setting.choices else option.expected() + (
            f" or auto ({option.setting.unset})" if option.optional else "") + "; "
        parser.add_argument(option.flag, dest=option.key, metavar=option.metavar,
                            help=f"{option.help} ({values}default: the scene's value, "
                                 f"else {option.default_text()})")


def changes_from_args(args: argparse.Namespace, options: tuple[Option, ...]) -> dict[str, Any]:
    """The fields the flags of `add_flags` set; SceneError('--flag: expected ..., got ...')
    for a value the [render] table would refuse too."""
    changes: dict[str, Any] = {}
    for option in options:
        text = getattr(args, option.key)
        if text is None:
            continue
        if option.optional and text == "auto":
            changes.update(dict.fromkeys(option.fields))
        else:
            changes.update(option.read({option.flag: option.from_text(text)}, option.flag, ""))
    return changes


# ---------------------------------------------------------------------------------------
# The table of settings in assets/README.md

TABLE_BEGIN, TABLE_END = "<!-- settings:begin -->", "<!-- settings:end -->"


def settings_table() -> list[str]:
    """The markdown table of every setting, one row per [render] key."""
    lines = ["| TOML key | CLI flag | type | default | range / choices | viewer key | help |",
             "|---|---|---|---|---|---|---|"]
    for o in OPTIONS:
        kind = o.kind.__name__ + ("" if len(o.fields) == 1 else f" x{len(o.fields)}")
        if o.optional:
            kind += " or unset"
        values = o.expected() + (f", or unset ({o.setting.unset})" if o.optional else "")
        default_cell = (f"`{o.default_text(toml=True)}`" if o.default is not None
                        else f"unset: {o.setting.unset}")
        lines.append(f"| `{o.key}` | `{o.flag} {o.metavar}` | {kind} | {default_cell} | "
                     f"{values} | "
                     f"{o.setting.viewer_key or '-'} | {o.help} |")
    return lines


def readme_with_table(text: str) -> str:
    """`text` (assets/README.md) with the section between the markers regenerated."""
    if TABLE_BEGIN not in text or TABLE_END not in text:
        raise ValueError(f"no {TABLE_BEGIN} ... {TABLE_END} section")
    section = "\n".join([TABLE_BEGIN, "<!-- generated by `python -m app.settings --readme "
                         "assets/README.md`; do not edit by hand -->", "",
                         *settings_table(), "", TABLE_END])
    return (text[:text.index(TABLE_BEGIN)] + section
            + text[text.index(TABLE_END) + len(TABLE_END):])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m app.settings",
                                     description="print the table of settings (markdown)")
    parser.add_argument("--readme", type=Path,
                        help="instead, rewrite this file's section between the markers")
    args = parser.parse_args(argv)
    if args.readme is None:
        print("\n".join(settings_table()))
    else:
        from app.output import write_text

        write_text(args.readme, readme_with_table(args.readme.read_text()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
