"""The options several commands share, each declared and checked in one place: --target,
--shader, --size, --gl-layout, --root, --memory-budget, PNG outputs, --tolerance, the
frame size against a backend's limits (README, "Command line")."""

from __future__ import annotations

import argparse
import math
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

from wgshlb.budget import DEFAULT_BUDGET, MIB, MemoryBudget
from wgshlb.diagnostics import Diagnostic, DiagnosticError
from wgshlb.glsl.targets import DEFAULT_TARGET, TARGETS, Target
from wgshlb.language.cache import ParseCache
from wgshlb.language.library import parse_source, read_source
from wgshlb.language.model import Shader
from wgshlb.material import MaterialValueError, MaterialValuesError
from wgshlb.render.gl_renderer import GL_LAYOUTS
from wgshlb.render.renderer import FrameSource
from wgshlb.session import Session
from wgshlb.session.rendering import frame_problem

# argparse's: one command's subparsers, each command adds its own.
Commands = argparse._SubParsersAction

TARGET_HELP = ("the GLSL target: vulkan (wgpu/naga, the default), gl (OpenGL 4.5; "
               "compiled by glslang) or trace (the ray tracer's compute kernel, through naga)")
GL_LAYOUT_HELP = ("std140 (default): the block declared std140 and filled at the driver's "
                  "offsets; shared: declared with GL's default layout but filled with std140 "
                  "bytes, the mistake a port makes")


class UsageError(Exception):
    """A command line argparse took that the command refuses: reported as argparse reports
    its own (usage, exit 2)."""


def print_diagnostics(diagnostics: list[Diagnostic]) -> None:
    for diagnostic in diagnostics:
        print(diagnostic.format(), file=sys.stderr)


def count(text: str) -> int:
    """A whole number >= 0, for argparse (which reports the refusal as a usage error)."""
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}")
    return int(text)


def add_target_option(command: argparse.ArgumentParser, help_text: str = TARGET_HELP) -> None:
    command.add_argument("--target", choices=TARGETS, default=DEFAULT_TARGET.name,
                         help=help_text)


def target(args: argparse.Namespace) -> Target:
    return TARGETS[args.target]


def add_shader_file(command: argparse.ArgumentParser) -> None:
    """FILE [--shader NAME]: one .shlb file's shaders, or the one named."""
    command.add_argument("file", type=Path)
    command.add_argument("--shader", help="only this shader of the file")


def file_shaders(args: argparse.Namespace, checked_for: Target) -> list[Shader]:
    """The shaders of FILE (or the one --shader names) checked for a target. Raises
    DiagnosticError."""
    source = read_source(args.file)
    if isinstance(source, Diagnostic):
        raise DiagnosticError([source])
    shaders, diagnostics = parse_source(source, checked_for.language_rules)
    if diagnostics:
        raise DiagnosticError(diagnostics)
    if args.shader is None:
        return shaders
    chosen = [s for s in shaders if s.name == args.shader]
    if not chosen:
        names = ", ".join(s.name for s in shaders) or "none"
        raise UsageError(f"{args.file} has no shader named '{args.shader}' (it has: {names})")
    return chosen


def add_size_option(command: argparse.ArgumentParser) -> None:
    command.add_argument("--size", type=int, nargs=2, metavar=("W", "H"),
                         help="image size (default: the scene's)")


def check_size(args: argparse.Namespace) -> None:
    """--size W H: both positive."""
    if args.size and min(args.size) < 1:
        raise UsageError(f"--size must be positive, got {args.size[0]} {args.size[1]}")


def add_gl_layout_option(command: argparse.ArgumentParser) -> None:
    # None until checked (`given`), then the default: a command may refuse it given.
    command.add_argument("--gl-layout", choices=GL_LAYOUTS, help=GL_LAYOUT_HELP)


def given(args: argparse.Namespace, name: str, default: object) -> bool:
    """Whether the option `name` (declared with default None, or store_true) was given;
    its value is `default` from here on when it was not."""
    value = getattr(args, name)
    if value is None:
        setattr(args, name, default)
    return value is not None and value is not False


def refuse_unused(flag: str, where: str) -> None:
    """A flag that would do nothing where it is given is refused, never ignored."""
    raise UsageError(f"{flag} does nothing {where}")


DEFAULT_GL_LAYOUT = "std140"


def check_png(flag: str, path: Path, what: str) -> None:
    """An image output is written as PNG: its name must say so. Checked after
    files.check_output: `-o /dev/full` is better told it is a device than to end in .png."""
    if not path.name.lower().endswith(".png"):
        raise UsageError(f"{flag} {path}: the {what} is written as PNG; name it OUT.png")


def check_tolerance(tolerance: float) -> None:
    if not (math.isfinite(tolerance) and tolerance >= 0):  # NaN compares false
        raise UsageError(f"--tolerance must be a finite number >= 0, got {tolerance}")


