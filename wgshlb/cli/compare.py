"""`wgshlb compare`: one scene through Vulkan and OpenGL, the differences as rows and a
heat map (compare/images.py); README, "Command line" and "GL and Vulkan side by side"."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from wgshlb import files
from wgshlb.cli import options
from wgshlb.compare.images import MAX_FRACTION_OVER, STEP, compare_backends, step_text
from wgshlb.language.cache import default_cache
from wgshlb.render.gl_renderer import GlRenderer
from wgshlb.render.output import write_png
from wgshlb.render.renderer import Renderer


def register(commands: options.Commands) -> None:
    compare = commands.add_parser("compare", help="render a scene through Vulkan and OpenGL "
                                  "and compare the pictures")
    compare.add_argument("scene", type=Path)
    compare.add_argument("-o", "--output", type=Path,
                         help="write the difference heat map there (default: none)")
    options.add_size_option(compare)
    compare.add_argument("--tolerance", type=float, default=STEP,
                         help="a pixel is over when a channel differs by more (default 1/255)")
    compare.add_argument("--max-fraction-over", type=float, default=MAX_FRACTION_OVER,
                         metavar="F", help="exit 1 when more than this share of the pixels "
                         f"is over, overall or for a material (default {MAX_FRACTION_OVER})")
    options.add_gl_layout_option(compare)
    options.add_set_option(compare)
    options.add_loading_options(compare, "every path the scene names must resolve inside DIR")
    compare.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Vulkan against OpenGL on one scene: rows `name value`, a heat map when asked, exit
    1 when more than --max-fraction-over of the pixels are over the tolerance."""
    options.given(args, "gl_layout", options.DEFAULT_GL_LAYOUT)  # fills the default
    options.check_size(args)
    options.check_tolerance(args.tolerance)
    if not 0 <= args.max_fraction_over <= 1:  # NaN compares false
        raise options.UsageError("--max-fraction-over must be a number in 0..1, got "
                                 f"{args.max_fraction_over}")
    if args.output is not None:
        files.check_output(args.output)
        options.check_png("-o", args.output, "image")
    session = options.open_session(args, default_cache(), options.root(args))
    options.apply_sets(args, session)
    width, height = args.size or session.scene.size
    with Renderer() as vulkan, GlRenderer(args.gl_layout) as gl:
        with session.loading() as budget:
            for source in (vulkan, gl):
                options.check_frame_size(args, session, source, width, height, budget)
        result = compare_backends(vulkan, gl, session.scene, session.actors, session.materials,
                                  width, height, args.tolerance)
    print(f"vulkan against gl ({args.gl_layout} material blocks), {width}x{height}:")
    rows = result.overall.rows("overall")
    for name, found in result.materials.items():
        rows += found.rows(name)
    for name, value in rows:
        print(f"  {name} {value:.3g}" if isinstance(value, float) else f"  {name} {value}")
    if args.output is not None:
        write_png(args.output, result.heat)
        print(f"wrote {args.output} (difference heat map: black equal, red 4, yellow 16, "
              f"white 64+ steps of 1/255)")
    over = [n for n, d in result.materials.items() if not d.passes(args.max_fraction_over)]
    if over or not result.overall.passes(args.max_fraction_over):
        worst = max([result.overall, *result.materials.values()], key=lambda d: d.pixels_over)
        print(f"{args.scene}: error: the backends differ by more than the tolerance "
              f"{step_text(args.tolerance)} in {worst.pixels_over} of {worst.pixels} pixels "
              f"({worst.fraction_over:.3%}), over --max-fraction-over "
              f"{args.max_fraction_over:g}; the largest difference is "
              f"{result.overall.max_abs:.3g}" + (f" (materials: {', '.join(over)})"
                                                 if over else ""), file=sys.stderr)
        return 1
    return 0
