"""Shader library: GLSL files by name, `#include` resolution, `#define` injection, a cache.

Sources live in the top-level ``shaders/`` folder, one file per stage named after its pass. A program
is identified by its stage files and a set of defines; compiled programs are cached on that key so
a settings change that only alters a uniform never recompiles. Every file gets its own source-string
number through ``#line``, so a compile error can name the file and the line it is on. Generated
includes (``records.glsl``, from :mod:`renderer.core.records`) resolve like files.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import moderngl

from renderer.core import records

SHADER_DIR = Path(os.environ.get("ISM_SHADER_DIR", Path(__file__).resolve().parents[2] / "shaders"))
GLSL_VERSION = "#version 430 core"

_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$')
# Mesa writes "0:12(5): error", NVIDIA "0(12) : error": source number, then line.
_ERROR_LOCATION = re.compile(r"(\d+)[:(](\d+)\)?")

Defines = tuple[tuple[str, str], ...]

# Include files made from Python, so layouts and sizes are stated once (renderer/core/records.py).
GENERATED_INCLUDES = {"records.glsl": records.glsl_header}


class ShaderError(RuntimeError):
    """A shader failed to load or compile; the message names the file and line."""


def normalize_defines(defines: dict[str, object] | None) -> Defines:
    """A hashable, order-independent form of a defines mapping (bools become 0/1)."""
    if not defines:
        return ()
    return tuple(sorted((k, str(int(v)) if isinstance(v, bool) else str(v)) for k, v in defines.items()))


class ShaderLibrary:
    """Loads, preprocesses and caches GLSL programs for one context."""

    def __init__(self, ctx: moderngl.Context, directory: Path = SHADER_DIR) -> None:
        self.ctx = ctx
        self.directory = directory
        self._programs: dict[tuple[tuple[str, ...], Defines], moderngl.Program | moderngl.ComputeShader] = {}

    # -- preprocessing ----------------------------------------------------------------------------
    def preprocess(self, name: str, defines: Defines = ()) -> tuple[str, list[str]]:
        """Resolve includes and prepend defines.

        Returns the source and the list of files, indexed by their ``#line`` source number.
        """
        files: list[str] = []
        body = self._expand(name, files, stack=())
        header = [GLSL_VERSION] + [f"#define {key} {value}" for key, value in defines]
        return "\n".join(header) + "\n" + body, files

    def _expand(self, name: str, files: list[str], stack: tuple[str, ...]) -> str:
        if name in stack:
            raise ShaderError(f"include cycle: {' -> '.join(stack + (name,))}")
        if name in GENERATED_INCLUDES:
            text = GENERATED_INCLUDES[name]()
        else:
            path = self.directory / name
            if not path.is_file():
                where = f" (included from {stack[-1]})" if stack else ""
                raise ShaderError(f"shader file not found: {path}{where}")
            text = path.read_text()
        files.append(name)
        number = len(files) - 1
        out = [f"#line 1 {number}"]
        for line_no, line in enumerate(text.splitlines(), start=1):
            match = _INCLUDE.match(line)
            if match:
                out.append(self._expand(match.group(1), files, stack + (name,)))
                out.append(f"#line {line_no + 1} {number}")
            else:
                out.append(line)
        return "\n".join(out)

    # -- compilation ------------------------------------------------------------------------------
    def program(self, vertex: str, fragment: str, defines: dict[str, object] | None = None,
                tessellation: tuple[str, str] | None = None) -> moderngl.Program:
        """A vertex + fragment program (with `tessellation`, its control and evaluation shaders between
        them: drawn as patches), compiled once per (files, defines)."""
        key_defines = normalize_defines(defines)
        names = (vertex, *(tessellation or ()), fragment)
        key = (names, key_defines)
        if key not in self._programs:
            stage_names = ("vertex", "tess_control", "tess_evaluation", "fragment") if tessellation else (
                "vertex", "fragment")
            sources = {stage: self.preprocess(name, key_defines)
                       for stage, name in zip(stage_names, names, strict=True)}
            try:
                self._programs[key] = self.ctx.program(**{f"{stage}_shader": source
                                                          for stage, (source, _) in sources.items()})
            except Exception as exc:
                stages = {stage: files for stage, (_, files) in sources.items()}
                raise ShaderError(_locate(str(exc), stages, " + ".join(names))) from None
        program = self._programs[key]
        assert isinstance(program, moderngl.Program)
        return program

    def compute(self, name: str, defines: dict[str, object] | None = None) -> moderngl.ComputeShader:
        """A compute shader, compiled once per (file, defines)."""
        key_defines = normalize_defines(defines)
        key = ((name,), key_defines)
        if key not in self._programs:
            source, files = self.preprocess(name, key_defines)
            try:
                self._programs[key] = self.ctx.compute_shader(source)
            except Exception as exc:
                raise ShaderError(_locate(str(exc), {"compute": files}, name)) from None
        shader = self._programs[key]
        assert isinstance(shader, moderngl.ComputeShader)
        return shader

    def release(self) -> None:
        for program in self._programs.values():
            program.release()
        self._programs.clear()


def _locate(log_text: str, stage_files: dict[str, list[str]], what: str) -> str:
    """Rewrite the compiler's "source:line" locations as "file:line".

    moderngl heads each stage's log with the stage name ("fragment_shader"), which tells
    which stage's file list the source numbers refer to.
    """
    files = next(iter(stage_files.values()))
    lines = []
    for line in log_text.splitlines():
        for stage, stage_list in stage_files.items():
            if line.strip().lower().startswith(stage):
                files = stage_list
        match = _ERROR_LOCATION.search(line)
        if match and int(match.group(1)) < len(files):
            line = f"{files[int(match.group(1))]}:{match.group(2)}: {line[match.end():].lstrip(' :')}"
        lines.append(line)
    return f"compiling {what} failed:\n" + "\n".join(lines)
