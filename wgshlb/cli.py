"""The `wgshlb` command line: check, layout, glsl, render, compare, edit."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import fields
from pathlib import Path

import numpy as np

from wgshlb import __version__, files
from wgshlb.__main__ import interrupted
from wgshlb.budget import DEFAULT_BUDGET, MIB, BudgetError, MemoryBudget
from wgshlb.diagnostics import Diagnostic, DiagnosticError
from wgshlb.glsl.assemble import AssembledShader, assemble_fragment
from wgshlb.glsl.compile import CompilerUnavailable, IsolatedCompiler
from wgshlb.glsl.glslang_check import GlslangUnavailable, glslang_diagnostics
from wgshlb.glsl.proven import ProvenShaders
from wgshlb.glsl.targets import DEFAULT_TARGET, TARGETS, TRACE, VULKAN, Target
from wgshlb.gpu.device import NoAdapterError
from wgshlb.gpu.gl import GlUnavailable
from wgshlb.language.cache import ParseCache, default_cache
from wgshlb.language.library import load_library, parse_source, read_source
from wgshlb.language.model import Shader, TextureProperty
from wgshlb.layout.block import RULES, BlockLayout, MemberLayout, layout_block
from wgshlb.render.gl_renderer import GL_LAYOUTS, GlBackendError, GlRenderer
from wgshlb.render.nan_check import check_non_finite
from wgshlb.render.output import write_float, write_png
from wgshlb.render.raytracer import RayTracer, RayTracerError
from wgshlb.render.renderer import (
    BINDINGS,
    FrameSource,
    FrameStats,
    RenderedFrame,
    Renderer,
    frame_bytes,
)
from wgshlb.session import Session
from wgshlb.texture.texture import default_problems

DEFAULT_SHADERS = Path("assets/shaders")
DEFAULT_SCENE = Path("assets/scenes/demo.toml")


class UsageError(Exception):
    pass


def _count(text: str) -> int:
    """A whole number >= 0, for argparse (which reports the refusal as a usage error)."""
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}")
    return int(text)


def _print_diagnostics(diagnostics: list[Diagnostic]) -> None:
    for diagnostic in diagnostics:
        print(diagnostic.format(), file=sys.stderr)


def _assembled(shaders: list[Shader], target: Target,
               diagnostics: list[Diagnostic]) -> list[AssembledShader]:
    """Each shader's fragment stage for `target`; what the target refuses goes to
    `diagnostics` instead."""
    assembled = []
    for shader in shaders:
        try:
            assembled.append(assemble_fragment(shader, target))
        except DiagnosticError as error:
            diagnostics += error.diagnostics
    return assembled


def cmd_check(args: argparse.Namespace) -> int:
    target = TARGETS[args.target]
    cache = default_cache()
    library = load_library(args.paths or [DEFAULT_SHADERS], cache, target.language_rules)
    diagnostics = list(library.diagnostics)
    for shader in library.shaders.values():  # the default images: readable, not too large
        diagnostics += default_problems(shader)
    stages = _assembled(list(library.shaders.values()), target, diagnostics)
    if stages and target.dialect is VULKAN.dialect:  # vulkan, trace: naga through wgpu
        with IsolatedCompiler() as compiler:
            for assembled in stages:
                diagnostics += compiler.compile(assembled)
    elif stages:  # wgpu runs only the vulkan target: the others are compiled by glslang
        try:
            for assembled in stages:
                diagnostics += glslang_diagnostics(assembled)
        except GlslangUnavailable as error:
            print(f"wgshlb: {error}", file=sys.stderr)
            return 1
    _print_diagnostics(diagnostics)
    errors = len(diagnostics)
    print(f"checked {len(library.files)} file(s), {len(library.shaders)} shader(s): "
          f"{errors} error(s)")
    if cache is not None:
        print(cache.report())
    return 1 if errors else 0


def _file_shaders(path: Path, name: str | None, target: Target) -> list[Shader] | int:
    """The shaders of one file (or the one named) checked for `target`, or the exit code
    after errors."""
    source = read_source(path)
    if isinstance(source, Diagnostic):
        _print_diagnostics([source])
        return 1
    shaders, diagnostics = parse_source(source, target.language_rules)
    _print_diagnostics(diagnostics)
    if diagnostics:
        return 1
    if name is None:
        return shaders
    chosen = [s for s in shaders if s.name == name]
    if not chosen:
        names = ", ".join(s.name for s in shaders) or "none"
        raise UsageError(f"{path} has no shader named '{name}' (it has: {names})")
    return chosen


def _default_json(member: MemberLayout) -> list[float | int]:
    return list(member.prop.default)


def _range_json(member: MemberLayout) -> list[float | str] | None:
    prop_range = member.prop.range
    return None if prop_range is None else [prop_range.min.as_json(), prop_range.max.as_json()]


def _texture_default(prop: TextureProperty) -> str | list[float]:
    return prop.file if prop.file is not None else list(prop.color)


def _textures_json(shader: Shader, target: Target) -> list[dict]:
    """The texture bindings, beside the block: no offsets, they are not in it."""
    rows = []
    for index, prop in enumerate(shader.textures):
        slots = target.dialect.texture_slots(index)
        rows.append({"name": prop.name, "type": prop.type.shlb, "group": slots.group,
                     "binding": slots.binding, "sampler_binding": slots.sampler_binding,
                     "default": _texture_default(prop)})
    return rows


def _layout_json(shader: Shader, layout: BlockLayout, target: Target) -> dict:
    """The block's members; a shader with texture properties also lists them, as
    bindings (they are not in the block), under "textures"."""
    shown = {
        "name": shader.name,
        "rules": layout.rules,
        "size": layout.size,
        "members": [
            {
                "name": m.name, "type": m.type.shlb, "glsl_type": m.glsl_type,
                "offset": m.offset, "size": m.size, "align": m.align,
                "array_stride": m.array_stride, "matrix_stride": m.matrix_stride,
                "default": _default_json(m), "range": _range_json(m),
            }
            for m in layout.members
        ],
    }
    if shader.textures:
        shown["textures"] = _textures_json(shader, target)
    return shown


def _format_number(value: float | int | str) -> str:
    return value if isinstance(value, str) else f"{value:g}"


def _table(rows: list[tuple[str, ...]]) -> list[str]:
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    return ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
            for row in rows]


def _layout_table(shader: Shader, layout: BlockLayout, target: Target) -> str:
    header = ("name", "type", "glsl type", "offset", "size", "align", "array stride",
              "matrix stride", "default", "range")
    rows = [header]
    for m in layout.members:
        prop_range = _range_json(m)
        rows.append((
            m.name, m.type.shlb, m.glsl_type, str(m.offset), str(m.size), str(m.align),
            str(m.array_stride or "-"), str(m.matrix_stride or "-"),
            " ".join(_format_number(v) for v in _default_json(m)),
            "-" if prop_range is None else " .. ".join(_format_number(v) for v in prop_range),
        ))
    lines = [f"Shader {shader.name} ({layout.rules}): material block of {layout.size} bytes",
             *_table(rows)]
    textures = _textures_json(shader, target)
    if textures:
        lines.append(f"textures (bound beside the block, target {target.name}):")
        texture_rows = [("name", "type", "group", "binding", "sampler binding", "default")]
        texture_rows += [(t["name"], t["type"], str(_or_dash(t["group"])), str(t["binding"]),
                          str(_or_dash(t["sampler_binding"])),
                          " ".join(_format_number(v) for v in t["default"])
                          if isinstance(t["default"], list) else t["default"])
                         for t in textures]
        lines += _table(texture_rows)
    return "\n".join(lines)


def _or_dash(value: int | None) -> int | str:
    return "-" if value is None else value


def cmd_layout(args: argparse.Namespace) -> int:
    target = TARGETS[args.target]
    shaders = _file_shaders(args.file, args.shader, target)
    if isinstance(shaders, int):
        return shaders
    problems = [d for s in shaders for d in target.check(s)]  # a block over its limit
    if problems:
        raise DiagnosticError(problems)
    if args.compare:
        return _compare_layouts(shaders, args)
    layouts = [(s, layout_block(s.properties, args.rules, target.storage)) for s in shaders]
    if args.json:
        print(json.dumps({"shaders": [_layout_json(s, lay, target) for s, lay in layouts]},
                         indent=2))
    else:
        print("\n\n".join(_layout_table(s, lay, target) for s, lay in layouts))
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


def cmd_glsl(args: argparse.Namespace) -> int:
    target = TARGETS[args.target]
    shaders = _file_shaders(args.file, args.shader, target)
    if isinstance(shaders, int):
        return shaders
    diagnostics: list[Diagnostic] = []
    texts = [a.glsl for a in _assembled(shaders, target, diagnostics)]
    if diagnostics:
        raise DiagnosticError(diagnostics)
    if len(texts) == 1:
        sys.stdout.write(texts[0])
    else:
        for shader, text in zip(shaders, texts, strict=True):
            sys.stdout.write(f"// ---- Shader {shader.name} ----\n{text}\n")
    return 0


def _print_stats(stats: FrameStats, timings: list[tuple[str, float]] = ()) -> None:
    rows: list[tuple[str, object]] = [(f.name.replace("_", " "), getattr(stats, f.name))
                                      for f in fields(stats)]
    rows.append(("bytes uploaded", stats.bytes_uploaded))
    rows += [(name, f"{value:.3f}") for name, value in timings]
    width = max(len(name) for name, _ in rows)
    for name, value in rows:
        print(f"  {name:<{width}}  {value}")


def _root(args: argparse.Namespace) -> Path | None:
    """The --root folder, resolved: every path the scene names must lie inside it."""
    if args.root is None:
        return None
    if not args.root.is_dir():
        raise UsageError(f"--root {args.root}: not a folder")
    return args.root.resolve()


def _open_session(args: argparse.Namespace, cache: ParseCache | None,
                  root: Path | None) -> Session:
    """The scene the command names, under --root and --memory-budget."""
    return Session.open(args.scene, cache, root, memory_budget=args.memory_budget * MIB)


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


def _add_loading_options(command: argparse.ArgumentParser, root_help: str) -> None:
    """--root and --memory-budget: what a scene may reach and take, for every command that
    loads one."""
    command.add_argument("--root", type=Path, metavar="DIR", help=root_help)
    command.add_argument("--memory-budget", type=_memory_budget, metavar="MIB",
                         default=DEFAULT_BUDGET // MIB,
                         help=f"the memory the scene's textures, meshes, BVHs and frame "
                              f"buffers may take together (default {DEFAULT_BUDGET // MIB})")


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse outputs that cannot be written before any work is done. The file checks
    come first: `-o /dev/full` is better told it is a device than to end in .png."""
    for path in (args.output, args.float):
        if path is not None:
            files.check_output(path)
    if not args.output.name.lower().endswith(".png"):
        raise UsageError(f"-o {args.output}: the image is written as PNG; name it OUT.png")
    if args.float is not None and os.path.realpath(args.float) == os.path.realpath(args.output):
        raise UsageError(f"-o and --float name the same file {args.output}")