def _memory_budget(text: str) -> int:
    """--memory-budget MIB: a positive whole number of MiB."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of MiB, got {text!r}"
                                         ) from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1 MiB, got {value}")
    return value


def add_loading_options(command: argparse.ArgumentParser, root_help: str) -> None:
    """--root and --memory-budget: what a scene may reach and take, for every command that
    loads one."""
    command.add_argument("--root", type=Path, metavar="DIR", help=root_help)
    command.add_argument("--memory-budget", type=_memory_budget, metavar="MIB",
                         default=DEFAULT_BUDGET // MIB,
                         help=f"the memory the scene's textures, meshes, BVHs and frame "
                              f"buffers may take together (default {DEFAULT_BUDGET // MIB})")


def root(args: argparse.Namespace) -> Path | None:
    """The --root folder, resolved: every path the scene names must lie inside it."""
    if args.root is None:
        return None
    if not args.root.is_dir():
        raise UsageError(f"--root {args.root}: not a folder")
    return args.root.resolve()


def open_session(args: argparse.Namespace, cache: ParseCache | None,
                 root: Path | None) -> Session:
    """The scene the command names, under --root and --memory-budget; its warnings
    printed."""
    session = Session.open(args.scene, cache, root, memory_budget=args.memory_budget * MIB)
    print_diagnostics(session.file.warnings)
    return session


def check_frame_size(args: argparse.Namespace, session: Session, source: FrameSource,
                     width: int, height: int, budget: MemoryBudget) -> None:
    """Refuse, before drawing, a frame over the backend's limits (a usage error for --size,
    else at the scene's `size` key) or one whose buffers would pass the memory budget
    (Session.loading's, which then holds them)."""
    limit = frame_problem(source, width, height, getattr(args, "msaa", 1), budget)
    if limit is None:
        return
    if args.size:
        raise UsageError(f"--size {width} {height}: {limit}")
    session.file.error(("size",), f"size: {width} x {height} is too large: {limit}")
    session.file.raise_errors()


SET_EXAMPLE = "phong.Diffuse=[0.8,0.2,0.2,1]"


@dataclass(frozen=True)
class SetValue:
    """One --set MATERIAL.PROPERTY=VALUE, its VALUE read as TOML."""

    text: str
    material: str
    name: str
    value: object


def add_set_option(command: argparse.ArgumentParser) -> None:
    command.add_argument("--set", type=_set_value, action="append", default=[], dest="sets",
                         metavar="MATERIAL.PROPERTY=VALUE",
                         help=f"a material's value for this run, VALUE in the scene file's "
                              f"TOML syntax (e.g. {SET_EXAMPLE}); repeatable")


def _set_value(text: str) -> SetValue:
    """One --set, for argparse: a malformed one is a usage error before anything loads."""
    target, equals, value_text = text.partition("=")
    material, dot, name = (part.strip() for part in target.partition("."))
    if not (equals and dot and material and name):
        raise argparse.ArgumentTypeError(f"{text!r}: expected MATERIAL.PROPERTY=VALUE, e.g. "
                                         f"{SET_EXAMPLE}")
    try:
        parsed = tomllib.loads(f"value = {value_text}")
    except tomllib.TOMLDecodeError:
        parsed = {}
    if set(parsed) != {"value"}:  # also a value that smuggles in more keys or tables
        raise argparse.ArgumentTypeError(
            f"{text!r}: {value_text!r} is not one TOML value as a scene file writes it "
            f"(0.5, [0.8, 0.2, 0.2, 1], \"brick.png\", true)")
    return SetValue(text, material, name, parsed["value"])


def apply_sets(args: argparse.Namespace, session: Session) -> None:
    """--set: each material's values written as a whole, as a scene file's are
    (Session.set_values: the value rule, ranges checked together, nothing clamped).
    Every problem is a usage error naming its --set: the command line is at fault."""
    given: dict[str, dict[str, SetValue]] = {}
    for setting in args.sets:
        if setting.name in given.setdefault(setting.material, {}):
            raise UsageError(f"--set {setting.text}: {setting.material}.{setting.name} is "
                             f"set twice")
        given[setting.material][setting.name] = setting
    problems = [problem for material, values in given.items()
                for problem in _set_problems(session, material, values)]
    if problems:
        raise UsageError("; ".join(problems))


def _set_problems(session: Session, material: str, values: dict[str, SetValue]) -> list[str]:
    """Write one material's --set values (by property name); what refuses them, each
    naming its --set."""
    try:
        session.set_values(material, {name: given.value for name, given in values.items()})
        return []
    except KeyError as error:  # no such material
        return [f"--set {next(iter(values.values())).text}: {error.args[0]}"]
    except MaterialValuesError as error:
        reasons = {name: problem.args[0] if isinstance(problem, KeyError) else problem.reason
                   for name, problem in error.errors.items()}
    except MaterialValueError as error:  # a texture the scene file would refuse
        reasons = {error.name: error.reason}
    return [f"--set {values[name].text}: materials.{material}.{name}: {reason}"
            for name, reason in reasons.items()]
