"""`wgshlb render`: a scene offscreen to a PNG through the rasterizer, the GL backend or
the ray tracer, with --stats, --frames and --check-nan (README, "Command line")."""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from wgshlb import files
from wgshlb.cli import options
from wgshlb.diagnostics import DiagnosticError
from wgshlb.glsl.compile import IsolatedCompiler
from wgshlb.glsl.proven import ProvenShaders
from wgshlb.language.cache import ParseCache, default_cache
from wgshlb.render.gl_renderer import GlRenderer
from wgshlb.render.nan_check import NonFiniteReport, check_non_finite
from wgshlb.render.output import write_float, write_png
from wgshlb.render.programs import needs_worker
from wgshlb.render.raytracer import RayTracer, TraceStats, traceable_problems
from wgshlb.render.renderer import (
    BINDINGS,
    FrameSource,
    FrameStats,
    RenderedFrame,
    Renderer,
    fragment_assembler,
)
from wgshlb.session import Session
from wgshlb.session.rendering import proven_shaders


def register(commands: options.Commands) -> None:
    render = commands.add_parser("render", help="render a scene offscreen to a PNG")
    render.add_argument("scene", type=Path)
    render.add_argument("-o", "--output", type=Path, required=True, help="the PNG to write")
    options.add_size_option(render)
    render.add_argument("--msaa", type=int, choices=(1, 4), default=1)
    render.add_argument("--float", type=Path, metavar="OUT.npy",
                        help="also write the float32 shader outputs")
    render.add_argument("--stats", action="store_true", help="print frame statistics")
    render.add_argument("--frames", type=options.count, default=0, metavar="N",
                        help="render N more frames after the first; with --stats, print "
                             "the medians of their times (frame, update, encode, gpu ms)")
    render.add_argument("--binding", choices=BINDINGS, default="batched",
                        help="batched: a shader's materials in one array of records, one "
                             "draw per (shader, mesh); per-material: a buffer and bind "
                             "group each (default: batched)")
    render.add_argument("--backend", choices=("vulkan", "gl"), default="vulkan",
                        help="vulkan: wgpu through naga (default); gl: OpenGL 4.5 on EGL from "
                             "the gl target's GLSL, blocks filled at the driver's offsets")
    options.add_gl_layout_option(render)
    render.add_argument("--raytrace", action="store_true",
                        help="ray-trace the scene (wgpu compute): the same materials, with "
                             "shadows and reflections")
    render.add_argument("--no-shadows", action="store_true",
                        help="with --raytrace: cast no shadow rays")
    # None until _refuse_unused_flags has seen whether it was given.
    render.add_argument("--bounces", type=int, metavar="N",
                        help="with --raytrace: reflections of reflections, N deep (default "
                             "1) for materials with trace = { reflectivity = R }")
    render.add_argument("--check-nan", action="store_true",
                        help="report materials whose output has NaN or Inf (exit 1 if any)")
    options.add_set_option(render)
    options.add_loading_options(render, "every path the scene names (the scene too) must "
                                        "resolve inside DIR: for scenes you did not write")
    render.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    _refuse_unused_flags(args)
    options.check_size(args)
    scene_root = options.root(args)
    _check_outputs(args)
    cache = default_cache()
    session = options.open_session(args, cache, scene_root)
    options.apply_sets(args, session)
    width, height = args.size or session.scene.size
    if args.raytrace:
        return _render_traced(args, session, cache, width, height)
    if args.backend == "gl":
        return _render_gl(args, session, cache, width, height)
    proven = proven_shaders(scene_root)
    with _early_compiler(session, proven, args.binding == "batched") as compiler, \
            Renderer(binding=args.binding, compiler=compiler, proven=proven) as renderer:
        drawn = _draw(args, session, renderer, width, height)
    return _write_render(args, cache, drawn, width, height)


def _refuse_unused_flags(args: argparse.Namespace) -> None:
    """Flags the chosen backend would ignore are usage errors; the defaults of those not
    given are filled in here."""
    bounces = options.given(args, "bounces", 1)
    gl_layout = options.given(args, "gl_layout", options.DEFAULT_GL_LAYOUT)
    if not args.raytrace:
        # The rasterizers cast no shadows: --no-shadows is the tracer's until they do.
        for flag, is_given in (("--bounces", bounces), ("--no-shadows", args.no_shadows)):
            if is_given:
                options.refuse_unused(flag, "without --raytrace")
    if gl_layout and args.backend != "gl":
        options.refuse_unused("--gl-layout", "without --backend gl")


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse outputs that cannot be written before any work is done; the file checks
    first."""
    for path in (args.output, args.float):
        if path is not None:
            files.check_output(path)
    options.check_png("-o", args.output, "image")
    if args.float is not None and os.path.realpath(args.float) == os.path.realpath(args.output):
        raise options.UsageError(f"-o and --float name the same file {args.output}")


def _early_compiler(session: Session, proven: ProvenShaders | None,
                    batched: bool) -> contextlib.AbstractContextManager[IsolatedCompiler | None]:
    """A compile worker started now, while the renderer creates its device, if the
    renderer will send a shader the scene draws to it (render/programs.py); else none is
    started at all."""
    shaders = {id(a.material.shader): a.material.shader for a in session.actors}
    if not needs_worker(shaders.values(), fragment_assembler(batched), proven):
        return contextlib.nullcontext()
    compiler = IsolatedCompiler()
    compiler.warm_up()
    return compiler


@dataclass
class _Drawn:
    """One backend's frame, the --frames timings and the --check-nan reports."""

    frame: RenderedFrame
    timings: list[tuple[str, float]]
    reports: list[NonFiniteReport]
    traced: TraceStats | None  # the ray tracer's, of the whole frame (--check-nan draws parts)