def _timed_frames(renderer: FrameSource, session: Session, width: int, height: int,
                  args: argparse.Namespace) -> list[tuple[str, float]]:
    """--frames N: N more frames after the first (the warm-up); the medians of their
    whole time and of each phase, in milliseconds (gpu: waiting for the GPU and copying
    the image back)."""
    if args.frames <= 0:
        return []
    rows: list[tuple[float, float, float, float]] = []
    for _ in range(args.frames):
        start = time.perf_counter()
        frame = renderer.render(session.scene, session.actors, width, height, args.msaa)
        times = frame.times
        rows.append((time.perf_counter() - start, times.update, times.encode,
                     times.gpu_readback))
    medians = np.median(np.array(rows), axis=0) * 1000
    return list(zip(("frame ms", "update ms", "encode ms", "gpu ms"), medians.tolist(),
                    strict=True))


def _early_compiler(session: Session, proven: ProvenShaders | None,
                    batched: bool) -> contextlib.AbstractContextManager[IsolatedCompiler | None]:
    """A compile worker started now, while the renderer creates its device, if a shader
    the scene draws is not proven safe yet; else none is started at all."""
    shaders = {id(a.material.shader): a.material.shader for a in session.actors}
    for shader in shaders.values():
        try:
            glsl = assemble_fragment(shader, batched=batched).glsl
        except DiagnosticError:  # the renderer reports it
            continue
        if proven is None or glsl not in proven:
            compiler = IsolatedCompiler()
            compiler.warm_up()
            return compiler
    return contextlib.nullcontext()


