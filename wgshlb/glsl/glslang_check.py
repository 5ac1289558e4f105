"""Compiling an assembled shader with glslang, the Khronos reference compiler, for targets
wgpu cannot run (gl): its errors, and those of an OpenGL driver's compile log, are put at
the user's lines through the source map."""

from __future__ import annotations

import os
import re
import shutil
import subprocess

from wgshlb.diagnostics import Diagnostic, at
from wgshlb.glsl.assemble import AssembledShader

GLSLANG = "glslangValidator"
TIMEOUT_SECONDS = 60  # glslang has no known hang; a stuck one must not stop `check`

_ERROR = re.compile(r"^ERROR: \d+:(?P<line>\d+): '(?P<token>[^']*)' : (?P<message>.*?)\s*$",
                    re.M)
# Mesa's log: `0:105(9): error: `Diffuse' undeclared`. Its column is not the character's
# (it counts from the statement), so the name quoted in the message places the error.
_DRIVER_ERROR = re.compile(r"^\d+:(?P<line>\d+)\(\d+\): error: (?P<message>.*?)\s*$", re.M)
_DRIVER_QUOTED = re.compile(r"`(\w+)'")


class GlslangUnavailable(RuntimeError):
    """glslangValidator is not installed (the message says how to install it)."""


def _byte_offset(glsl: str, line: int, token: str) -> int:
    """The UTF-8 byte offset of `token` on 1-based `line` of `glsl` (the line's first
    character past its indentation when the token is not there)."""
    lines = glsl.split("\n")
    line = min(max(line, 1), len(lines))
    start = sum(len(text) + 1 for text in lines[: line - 1])
    found = re.search(rf"(?<!\w){re.escape(token)}(?!\w)", lines[line - 1]) if token else None
    offset = start + (found.start() if found else 0)
    if not found:  # the line's first character, past its indentation
        offset += len(lines[line - 1]) - len(lines[line - 1].lstrip())
    return len(glsl[:offset].encode("utf-8"))


def glslang_diagnostics(assembled: AssembledShader, stage: str = "frag") -> list[Diagnostic]:
    """Diagnostics at the user's lines for what glslang refuses under the target's
    semantics (`Dialect.glslang_options`); empty when it compiles."""
    if shutil.which(GLSLANG) is None:
        raise GlslangUnavailable(f"{GLSLANG} not found: checking the '{assembled.target.name}'"
                                 " target compiles with glslang; install glslang-tools")
    options = list(assembled.target.dialect.glslang_options)
    if "-V" in options:
        options += ["-o", os.devnull]  # else SPIR-V is written to the current folder
    result = subprocess.run([GLSLANG, *options, "--stdin", "-S", stage],
                            input=assembled.glsl, capture_output=True, text=True,
                            timeout=TIMEOUT_SECONDS, check=False)
    if result.returncode == 0:
        return []
    diagnostics = [
        assembled.locate(_byte_offset(assembled.glsl, int(match["line"]), match["token"]),
                         f"{match['message']} '{match['token']}' (glslang)"
                         if match["token"] else f"{match['message']} (glslang)")
        for match in _ERROR.finditer(result.stdout)
        if match["message"] != "compilation terminated"
    ]
    output = (result.stdout + result.stderr).strip().splitlines()
    return diagnostics or [at(assembled.shader.source, assembled.shader.offset,
                              f"glslang refuses the shader: {output[-1] if output else '?'}")]


def driver_diagnostics(assembled: AssembledShader, log: str) -> list[Diagnostic]:
    """Diagnostics at the user's lines for the errors of an OpenGL driver's compile log of
    `assembled` (Mesa's format); empty when the log has none it can place. One a line:
    the first, as the others follow from it (`operands ... must be numeric`)."""
    diagnostics: dict[int, Diagnostic] = {}
    for match in _DRIVER_ERROR.finditer(log):
        line, message = int(match["line"]), match["message"]
        quoted = _DRIVER_QUOTED.search(message)
        token = quoted[1] if quoted else ""
        text = _DRIVER_QUOTED.sub(r"'\1'", message)
        diagnostics.setdefault(line, assembled.locate(
            _byte_offset(assembled.glsl, line, token), f"{text} (the OpenGL driver)"))
    return list(diagnostics.values())