def _draw(args: argparse.Namespace, session: Session, source: FrameSource, width: int,
          height: int) -> _Drawn:
    """The frame, its buffers reserved in the loading budget first (the ray tracer draws
    holding the budget: it reserves its BVHs as it draws); then --frames' frames and
    --check-nan's, material by material."""
    def frame(coverage: bool = False) -> RenderedFrame:
        return source.render(session.scene, session.actors, width, height, args.msaa,
                             coverage)

    tracer = source if isinstance(source, RayTracer) else None
    with session.loading() as budget:
        options.check_frame_size(args, session, source, width, height, budget)
        first = frame(coverage=True) if tracer is not None else None
    if first is None:
        first = frame(coverage=True)  # the PNG's alpha
    traced = tracer.last_stats if tracer is not None else None
    timings = _timed_frames(args, frame)
    reports = (check_non_finite(source, session.scene, session.actors, session.materials,
                                width, height)
               if args.check_nan else [])
    return _Drawn(first, timings, reports, traced)


def _timed_frames(args: argparse.Namespace,
                  frame: Callable[[], RenderedFrame]) -> list[tuple[str, float]]:
    """--frames N: N more frames after the first (the warm-up); the medians of their
    whole time and of each phase, in milliseconds (gpu: waiting for the GPU and copying
    the image back)."""
    if args.frames <= 0:
        return []
    rows: list[tuple[float, float, float, float]] = []
    for _ in range(args.frames):
        start = time.perf_counter()
        times = frame().times
        rows.append((time.perf_counter() - start, times.update, times.encode,
                     times.gpu_readback))
    medians = np.median(np.array(rows), axis=0) * 1000
    return list(zip(("frame ms", "update ms", "encode ms", "gpu ms"), medians.tolist(),
                    strict=True))


def _render_gl(args: argparse.Namespace, session: Session, cache: ParseCache | None, width: int,
               height: int) -> int:
    """`render --backend gl`: the same plan through OpenGL (render/gl_renderer.py)."""
    if args.msaa != 1:
        raise options.UsageError("--backend gl renders without MSAA: use --msaa 1")
    with GlRenderer(args.gl_layout) as renderer:
        drawn = _draw(args, session, renderer, width, height)
    return _write_render(args, cache, drawn, width, height)


def _render_traced(args: argparse.Namespace, session: Session, cache: ParseCache | None,
                   width: int, height: int) -> int:
    """`render --raytrace`: the ray tracer (render/raytracer.py), every material's kernel
    compiled in the worker first."""
    if args.backend != "vulkan":
        raise options.UsageError("--raytrace traces through wgpu: it takes no --backend gl")
    if args.bounces < 0:
        raise options.UsageError(f"--bounces must be at least 0, got {args.bounces}")
    problems = traceable_problems(session.actors)
    if problems:  # derivatives, discard, gl_FragCoord: at their lines
        raise DiagnosticError(problems)
    with RayTracer(shadows=not args.no_shadows, bounces=args.bounces,
                   reflectivity=session.reflectivity()) as tracer:
        drawn = _draw(args, session, tracer, width, height)
    return _write_render(args, cache, drawn, width, height)


def _print_stats(stats: FrameStats, timings: list[tuple[str, float]]) -> None:
    rows: list[tuple[str, object]] = [(f.name.replace("_", " "), getattr(stats, f.name))
                                      for f in fields(stats)]
    rows.append(("bytes uploaded", stats.bytes_uploaded))
    rows += [(name, f"{value:.3f}") for name, value in timings]
    width = max(len(name) for name, _ in rows)
    for name, value in rows:
        print(f"  {name:<{width}}  {value}")


def _write_render(args: argparse.Namespace, cache: ParseCache | None, drawn: _Drawn,
                  width: int, height: int) -> int:
    """The outputs of `render`, whichever backend drew the frame."""
    if args.stats and drawn.traced is not None:
        print("ray tracing:")
        for name in ("rays", "bounce_rays", "instances", "triangles", "bvh_nodes"):
            print(f"  {name.replace('_', ' '):<20} {getattr(drawn.traced, name)}")
    write_png(args.output, drawn.frame.image, drawn.frame.coverage)
    print(f"wrote {args.output} ({width}x{height}, msaa {args.msaa})")
    if args.float:
        write_float(args.float, drawn.frame.image)
        print(f"wrote {args.float} (float32 shader outputs)")
    if args.stats:
        print("frame statistics:")
        # Apart from the frame's own time: a cold driver cache makes the first run slow.
        compile_ms = ("compile ms", drawn.frame.times.compile * 1000)
        _print_stats(drawn.frame.stats, [compile_ms, *drawn.timings])
        if cache is not None:
            print(cache.report())
    if args.check_nan:
        for report in drawn.reports:
            print(f"{args.scene}: error: {report.format()}", file=sys.stderr)
        if drawn.reports:
            return 1
        print("no NaN or Inf in any material's output")
    return 0