def cmd_render(args: argparse.Namespace) -> int:
    if args.size and min(args.size) < 1:
        raise UsageError(f"--size must be positive, got {args.size[0]} {args.size[1]}")
    root = _root(args)
    _check_outputs(args)
    cache = default_cache()
    session = _open_session(args, cache, root)
    _print_diagnostics(session.file.warnings)
    width, height = args.size or session.scene.size
    # Scenes under --root are untrusted: every shader goes through the worker.
    proven = None if root is not None else ProvenShaders.default()
    if args.raytrace:
        return _render_traced(args, session, cache, width, height)
    if args.backend == "gl":
        return _render_gl(args, session, cache, width, height)
    with _early_compiler(session, proven, args.binding == "batched") as compiler, \
            Renderer(binding=args.binding, compiler=compiler, proven=proven) as renderer:
        with session.loading() as budget:
            _check_size(args, session, renderer, width, height, budget)
        frame = renderer.render(session.scene, session.actors, width, height, args.msaa)
        timings = _timed_frames(renderer, session, width, height, args)
        reports = (check_non_finite(renderer, session.scene, session.actors,
                                    session.materials, width, height)
                   if args.check_nan else [])
    return _write_render(args, cache, frame, timings, reports, width, height)


def _check_size(args: argparse.Namespace, session: Session, source: FrameSource, width: int,
                height: int, budget: MemoryBudget) -> None:
    """Refuse, before drawing, a frame over the backend's limits (a usage error for --size,
    else at the scene's `size` key) or one whose buffers would pass the memory budget
    (Session.loading's, which then holds them)."""
    msaa = getattr(args, "msaa", 1)
    limit = source.size_problem(width, height, msaa)
    if limit is None:
        try:
            budget.reserve(("frame", type(source).__name__),
                           f"a frame of {width} x {height} (msaa {msaa})",
                           frame_bytes(source, width, height, msaa))
            return
        except BudgetError as error:
            limit = str(error)
    if args.size:
        raise UsageError(f"--size {width} {height}: {limit}")
    session.file.error(("size",), f"size: {width} x {height} is too large: {limit}")
    session.file.raise_errors()


