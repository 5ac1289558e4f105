"""The `wgshlb` command line: a module per command (check, layout, glsl, render, compare,
edit) over the shared options of options.py, joined by command_line.py. A command asks
the layers below and formats what they answer (README, "Command line")."""

from wgshlb.cli.command_line import main

__all__ = ["main"]
