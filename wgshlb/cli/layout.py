"""`wgshlb layout`: a shader's material block layout as a table or JSON
(layout/report.py), or every layout source side by side with --compare
(compare/layout_table.py); README, "Command line"."""

from __future__ import annotations

import argparse
import json

from wgshlb.cli import options
from wgshlb.diagnostics import DiagnosticError
from wgshlb.language.model import Shader
from wgshlb.layout.block import RULES, layout_block
from wgshlb.layout.report import layout_json, layout_table


def register(commands: options.Commands) -> None:
    layout = commands.add_parser("layout", help="print a shader's material block layout")
    options.add_shader_file(layout)
    # None until run has seen whether it was given (--compare takes none).
    layout.add_argument("--rules", choices=RULES, help="the layout rules (default std140)")
    options.add_target_option(layout, "whose std140 declared types (glsl_type) to show")
    layout.add_argument("--json", action="store_true", help="machine-readable output")
    layout.add_argument("--compare", action="store_true",
                        help="every layout source side by side: the Python engine, glslang, "
                             "naga and the OpenGL driver")
    layout.add_argument("--block", choices=("material", "camera", "lights"),
                        default="material", help="with --compare: the block compared")
    layout.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if options.given(args, "rules", "std140") and args.compare:
        # The sources compared are each the block as its compiler lays it out.
        options.refuse_unused("--rules", "with --compare")
    shown_for = options.target(args)
    shaders = options.file_shaders(args, shown_for)
    problems = [d for s in shaders for d in shown_for.check(s)]  # a block over its limit
    if problems:
        raise DiagnosticError(problems)
    if args.compare:
        return _compare_layouts(shaders, args)
    layouts = [(s, layout_block(s.properties, args.rules, shown_for.storage)) for s in shaders]
    slots = shown_for.dialect.texture_slots
    if args.json:
        print(json.dumps({"shaders": [layout_json(s, lay, slots) for s, lay in layouts]},
                         indent=2))
    else:
        print("\n\n".join(layout_table(s, lay, slots, shown_for.name) for s, lay in layouts))
    return 0


def _compare_layouts(shaders: list[Shader], args: argparse.Namespace) -> int:
    """`layout --compare`: every layout source side by side (compare/layout_table.py)."""
    from wgshlb.compare.blocks import frame_block, material_block
    from wgshlb.compare.layout_table import compare_layouts, comparison_text

    if args.block == "material":
        blocks = [(s.name, material_block(s)) for s in shaders]
    else:  # the frame blocks are the templates': the same for every shader
        blocks = [(args.block, frame_block(args.block))]
    results = [compare_layouts(name, block) for name, block in blocks]
    if args.json:
        print(json.dumps({"shaders": [r.as_json() for r in results]}, indent=2))
    else:
        print("\n\n".join(comparison_text(r) for r in results))
    return 0
