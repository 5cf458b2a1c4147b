"""Settings declared once (app/settings.py): every RenderSettings field reaches a [render] key,
a flag of `tlight render`, the help, and the generated table; the scene file and the command
line refuse the same values with the same one-line message."""

from __future__ import annotations

import dataclasses
import math
import re

import pytest

from app.cli import VIEW_OPTIONS, main
from app.paths import ASSET_DIR, SCENE_DIR
from app.scene import SceneError
from app.settings import (
    OPTION_OF_FIELD,
    OPTIONS,
    Option,
    RenderSettings,
    next_choice,
    readme_with_table,
    settings_from_table,
    viewer_switches,
)

CORNELL = str(SCENE_DIR / "cornell.toml")
FIELDS = [f.name for f in dataclasses.fields(RenderSettings)]


def _help(capsys, monkeypatch, command: str) -> str:
    monkeypatch.setenv("COLUMNS", "1000")  # one line per flag: no wrapping to undo
    with pytest.raises(SystemExit):
        main([command, "--help"])
    return capsys.readouterr().out


@pytest.mark.parametrize("name", FIELDS)
def test_every_field_has_a_toml_key_and_a_flag(name: str, capsys, monkeypatch) -> None:
    option = OPTION_OF_FIELD[name]
    help_text = _help(capsys, monkeypatch, "render")
    assert re.search(rf"^\s+{re.escape(option.flag)} ", help_text, re.M), option.flag
    assert settings_from_table({}, "render") == RenderSettings()
    value = option.default if option.default is not None else 2.0
    table = {option.key: list(value) if isinstance(value, tuple) else value}
    assert getattr(settings_from_table(table, "render"), name) is not None


def _default_text(f: dataclasses.Field) -> str:
    """The default as the help should say it, from the dataclass itself."""
    if f.name in ("width", "height"):
        return f"{RenderSettings.width}x{RenderSettings.height}"
    return "automatic" if f.default is None else str(f.default)


@pytest.mark.parametrize("command", ["render", "view"])
def test_help_shows_the_dataclass_defaults(command: str, capsys, monkeypatch) -> None:
    help_text = _help(capsys, monkeypatch, command)
    options = OPTIONS if command == "render" else VIEW_OPTIONS
    for f in dataclasses.fields(RenderSettings):
        option = OPTION_OF_FIELD[f.name]
        if option not in options:
            continue
        # one flag's entry: its line and the help argparse may put on the next
        line = next(" ".join(entry.split()) for entry in re.split(r"\n(?=  -)", help_text)
                    if entry.strip().startswith(f"{option.flag} "))
        assert line.endswith(f"default: the scene's value, else {_default_text(f)})"), line
        if option.setting.bounds is not None:
            assert option.expected() in line, line


def test_view_takes_every_setting_but_size_and_frames() -> None:
    assert {o.key for o in OPTIONS} - {o.key for o in VIEW_OPTIONS} == {"size", "frames"}


# --- the same values refused by the scene file and by the command line ---------------------

def _bad_values(option: Option) -> list[object]:
    """Values just outside the option's declaration, from its bounds or choices."""
    if option.setting.choices:
        return ["nope", option.setting.choices[0].upper() + "!"]
    bounds, integer = option.setting.bounds, option.kind is int
    step = 1 if integer else 0.5
    values: list[object] = []
    if bounds.low > -math.inf:
        values.append(bounds.low if bounds.low_open else bounds.low - step)
    if bounds.high < math.inf:
        values.append(bounds.high if bounds.high_open else bounds.high + step)
    values.append(1.5 if integer else 1e300)  # not an integer; beyond float32
    if not integer:
        values.append(1e-300)  # float32 would flush it to 0
    if len(option.fields) > 1:
        return [[v, 8] for v in values]
    return values


def _as_text(value: object) -> str:
    if isinstance(value, list):
        return "x".join(str(v) for v in value)
    return str(value)


BAD = [(o, v) for o in OPTIONS for v in _bad_values(o)]


@pytest.mark.parametrize(("option", "value"), BAD,
                         ids=[f"{o.key}={_as_text(v)}" for o, v in BAD])
def test_scene_and_command_line_refuse_the_same_values(option: Option, value: object,
                                                       capsys, tmp_path) -> None:
    with pytest.raises(SceneError) as refused:
        settings_from_table({option.key: value}, "render")
    toml_message = str(refused.value)
    assert toml_message.startswith(f"render.{option.key}: expected {option.expected()}, got ")
    assert main(["render", CORNELL, "-o", str(tmp_path / "x.exr"),
                 option.flag, _as_text(value)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["tlight: error: " + toml_message.replace(f"render.{option.key}",
                                                            option.flag, 1)]
    assert not (tmp_path / "x.exr").exists()


@pytest.mark.parametrize("option", OPTIONS, ids=[o.key for o in OPTIONS])
def test_scene_and_command_line_accept_the_same_bounds(option: Option) -> None:
    """The closed ends of a range (or every choice) are accepted by both, with equal
    results."""
    from app.cli import build_parser, settings_from_args

    if option.setting.choices:
        values: list[object] = list(option.setting.choices)
    else:
        bounds = option.setting.bounds
        values = [x for x, is_open in ((bounds.low, bounds.low_open),
                                       (bounds.high, bounds.high_open))
                  if math.isfinite(x) and not is_open] or [2]
        if option.kind is int:
            values = [int(v) for v in values]
        if len(option.fields) > 1:
            values = [[v, v] for v in values]
    for value in values:
        from_table = settings_from_table({option.key: value}, "render")
        args = build_parser().parse_args(["render", CORNELL, option.flag, _as_text(value)])
        assert settings_from_args(RenderSettings(), args) == from_table, value


def test_exposure_auto_restores_automatic() -> None:
    from app.cli import build_parser, settings_from_args

    args = build_parser().parse_args(["render", CORNELL, "--exposure", "auto"])
    assert settings_from_args(RenderSettings(exposure=2.0), args).exposure is None


# --- the viewer's switches and the settings table -----------------------------------------

def test_viewer_switches_cycle_through_every_choice() -> None:
    switches = viewer_switches()
    assert set(switches.values()) == {"encoding", "projection", "variance", "denoise"}
    for name in switches.values():
        settings, seen = RenderSettings(), []
        for _ in OPTION_OF_FIELD[name].setting.choices:
            seen.append(getattr(settings, name))
            settings = dataclasses.replace(settings, **{name: next_choice(settings, name)})
        choices = list(OPTION_OF_FIELD[name].setting.choices)
        start = choices.index(getattr(RenderSettings(), name))  # from the default, in order
        assert seen == choices[start:] + choices[:start]
        assert getattr(settings, name) == getattr(RenderSettings(), name)


def test_settings_table_in_assets_readme_is_generated() -> None:
    """Regenerate with `python -m app.settings --readme assets/README.md`."""
    text = (ASSET_DIR / "README.md").read_text()
    assert text == readme_with_table(text), "assets/README.md's settings table is stale"
    for option in OPTIONS:
        assert f"| `{option.key}` | `{option.flag} " in text, option.key
