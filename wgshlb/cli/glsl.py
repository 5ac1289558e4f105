"""`wgshlb glsl`: a shader's assembled GLSL for a target (README, "Command line")."""

from __future__ import annotations

import argparse
import sys

from wgshlb.cli import options
from wgshlb.cli.check import assembled
from wgshlb.diagnostics import Diagnostic, DiagnosticError


def register(commands: options.Commands) -> None:
    glsl = commands.add_parser("glsl", help="print a shader's assembled GLSL")
    options.add_shader_file(glsl)
    options.add_target_option(glsl)
    glsl.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    assembled_for = options.target(args)
    shaders = options.file_shaders(args, assembled_for)
    diagnostics: list[Diagnostic] = []
    texts = [a.glsl for a in assembled(shaders, assembled_for, diagnostics)]
    if diagnostics:
        raise DiagnosticError(diagnostics)
    if len(texts) == 1:
        sys.stdout.write(texts[0])
    else:
        for shader, text in zip(shaders, texts, strict=True):
            sys.stdout.write(f"// ---- Shader {shader.name} ----\n{text}\n")
    return 0