def _render_gl(args: argparse.Namespace, session: Session, cache: ParseCache | None, width: int,
               height: int) -> int:
    """`render --backend gl`: the same plan through OpenGL (render/gl_renderer.py)."""
    if args.msaa != 1:
        raise UsageError("--backend gl renders without MSAA: use --msaa 1")
    with GlRenderer(args.gl_layout) as renderer:
        with session.loading() as budget:
            _check_size(args, session, renderer, width, height, budget)
        frame = renderer.render(session.scene, session.actors, width, height)
        timings = _timed_frames(renderer, session, width, height, args)
        reports = (check_non_finite(renderer, session.scene, session.actors,
                                    session.materials, width, height)
                   if args.check_nan else [])
    return _write_render(args, cache, frame, timings, reports, width, height)


def _render_traced(args: argparse.Namespace, session: Session, cache: ParseCache | None,
                   width: int, height: int) -> int:
    """`render --raytrace`: the ray tracer (render/raytracer.py), every material's kernel
    compiled in the worker first."""
    if args.backend != "vulkan":
        raise UsageError("--raytrace traces through wgpu: it takes no --backend gl")
    if args.bounces < 0:
        raise UsageError(f"--bounces must be at least 0, got {args.bounces}")
    problems = [d for shader in {id(a.material.shader): a.material.shader
                                 for a in session.actors if a.visible}.values()
                for d in TRACE.check(shader)]
    if problems:  # derivatives, discard, gl_FragCoord: at their lines
        raise DiagnosticError(problems)
    with RayTracer(shadows=not args.no_shadows, bounces=args.bounces,
                   reflectivity=session.reflectivity()) as tracer:
        with session.loading() as budget:  # the frame's buffers, then the BVHs
            _check_size(args, session, tracer, width, height, budget)
            frame = tracer.render(session.scene, session.actors, width, height, args.msaa)
        traced = tracer.last_stats  # of the whole frame (--check-nan draws parts)
        timings = _timed_frames(tracer, session, width, height, args)
        reports = (check_non_finite(tracer, session.scene, session.actors,
                                    session.materials, width, height)
                   if args.check_nan else [])
    if args.stats:
        print("ray tracing:")
        for name, value in (("rays", traced.rays), ("bounce rays", traced.bounce_rays),
                            ("instances", traced.instances), ("triangles", traced.triangles),
                            ("bvh nodes", traced.bvh_nodes)):
            print(f"  {name:<20} {value}")
    return _write_render(args, cache, frame, timings, reports, width, height)


