"""The `wgshlb` parser, one subcommand per module of this package, and `main`: how every
failure becomes one clear line and an exit code (README, "Command line")."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable

from wgshlb import files
from wgshlb.budget import BudgetError
from wgshlb.cli import check, compare, edit, glsl, layout, render
from wgshlb.cli.options import UsageError, print_diagnostics
from wgshlb.diagnostics import DiagnosticError
from wgshlb.glsl.compile import CompilerUnavailable
from wgshlb.gpu.device import NoAdapterError
from wgshlb.gpu.gl import GlUnavailable
from wgshlb.interrupts import interrupted
from wgshlb.render.gl_renderer import GlBackendError
from wgshlb.render.raytracer import RayTracerError
from wgshlb.version import __version__

DESCRIPTION = "The `wgshlb` command line: check, layout, glsl, render, compare, edit."
COMMANDS = (check, layout, glsl, render, compare, edit)  # in the order --help lists them


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="wgshlb", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"wgshlb {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.register(commands)
    return parser


def _quiet_stdout() -> None:
    """The reader of stdout went away (`| head`): what is still buffered, and the
    interpreter's last flush, go to /dev/null instead of raising again."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    finally:
        # argparse exits (--help, --version) past _main's own flush; left to the interpreter,
        # a closed pipe would print "Exception ignored ... BrokenPipeError" at exit.
        try:
            sys.stdout.flush()
        except BrokenPipeError:
            _quiet_stdout()


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        run: Callable[[argparse.Namespace], int] = args.run
        code = run(args)
        sys.stdout.flush()  # a closed pipe fails here, inside the handlers below
        return code
    except UsageError as error:
        parser.error(str(error))  # exits 2
    except DiagnosticError as error:
        print_diagnostics(error.diagnostics)
        return 1
    except (CompilerUnavailable, NoAdapterError, files.FileError, GlUnavailable,
            GlBackendError, RayTracerError, BudgetError) as error:
        print(f"wgshlb: {error}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # before OSError, which it is a kind of
        _quiet_stdout()
        return 1
    except OSError as error:
        where = f"{error.filename}: " if error.filename is not None else ""
        print(f"wgshlb: {where}{files.os_reason(error)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except Exception as error:  # a bug of wgshlb's: one clear line, never a traceback
        if interrupted(error):  # Ctrl-C during a lazy import, wrapped by the module
            return 130
        print(f"wgshlb: internal error: {type(error).__name__}: {error}", file=sys.stderr)
        return 1
    return 0
