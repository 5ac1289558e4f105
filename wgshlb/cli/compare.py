"""`wgshlb compare`: one scene through Vulkan and OpenGL, the differences as rows and a
heat map (compare/images.py); README, "Command line" and "GL and Vulkan side by side"."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from wgshlb import files
from wgshlb.cli import options
from wgshlb.language.cache import default_cache
from wgshlb.render.gl_renderer import GlRenderer
from wgshlb.render.output import write_png
from wgshlb.render.renderer import Renderer


def register(commands: options.Commands) -> None:
    compare = commands.add_parser("compare", help="render a scene through Vulkan and OpenGL "
                                  "and compare the pictures")
    compare.add_argument("scene", type=Path)
    compare.add_argument("-o", "--output", type=Path, default=Path("out/compare.png"),
                         help="the difference heat map (default: out/compare.png)")
    options.add_size_option(compare)
    compare.add_argument("--tolerance", type=float, default=1 / 255,
                         help="exit 1 when the largest difference is over it (default 1/255)")
    options.add_gl_layout_option(compare)
    options.add_loading_options(compare, "every path the scene names must resolve inside DIR")
    compare.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Vulkan against OpenGL on one scene: rows `name value`, a heat map, exit 1 over the
    tolerance."""
    from wgshlb.compare.images import compare_backends

    options.check_size(args)
    options.check_tolerance(args.tolerance)
    files.check_output(args.output)
    options.check_png("-o", args.output, "image")
    session = options.open_session(args, default_cache(), options.root(args))
    width, height = args.size or session.scene.size
    with Renderer() as vulkan, GlRenderer(args.gl_layout) as gl:
        with session.loading() as budget:
            for source in (vulkan, gl):
                options.check_frame_size(args, session, source, width, height, budget)
        result = compare_backends(vulkan, gl, session.scene, session.actors, session.materials,
                                  width, height)
    print(f"vulkan against gl ({args.gl_layout} material blocks), {width}x{height}:")
    rows = result.overall.rows("overall")
    for name, found in result.materials.items():
        rows += found.rows(name)
    for name, value in rows:
        print(f"  {name} {value:.3g}" if isinstance(value, float) else f"  {name} {value}")
    write_png(args.output, result.heat)
    print(f"wrote {args.output} (difference heat map: black equal, red 4, yellow 16, "
          f"white 64+ steps of 1/255)")
    if result.overall.max_abs > args.tolerance:
        over = [n for n, d in result.materials.items() if d.max_abs > args.tolerance]
        print(f"{args.scene}: error: the backends differ by {result.overall.max_abs:.3g}, over "
              f"the tolerance {args.tolerance:.3g}" + (f" (materials: {', '.join(over)})"
                                                        if over else ""), file=sys.stderr)
        return 1
    return 0
