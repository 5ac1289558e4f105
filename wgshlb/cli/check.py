"""`wgshlb check`: parse, lay out and compile shaders for a target (README, "Command
line")."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from wgshlb.cli import options
from wgshlb.diagnostics import Diagnostic, DiagnosticError
from wgshlb.glsl.assemble import AssembledShader, assemble_fragment
from wgshlb.glsl.compile import IsolatedCompiler
from wgshlb.glsl.glslang_check import GlslangUnavailable, glslang_diagnostics
from wgshlb.glsl.targets import Target
from wgshlb.language.cache import default_cache
from wgshlb.language.library import SHIPPED_SHADERS, load_library, shipped_beneath
from wgshlb.language.model import Shader
from wgshlb.texture.texture import default_problems

DEFAULT_SHADERS = SHIPPED_SHADERS


def register(commands: options.Commands) -> None:
    check = commands.add_parser("check", help="parse, lay out and compile shaders")
    check.add_argument("paths", nargs="*", type=Path,
                       help=".shlb files or folders (default: the shipped shaders, "
                       f"{DEFAULT_SHADERS})")
    options.add_target_option(check)
    check.set_defaults(run=run)


def assembled(shaders: list[Shader], for_target: Target,
              diagnostics: list[Diagnostic]) -> list[AssembledShader]:
    """Each shader's fragment stage for a target; what the target refuses goes to
    `diagnostics` instead."""
    stages = []
    for shader in shaders:
        try:
            stages.append(assemble_fragment(shader, for_target))
        except DiagnosticError as error:
            diagnostics += error.diagnostics
    return stages


def _compiled(stages: list[AssembledShader], validator: str) -> list[Diagnostic]:
    """What the target's validator refuses in each stage (`Target.validator`). Raises
    GlslangUnavailable."""
    if not stages:
        return []
    if validator == "naga":
        with IsolatedCompiler() as compiler:
            return [d for stage in stages for d in compiler.compile(stage)]
    return [d for stage in stages for d in glslang_diagnostics(stage)]


def run(args: argparse.Namespace) -> int:
    checked_for = options.target(args)
    cache = default_cache()
    library = load_library(args.paths or [DEFAULT_SHADERS], cache, checked_for.language_rules)
    shipped_beneath(library, cache, checked_for.language_rules)  # notes: what overrides them
    diagnostics = list(library.diagnostics)
    for shader in library.shaders.values():  # the default images: readable, not too large
        diagnostics += default_problems(shader)
    stages = assembled(list(library.shaders.values()), checked_for, diagnostics)
    try:
        compiled = _compiled(stages, checked_for.validator)
    except GlslangUnavailable as error:
        print(f"wgshlb: {error}", file=sys.stderr)
        return 1
    options.print_diagnostics(library.notes + diagnostics)
    if diagnostics:  # the compiler would stop at the first, or repeat them in its words
        print(f"note: the compiler ({checked_for.validator}) was not run on the shaders with "
              "the errors above: fix them first", file=sys.stderr)
    options.print_diagnostics(compiled)
    diagnostics += compiled
    errors = len(diagnostics)
    print(f"checked {len(library.files)} file(s), {len(library.shaders)} shader(s): "
          f"{errors} error(s)")
    if cache is not None:
        print(cache.report())
    return 1 if errors else 0