def _write_render(args: argparse.Namespace, cache: ParseCache | None, frame: RenderedFrame,
                  timings: list, reports: list, width: int, height: int) -> int:
    """The outputs of `render`, whichever backend drew the frame."""
    write_png(args.output, frame.image)
    print(f"wrote {args.output} ({width}x{height}, msaa {args.msaa})")
    if args.float:
        write_float(args.float, frame.image)
        print(f"wrote {args.float} (float32 shader outputs)")
    if args.stats:
        print("frame statistics:")
        _print_stats(frame.stats, timings)
        if cache is not None:
            print(cache.report())
    if args.check_nan:
        for report in reports:
            print(f"{args.scene}: error: {report.format()}", file=sys.stderr)
        if reports:
            return 1
        print("no NaN or Inf in any material's output")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """Vulkan against OpenGL on one scene: rows `name value`, a heat map, exit 1 over the
    tolerance."""
    from wgshlb.compare.images import compare_backends

    if args.size and min(args.size) < 1:
        raise UsageError(f"--size must be positive, got {args.size[0]} {args.size[1]}")
    if not (math.isfinite(args.tolerance) and args.tolerance >= 0):  # NaN compares false
        raise UsageError(f"--tolerance must be a finite number >= 0, got {args.tolerance}")
    files.check_output(args.output)
    if not args.output.name.lower().endswith(".png"):
        raise UsageError(f"-o {args.output}: the image is written as PNG; name it OUT.png")
    session = _open_session(args, default_cache(), _root(args))
    _print_diagnostics(session.file.warnings)
    width, height = args.size or session.scene.size
    with Renderer() as vulkan, GlRenderer(args.gl_layout) as gl:
        with session.loading() as budget:
            for source in (vulkan, gl):
                _check_size(args, session, source, width, height, budget)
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


def cmd_edit(args: argparse.Namespace) -> int:
    if args.screenshot is not None:
        files.check_output(args.screenshot)
        if not args.screenshot.name.lower().endswith(".png"):
            raise UsageError(f"--screenshot {args.screenshot}: the picture is written as PNG; "
                             "name it OUT.png")
    session = _open_session(args, default_cache(), _root(args))
    _print_diagnostics(session.file.warnings)
    from wgshlb.editor.window import WindowError, run_editor  # imgui only for the editor

    try:
        run_editor(session, args.screenshot)
    except WindowError as error:
        print(f"wgshlb: {error}", file=sys.stderr)
        return 1
    if args.screenshot is not None:
        print(f"wrote {args.screenshot}")
    return 0


