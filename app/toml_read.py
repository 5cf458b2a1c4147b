"""Strict readers for TOML values, shared by the scene loader and the [render] table.

Every reader takes `where`, the key path of the table it reads from ("" for the document
root, "meshes[2]", "camera.keyframes[0]"), and raises SceneError("<key path>: <problem>").
load_scene puts the file name in front, so people get '<file>: <key path>: <problem>'.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass
from typing import Any, NoReturn

import numpy as np


class SceneError(Exception):
    """One line for people: '<file>: <key path>: <problem>'."""


@dataclass(frozen=True)
class Bounds:
    """The range a number must lie in; also says so in words for error messages."""

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False  # True excludes `low` itself
    high_open: bool = False

    def contains(self, x: float) -> bool:
        above = x > self.low if self.low_open else x >= self.low
        below = x < self.high if self.high_open else x <= self.high
        return above and below

    def describe(self, count: int, integer: bool) -> str:
        """'a positive number', '3 numbers in [0, 1]', 'an integer >= 1', ..."""
        noun = ("integer" if integer else "number") + ("" if count == 1 else "s")
        prefix = suffix = ""
        if self.low == 0 and self.high == math.inf:
            prefix = "positive " if self.low_open else "non-negative "
        elif self.high == math.inf and self.low > -math.inf:
            suffix = f" {'>' if self.low_open else '>='} {_number_text(self.low)}"
        elif self.low == -math.inf and self.high < math.inf:
            suffix = f" {'<' if self.high_open else '<='} {_number_text(self.high)}"
        elif self.low > -math.inf:
            suffix = (f" in {'(' if self.low_open else '['}{_number_text(self.low)}, "
                      f"{_number_text(self.high)}{')' if self.high_open else ']'}")
        words = prefix + noun + suffix
        if count != 1:
            return f"{count} {words}"
        return f"{'an' if words[0] in 'aeiou' else 'a'} {words}"


ANY = Bounds()
POSITIVE = Bounds(0.0, low_open=True)
NON_NEGATIVE = Bounds(0.0)
UNIT_INTERVAL = Bounds(0.0, 1.0)
REQUIRED: Any = object()  # default= value meaning "the key must be present"


def _number_text(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def show(value: object) -> str:
    """A TOML value (or a vector read from one) as TOML writes it, shortened, for messages."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, str):
        text = '"' + value.replace('"', '\\"') + '"'
    elif isinstance(value, list):
        text = "[" + ", ".join(show(item) for item in value) + "]"
    elif isinstance(value, np.ndarray):  # a vector already read; %g hides float32 noise
        text = "[" + ", ".join(f"{x:.7g}" for x in value.tolist()) + "]"
    elif isinstance(value, dict):
        text = "a table"
    else:  # int, float (repr spells nan/inf as TOML does), dates and times
        text = str(value)
    return text if len(text) <= 60 else text[:57] + "..."


def fail(where: str, problem: str) -> NoReturn:
    raise SceneError(f"{where}: {problem}")


def key_path(where: str, key: str | int) -> str:
    """The key path of `key` (a table key or an array index) inside the value at `where`."""
    if isinstance(key, int):
        return f"{where}[{key}]"
    return f"{where}.{key}" if where else key


def check_keys(table: dict[str, Any], where: str, allowed: Collection[str]) -> None:
    for key in table:
        if key not in allowed:
            fail(key_path(where, key), f"unknown key; allowed keys: {', '.join(allowed)}")


# Numbers end up in float32 arrays and GPU buffers, so anything float32 cannot hold is
# rejected here, where the message can still name the key: too large, and also so small
# that it would become 0 (GPUs flush denormals), which would let a positive scale through.
_FLOAT32_MAX = float(np.finfo(np.float32).max)
_FLOAT32_TINY = float(np.finfo(np.float32).tiny)


def _is_number(value: object, bounds: Bounds, integer: bool) -> bool:
    # bool is a subclass of int, but `true` is never a number in a scene file
    kinds = (int,) if integer else (int, float)
    return (isinstance(value, kinds) and not isinstance(value, bool)
            and abs(value) <= _FLOAT32_MAX  # False for nan and inf too
            and (value == 0 or abs(value) >= _FLOAT32_TINY)
            and bounds.contains(value))


