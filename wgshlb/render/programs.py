"""The one program cache policy of every backend (the rasterizer, the ray tracer's shading
kernels, the GL backend): each Shader's assembled GLSL, its check in the compile worker
(blocking or in the background) or none, proven shaders, the last good program of each
shader name, the magenta fallback, and release when unreferenced. A backend says how a
program is assembled and keeps what it makes of one in `Program.gpu` (README,
"Architecture"). Shaders are tracked by identity with a finalizer: none is kept alive."""

from __future__ import annotations

import contextlib
import enum
import hashlib
import itertools
import time
import weakref
from collections.abc import Callable, Hashable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

from wgshlb.diagnostics import Diagnostic, DiagnosticError
from wgshlb.glsl.assemble import AssembledShader, records_per_buffer
from wgshlb.glsl.bindings import FRAGMENT_OUTPUT_LOCATION
from wgshlb.glsl.compile import IsolatedCompiler
from wgshlb.glsl.proven import ProvenShaders
from wgshlb.language.model import Shader

# Drawn where a material has no good version of its shader, as Unity's magenta: a color
# no shipped shader produces by accident. It reads no material block.
FALLBACK_GLSL = f"""#version 450
layout(location = {FRAGMENT_OUTPUT_LOCATION}) out vec4 wgshlb_fallback;
void main() {{ wgshlb_fallback = vec4(1.0, 0.0, 1.0, 1.0); }}
"""
FALLBACK_COLOR = (1.0, 0.0, 1.0, 1.0)


class Compiler(Protocol):
    """What the renderer needs of wgshlb.glsl.compile.IsolatedCompiler."""

    def submit(self, assembled: AssembledShader) -> int: ...
    def result(self, request_id: int) -> list[Diagnostic] | None: ...
    def wait(self, request_id: int, timeout: float | None = None) -> list[Diagnostic] | None: ...
    def compile(self, assembled: AssembledShader) -> list[Diagnostic]: ...
    def discard(self, request_id: int) -> None: ...
    def close(self) -> None: ...


class Status(enum.Enum):
    PENDING = "pending"
    READY = "ready"
    FAILED = "failed"


# Module constants for the per-material checks of every frame: an Enum member lookup
# (Status.READY) costs a class attribute access through EnumType each time.
PENDING, READY, FAILED = Status.PENDING, Status.READY, Status.FAILED


LayoutSignature = tuple[int, tuple[tuple[str, str, int], ...], tuple[str, ...]]


def layout_signature(assembled: AssembledShader) -> LayoutSignature:
    """Equal for two material groups whose contents mean the same: a pipeline of one can
    draw with a bind group made for the other (the same block bytes, the same textures)."""
    layout = assembled.layout
    return (layout.size, tuple((m.name, m.glsl_type, m.offset) for m in layout.members),
            tuple(t.name for t in assembled.shader.textures))


@dataclass(eq=False)
class GpuObjects:
    """What a backend made of one program, released with it (see Programs' `release`)."""

    # Made once: a wgpu shader module, a compute kernel, a linked GL program.
    module: Any = None
    # Made per use: pipelines by (color format, sample count), GL vertex arrays by mesh.
    variants: dict[Hashable, Any] = field(default_factory=dict)

    def clear(self) -> None:
        self.module = None
        self.variants.clear()


@dataclass(eq=False)
class Program:
    key: str  # of the GLSL text
    glsl: str
    layout: LayoutSignature
    serial: int  # creation order: the newest ready program of a name is its last good one
    textures: int = 0  # how many textures its material group holds
    records: int = 1  # material records a batched program's array holds
    status: Status = Status.PENDING
    diagnostics: list[Diagnostic] = field(default_factory=list)
    names: set[str] = field(default_factory=set)
    gpu: GpuObjects = field(default_factory=GpuObjects)


@dataclass(eq=False)
class ShaderState:
    """What the renderer knows of one Shader object."""

    name: str
    program: Program
    layout: LayoutSignature


