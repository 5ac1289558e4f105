"""`wgshlb edit`: a scene's materials edited live in a window (wgshlb/editor/; README,
"The editor")."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from wgshlb import files
from wgshlb.cli import options
from wgshlb.language.cache import default_cache

DEFAULT_SCENE = Path("assets/scenes/demo.toml")


def register(commands: options.Commands) -> None:
    edit = commands.add_parser("edit", help="edit a scene's materials live in a window")
    edit.add_argument("scene", type=Path, nargs="?", default=DEFAULT_SCENE,
                      help=f"the scene file (default: {DEFAULT_SCENE})")
    edit.add_argument("--screenshot", type=Path, metavar="OUT.png",
                      help="open the window, draw the scene and panels, write its pixels "
                           "to OUT.png and exit")
    options.add_loading_options(edit, "every path the scene names must resolve inside DIR")
    edit.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.screenshot is not None:
        files.check_output(args.screenshot)
        options.check_png("--screenshot", args.screenshot, "picture")
    session = options.open_session(args, default_cache(), options.root(args))
    from wgshlb.editor.window import WindowError, run_editor  # imgui only for the editor

    try:
        run_editor(session, args.screenshot)
    except WindowError as error:
        print(f"wgshlb: {error}", file=sys.stderr)
        return 1
    if args.screenshot is not None:
        print(f"wrote {args.screenshot}")
    return 0