def _absent(key: str, where: str, default: Any, expected: str) -> Any:
    """What a reader returns for a key the table lacks: its default, unless required."""
    if default is REQUIRED:
        fail(key_path(where, key), f"missing required key; expected {expected}")
    return default


def read_number(table: dict[str, Any], key: str, where: str, bounds: Bounds = ANY, *,
                default: Any = REQUIRED, integer: bool = False) -> Any:
    """A finite number (int or float; int only when `integer`) within `bounds`."""
    expected = bounds.describe(1, integer)
    if key not in table:
        return _absent(key, where, default, expected)
    value = table[key]
    if not _is_number(value, bounds, integer):
        fail(key_path(where, key), f"expected {expected}, got {show(value)}")
    return value


def _vector_value(value: object, where: str, count: int, bounds: Bounds,
                  integer: bool, expected: str) -> np.ndarray:
    if not (isinstance(value, list) and len(value) == count
            and all(_is_number(item, bounds, integer) for item in value)):
        fail(where, f"expected {expected}, got {show(value)}")
    return np.array(value, dtype=np.int64 if integer else np.float32)


def read_vector(table: dict[str, Any], key: str, where: str, count: int = 3,
                bounds: Bounds = ANY, *, default: Any = REQUIRED,
                integer: bool = False) -> np.ndarray:
    """`count` finite numbers within `bounds`: float32 array, or int64 when `integer`."""
    expected = bounds.describe(count, integer)
    if key not in table:
        return _absent(key, where, default, expected)
    value = table[key]
    return _vector_value(value, key_path(where, key), count, bounds, integer, expected)


def read_number_or_vector(table: dict[str, Any], key: str, where: str, bounds: Bounds, *,
                          default: Any = REQUIRED) -> np.ndarray:
    """One number meaning the same on all 3 axes, or 3 numbers: a float32 (3,) array."""
    expected = f"{bounds.describe(1, False)} or {bounds.describe(3, False)}"
    if key not in table:
        return _absent(key, where, default, expected)
    value = table[key]
    if isinstance(value, list):
        return _vector_value(value, key_path(where, key), 3, bounds, False, expected)
    if not _is_number(value, bounds, False):
        fail(key_path(where, key), f"expected {expected}, got {show(value)}")
    return np.full(3, value, dtype=np.float32)


def describe_choices(choices: Collection[str]) -> str:
    """'"fp16" or "fp32"', as TOML spells the strings."""
    return " or ".join(f'"{c}"' for c in choices)


def read_str(table: dict[str, Any], key: str, where: str, *,
             choices: Collection[str] | None = None, default: Any = REQUIRED) -> Any:
    expected = "a string" if choices is None else describe_choices(choices)
    if key not in table:
        return _absent(key, where, default, expected)
    value = table[key]
    if not isinstance(value, str) or (choices is not None and value not in choices):
        fail(key_path(where, key), f"expected {expected}, got {show(value)}")
    return value


def read_table(table: dict[str, Any], key: str, where: str, *,
               required: bool = False) -> dict[str, Any] | None:
    """The sub-table `key`, or None when it is absent and not required."""
    if key not in table:
        return _absent(key, where, REQUIRED if required else None, "a table")
    value = table[key]
    if not isinstance(value, dict):
        fail(key_path(where, key), f"expected a table, got {show(value)}")
    return value


def read_tables(table: dict[str, Any], key: str, where: str, *,
                required: bool = False) -> list[dict[str, Any]]:
    """The array of tables `key` ([[key]] in TOML); [] when absent and not required."""
    expected = f"an array of tables ([[{key}]] sections)"
    if key not in table:
        return _absent(key, where, REQUIRED if required else [], expected)
    value = table[key]
    if not (isinstance(value, list) and all(isinstance(item, dict) for item in value)):
        fail(key_path(where, key), f"expected {expected}, got {show(value)}")
    if required and not value:
        fail(key_path(where, key), f"expected at least one entry in {expected}")
    return value