class CompileClock:
    """The seconds a backend has spent compiling programs: the worker's blocking checks
    and what the backend builds of them (shader modules, pipelines, kernels, GL links),
    where a cold driver cache costs (`render --stats`' `compile ms`)."""

    def __init__(self) -> None:
        self.seconds = 0.0

    @contextlib.contextmanager
    def __call__(self) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds += time.perf_counter() - start


def _glsl_key(glsl: str) -> str:
    return hashlib.sha256(glsl.encode("utf-8")).hexdigest()[:16]


Assemble = Callable[[Shader], AssembledShader]  # a Shader's GLSL for the backend's target
Release = Callable[[GpuObjects], None]  # frees what a backend made of a dead program


class Programs:
    """Shader objects to programs, by how `assemble` makes their GLSL:

    - not `isolate`: no worker check (trusted shaders, or a GL driver that compiles them
      itself: the backend makes its objects when first drawn);
    - `isolate`, not `background`: checked in the worker at first sight, blocking;
    - `isolate` and `background`: submitted to the worker; `poll()` collects answers.
    With `proven` (glsl/proven.py), a GLSL text the worker passed before is ready without
    it, and each one it passes now is remembered. A program lives while a Shader with its
    GLSL does, or while a material still draws with it as its last good version; then
    `release`, if given, frees what the backend made of it (wgpu's objects need none).
    """

    def __init__(self, assemble: Assemble, *, isolate: bool, background: bool,
                 compiler: Compiler | None = None, proven: ProvenShaders | None = None,
                 release: Release | None = None) -> None:
        self._assemble = assemble
        self._proven = proven
        self._release = release
        self.isolate = isolate or compiler is not None
        self.background = background and self.isolate
        self.errors: dict[str, list[Diagnostic]] = {}  # shader name -> why it failed
        self.compile_clock = CompileClock()
        self._compiler = compiler
        self._own_compiler = compiler is None  # started here, so closed here
        # id(Shader) -> state, until it dies. Public for the renderer's per-material fast
        # path (a dict lookup instead of a call to `state`); only this class writes it.
        self.states: dict[int, ShaderState] = {}
        self._programs: weakref.WeakValueDictionary[str, Program] = \
            weakref.WeakValueDictionary()
        self._pending: dict[int, Program] = {}  # request id -> program, kept until answered
        self._last_good: weakref.WeakValueDictionary[str, Program] = \
            weakref.WeakValueDictionary()
        self._failed_serial: dict[str, int] = {}  # name -> serial of the failure shown
        self._serials = itertools.count()
        # Grows with each shader state made and each program settled: what the frame
        # planner watches to ask again which program draws a material (plan.Generation).
        self.generation = 0
        # Its layout matches no block's: no material's bytes are ever "compatible" with it.
        self.fallback = Program("fallback", FALLBACK_GLSL, (-1, (), ()), -1, 0, Status.READY)

    def close(self) -> None:
        if self._compiler is not None and self._own_compiler:
            self._compiler.close()
            self._compiler = None
        elif self._compiler is not None:  # someone else's: only forget our requests
            for request in self._pending:
                self._compiler.discard(request)
        self.states.clear()
        self._pending.clear()
        for program in [*self._programs.values(), self.fallback]:
            if self._release is not None:
                self._release(program.gpu)
            program.gpu.clear()

    def _worker(self) -> Compiler:
        if self._compiler is None:
            self._compiler = IsolatedCompiler()  # started at the first new shader
        return self._compiler

    # --- shaders to programs ---

    def state(self, shader: Shader) -> ShaderState:
        state = self.states.get(id(shader))
        if state is not None:
            return state
        try:
            assembled = self._assemble(shader)
        except DiagnosticError as error:  # the target refuses it (e.g. a block too large)
            if not self.background:
                raise
            return self._register(shader, self._unassembled(shader, error.diagnostics))
        key = _glsl_key(assembled.glsl)
        program = self._programs.get(key)
        if program is None:
            program = Program(key, assembled.glsl, layout_signature(assembled),
                              next(self._serials), len(shader.textures),
                              records_per_buffer(assembled.layout, assembled.target))
            self._programs[key] = program
            if self._release is not None:
                # Holds the objects, not the program: run when the program dies.
                weakref.finalize(program, self._release, program.gpu).atexit = False
            program.names.add(shader.name)
            self._start(program, assembled)
        else:
            program.names.add(shader.name)
            if program.status is not Status.PENDING:  # file it under its new name too
                self._settle(program, program.diagnostics)
            if program.status is Status.READY:
                # A good version seen before (a broken edit undone) is the name's current
                # one again: the newer failure is no longer what it draws.
                self.errors.pop(shader.name, None)
                self._failed_serial.pop(shader.name, None)
        return self._register(shader, program)

    def _register(self, shader: Shader, program: Program) -> ShaderState:
        state = ShaderState(shader.name, program, program.layout)
        self.generation += 1
        self.states[id(shader)] = state
        # Popped when the Shader dies, before its id can be reused; the finalizer holds
        # the dict, not this object, and is not run at exit.
        weakref.finalize(shader, self.states.pop, id(shader), None).atexit = False
        return state

    def _unassembled(self, shader: Shader, diagnostics: list[Diagnostic]) -> Program:
        """A failed program without GLSL; its layout matches no other, so no other
        version's pipeline is ever drawn with its materials' bytes."""
        serial = next(self._serials)
        program = Program(f"unassembled:{serial}", "", (-1, (), ()), serial,
                          names={shader.name})
        self._settle(program, diagnostics)
        return program

    def _start(self, program: Program, assembled: AssembledShader) -> None:
        if not self.isolate or (self._proven is not None and program.glsl in self._proven):
            self._settle(program, [])
        elif self.background:
            self._pending[self._worker().submit(assembled)] = program
        else:
            with self.compile_clock():
                diagnostics = self._worker().compile(assembled)
            self._answered(program, diagnostics)

    def _answered(self, program: Program, diagnostics: list[Diagnostic]) -> None:
        """The worker's verdict; a pass is remembered as proven."""
        if not diagnostics and self._proven is not None:
            self._proven.add(program.glsl)
        self._settle(program, diagnostics)

    def _settle(self, program: Program, diagnostics: list[Diagnostic]) -> None:
        self.generation += 1
        if diagnostics:
            program.status, program.diagnostics = Status.FAILED, diagnostics
            for name in program.names:
                self.errors[name] = diagnostics
                self._failed_serial[name] = program.serial
            return
        program.status = Status.READY
        for name in program.names:
            last = self._last_good.get(name)
            if last is None or last.serial < program.serial:
                self._last_good[name] = program
            # A newer good version clears the error of an older broken one.
            if self._failed_serial.get(name, -1) < program.serial:
                self.errors.pop(name, None)
                self._failed_serial.pop(name, None)

    def poll(self) -> None:
        """Collect the worker's answers that have arrived; never waits."""
        if not self._pending:
            return
        compiler = self._worker()
        for request, program in list(self._pending.items()):
            diagnostics = compiler.result(request)
            if diagnostics is not None:
                del self._pending[request]
                self._answered(program, diagnostics)

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for every pending compile (each up to `timeout` seconds); True when none
        is left pending."""
        if self._pending:
            compiler = self._worker()
            for request, program in list(self._pending.items()):
                diagnostics = compiler.wait(request, timeout)
                if diagnostics is not None:
                    del self._pending[request]
                    self._answered(program, diagnostics)
        return not self._pending

    def last_good(self, name: str) -> Program | None:
        return self._last_good.get(name)

    def counts(self) -> dict[str, int]:
        programs = list(self._programs.values())
        return {"shaders": len(self.states), "programs": len(programs),
                "pipelines": sum(len(p.gpu.variants) for p in programs),
                "compiles_pending": len(self._pending)}


def needs_worker(shaders: Iterable[Shader], assemble: Assemble,
                 proven: ProvenShaders | None) -> bool:
    """Whether isolated Programs over `assemble` and `proven` send one of `shaders` to the
    compile worker: one whose GLSL is not proven (one its target refuses is reported at
    its line, never compiled). What a caller asks to start the worker early."""
    for shader in shaders:
        try:
            glsl = assemble(shader).glsl
        except DiagnosticError:
            continue
        if proven is None or glsl not in proven:
            return True
    return False
