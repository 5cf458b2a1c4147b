"""GLSL composition (#include, #define permutations) and a per-permutation program cache.

Every included file is entered and left with a `#line` directive whose line number carries the
file's index (index * LINE_STRIDE + line): Mesa ignores #line's source-string number in its
diagnostics, so the line number alone must say which file it is. The driver's line is mapped
back to `shaders/<file>:<line>`.
Every program starts with what Python and GLSL share (app/shared.py: enumeration names,
limits, bindings, workgroup size), then the permutation's own defines.
Set TLIGHT_DUMP_SHADERS=1 to print the composed source with line numbers on a failure.
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import moderngl

from app.paths import SHADER_DIR
from app.shared import glsl_defines

DefineValue = int | float | bool | str
Defines = Mapping[str, DefineValue]

_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$')
_VERSION = re.compile(r"^\s*#\s*version\b")
# Mesa: "0:12(3): error: ...", NVIDIA: "0(12) : error C0000: ...", AMD/Intel: "ERROR: 0:12: ..."
_DIAGNOSTIC = re.compile(r"(?:ERROR: |WARNING: )?(\d+)[:(](\d+)\)?(?:\(\d+\))?\s*:\s*(.*)")
LINE_STRIDE = 100_000  # no shader file is this long


def _line_directive(index: int, line: int) -> str:
    return f"#line {index * LINE_STRIDE + line} {index}"


class ShaderError(RuntimeError):
    """A GLSL problem, reported as `shaders/<file>:<line>: <message>` lines."""


@dataclass(frozen=True)
class ComposedSource:
    text: str
    files: tuple[str, ...]  # source-string index -> path relative to the shader root

    def locate(self, driver_log: str) -> str:
        """Rewrite the driver's `<index>:<line>` references into `shaders/<file>:<line>`."""
        lines = []
        for raw in driver_log.splitlines():
            match = _DIAGNOSTIC.search(raw)
            if match:
                index, line = divmod(int(match.group(2)), LINE_STRIDE)
                name = self.files[index] if index < len(self.files) else f"<source {index}>"
                lines.append(f"shaders/{name}:{line}: {match.group(3).strip()}")
        return "\n".join(lines)


def _format_define(value: DefineValue) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value) if "e" in repr(value) or "." in repr(value) else f"{value}.0"
    return str(value)


SHARED_DEFINES: dict[str, DefineValue] = glsl_defines()


def _define_lines(defines: Defines | None) -> list[str]:
    """The shared defines, then the permutation's (sorted); a permutation may not redefine
    a shared name."""
    clash = sorted(set(defines or {}) & set(SHARED_DEFINES))
    if clash:
        raise ShaderError(f"defines {clash}: these names come from app/shared.py")
    return [f"#define {k} {_format_define(v)}"
            for group in (SHARED_DEFINES, dict(sorted((defines or {}).items())))
            for k, v in group.items()]


def compose(name: str, defines: Defines | None = None, root: Path = SHADER_DIR) -> ComposedSource:
    """Resolve includes (each file once) and insert defines right after `#version`."""
    files: list[str] = []
    included: set[str] = set()
    out: list[str] = []

    def emit(rel: str, parent: int | None) -> None:
        path = root / rel
        if not path.is_file():
            raise ShaderError(f"shaders/{rel}: no such shader file")
        index = len(files)
        files.append(rel)
        included.add(rel)
        out.append(_line_directive(index, 1))
        for number, line in enumerate(path.read_text().splitlines(), start=1):
            if _VERSION.match(line):
                if parent is not None:
                    raise ShaderError(f"shaders/{rel}:{number}: #version in an included file")
                out[-1:] = [line, *_define_lines(defines), _line_directive(index, number + 1)]
                continue
            match = _INCLUDE.match(line)
            if match:
                target = match.group(1)
                if target not in included:
                    emit(target, index)
                out.append(_line_directive(index, number + 1))
                continue
            out.append(line)

    emit(name, None)
    if not out or not _VERSION.match(out[0]):
        raise ShaderError(f"shaders/{name}:1: expected #version as the first line")
    return ComposedSource("\n".join(out) + "\n", tuple(files))


def _failure(stage_sources: Mapping[str, ComposedSource], exc: Exception) -> ShaderError:
    log = str(exc)
    located = "\n".join(src.locate(log) for src in stage_sources.values())
    # A link error or an unparsable log still names the files involved.
    names = ", ".join(f"shaders/{s.files[0]}" for s in stage_sources.values())
    message = located or f"{names}: {' '.join(log.split())}"
    if os.environ.get("TLIGHT_DUMP_SHADERS"):
        for src in stage_sources.values():
            numbered = (f"{i + 1:5d}  {ln}" for i, ln in enumerate(src.text.splitlines()))
            print("\n".join(numbered), file=sys.stderr)
    return ShaderError(message)


@dataclass(frozen=True)
class ProgramInfo:
    """What a compiled program was made from (kept as its moderngl `extra`)."""

    files: tuple[str, ...]              # its stages' shader files
    defines: dict[str, DefineValue]     # every define: shared ones and the permutation's


def _info(names: tuple[str, ...], defines: Defines | None) -> ProgramInfo:
    return ProgramInfo(names, {**SHARED_DEFINES, **(defines or {})})


class ProgramCache:
    """Compiles each (shader files, defines) permutation once per context; a program's
    `extra` is its ProgramInfo, for checks on what a permutation compiles out."""

    def __init__(self, ctx: moderngl.Context, root: Path = SHADER_DIR) -> None:
        self.ctx = ctx
        self.root = root
        self._programs: dict[tuple, moderngl.ComputeShader | moderngl.Program] = {}

    @staticmethod
    def _key(names: tuple[str, ...], defines: Defines | None) -> tuple:
        return names, tuple(sorted((defines or {}).items()))

    def compute(self, name: str, defines: Defines | None = None) -> moderngl.ComputeShader:
        key = self._key((name,), defines)
        if key not in self._programs:
            source = compose(name, defines, self.root)
            try:
                self._programs[key] = self.ctx.compute_shader(source.text)
            except moderngl.Error as exc:
                raise _failure({"compute": source}, exc) from None
            self._programs[key].extra = _info((name,), defines)
        return self._programs[key]  # type: ignore[return-value]

    def program(self, vertex: str, fragment: str, defines: Defines | None = None
                ) -> moderngl.Program:
        key = self._key((vertex, fragment), defines)
        if key not in self._programs:
            sources = {"vertex": compose(vertex, defines, self.root),
                       "fragment": compose(fragment, defines, self.root)}
            try:
                self._programs[key] = self.ctx.program(
                    vertex_shader=sources["vertex"].text, fragment_shader=sources["fragment"].text)
            except moderngl.Error as exc:
                raise _failure(sources, exc) from None
            self._programs[key].extra = _info((vertex, fragment), defines)
        return self._programs[key]  # type: ignore[return-value]

    def release(self) -> None:
        for program in self._programs.values():
            program.release()
        self._programs.clear()