GL_LAYOUT_HELP = ("std140 (default): the block declared std140 and filled at the driver's "
                  "offsets; shared: declared with GL's default layout but filled with std140 "
                  "bytes, the mistake a port makes")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="wgshlb", description=__doc__)
    parser.add_argument("--version", action="version", version=f"wgshlb {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    target_help = ("the GLSL target: vulkan (wgpu/naga, the default) or gl (OpenGL 4.5; "
                   "compiled by glslang)")
    check = commands.add_parser("check", help="parse, lay out and compile shaders")
    check.add_argument("paths", nargs="*", type=Path,
                       help=f".shlb files or folders (default: {DEFAULT_SHADERS})")
    check.add_argument("--target", choices=TARGETS, default=DEFAULT_TARGET.name,
                       help=target_help)
    check.set_defaults(run=cmd_check)

    layout = commands.add_parser("layout", help="print a shader's material block layout")
    layout.add_argument("file", type=Path)
    layout.add_argument("--shader", help="only this shader of the file")
    layout.add_argument("--rules", choices=RULES, default="std140")
    layout.add_argument("--target", choices=TARGETS, default=DEFAULT_TARGET.name,
                        help="whose std140 declared types (glsl_type) to show")
    layout.add_argument("--json", action="store_true", help="machine-readable output")
    layout.add_argument("--compare", action="store_true",
                        help="every layout source side by side: the Python engine, glslang, "
                             "naga and the OpenGL driver")
    layout.add_argument("--block", choices=("material", "camera", "lights"),
                        default="material", help="with --compare: the block compared")
    layout.set_defaults(run=cmd_layout)

    glsl = commands.add_parser("glsl", help="print a shader's assembled GLSL")
    glsl.add_argument("file", type=Path)
    glsl.add_argument("--shader", help="only this shader of the file")
    glsl.add_argument("--target", choices=TARGETS, default=DEFAULT_TARGET.name,
                      help=target_help)
    glsl.set_defaults(run=cmd_glsl)

    render = commands.add_parser("render", help="render a scene offscreen to a PNG")
    render.add_argument("scene", type=Path)
    render.add_argument("-o", "--output", type=Path, required=True, help="the PNG to write")
    render.add_argument("--size", type=int, nargs=2, metavar=("W", "H"),
                        help="image size (default: the scene's)")
    render.add_argument("--msaa", type=int, choices=(1, 4), default=1)
    render.add_argument("--float", type=Path, metavar="OUT.npy",
                        help="also write the float32 shader outputs")
    render.add_argument("--stats", action="store_true", help="print frame statistics")
    render.add_argument("--frames", type=_count, default=0, metavar="N",
                        help="render N more frames after the first; with --stats, print "
                             "the medians of their times (frame, update, encode, gpu ms)")
    render.add_argument("--binding", choices=BINDINGS, default="batched",
                        help="batched: a shader's materials in one array of records, one "
                             "draw per (shader, mesh); per-material: a buffer and bind "
                             "group each (default: batched)")
    render.add_argument("--backend", choices=("vulkan", "gl"), default="vulkan",
                        help="vulkan: wgpu through naga (default); gl: OpenGL 4.5 on EGL from "
                             "the gl target's GLSL, blocks filled at the driver's offsets")
    render.add_argument("--gl-layout", choices=GL_LAYOUTS, default="std140",
                        help=GL_LAYOUT_HELP)
    render.add_argument("--raytrace", action="store_true",
                        help="ray-trace the scene (wgpu compute): the same materials, with "
                             "shadows and reflections")
    render.add_argument("--no-shadows", action="store_true",
                        help="with --raytrace: cast no shadow rays")
    render.add_argument("--bounces", type=int, default=1, metavar="N",
                        help="with --raytrace: reflections of reflections, N deep (default "
                             "1) for materials with trace = { reflectivity = R }")
    render.add_argument("--check-nan", action="store_true",
                        help="report materials whose output has NaN or Inf (exit 1 if any)")
    _add_loading_options(render, "every path the scene names (the scene too) must resolve "
                                 "inside DIR: for scenes you did not write")
    render.set_defaults(run=cmd_render)

    compare = commands.add_parser("compare", help="render a scene through Vulkan and OpenGL "
                                  "and compare the pictures")
    compare.add_argument("scene", type=Path)
    compare.add_argument("-o", "--output", type=Path, default=Path("out/compare.png"),
                         help="the difference heat map (default: out/compare.png)")
    compare.add_argument("--size", type=int, nargs=2, metavar=("W", "H"),
                         help="image size (default: the scene's)")
    compare.add_argument("--tolerance", type=float, default=1 / 255,
                         help="exit 1 when the largest difference is over it (default 1/255)")
    compare.add_argument("--gl-layout", choices=GL_LAYOUTS, default="std140",
                         help=GL_LAYOUT_HELP)
    _add_loading_options(compare, "every path the scene names must resolve inside DIR")
    compare.set_defaults(run=cmd_compare)

    edit = commands.add_parser("edit", help="edit a scene's materials live in a window")
    edit.add_argument("scene", type=Path, nargs="?", default=DEFAULT_SCENE,
                      help=f"the scene file (default: {DEFAULT_SCENE})")
    edit.add_argument("--screenshot", type=Path, metavar="OUT.png",
                      help="open the window, draw the scene and panels, write its pixels "
                           "to OUT.png and exit")
    _add_loading_options(edit, "every path the scene names must resolve inside DIR")
    edit.set_defaults(run=cmd_edit)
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
        _print_diagnostics(error.diagnostics)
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


if __name__ == "__main__":
    sys.exit(main())
