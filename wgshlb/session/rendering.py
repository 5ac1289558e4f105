"""Drawing a live scene from Python: `render` through the rasterizer, the GL backend or the
ray tracer, with the renderers made on first use and kept until `close` (a Session is a
context manager); and the rules every caller of a backend shares, the command line too:
which shaders skip the compile worker, and why a frame cannot be drawn (README, "The
Session")."""

from __future__ import annotations

import weakref
from pathlib import Path
from typing import Self

import wgpu

from wgshlb.budget import DEFAULT_BUDGET, BudgetError, MemoryBudget
from wgshlb.diagnostics import DiagnosticError
from wgshlb.glsl.proven import ProvenShaders
from wgshlb.gpu.device import request_device
from wgshlb.language.cache import ParseCache
from wgshlb.language.types import TYPES, PropertyType
from wgshlb.language.values import ValueRuleError, coerce
from wgshlb.render.gl_renderer import GL_LAYOUTS, GlRenderer
from wgshlb.render.image import RenderedImage
from wgshlb.render.raytracer import RayTracer, traceable_problems
from wgshlb.render.renderer import (
    BINDINGS,
    FrameSource,
    RenderedFrame,
    Renderer,
    frame_bytes,
)
from wgshlb.scene.build import BuiltScene
from wgshlb.session.live import LiveScene, SessionError

BACKENDS = ("vulkan", "gl")
SAMPLE_COUNTS = (1, 4)
_SIZE = PropertyType(TYPES["uvec2"])  # (W, H): the value rule's whole numbers, one fills both


def proven_shaders(root: Path | None) -> ProvenShaders | None:
    """The shaders that skip the compile worker, having passed it before: none for a scene
    under a root (untrusted: every shader it draws goes through the worker)."""
    return None if root is not None else ProvenShaders.default()


def frame_problem(source: FrameSource, width: int, height: int, msaa: int,
                  budget: MemoryBudget) -> str | None:
    """Why `source` cannot draw a frame of this size, naming the limit: over the backend's
    limits, or buffers that would pass the memory budget; else None, and `budget` holds
    the frame's buffers."""
    limit = source.size_problem(width, height, msaa)
    if limit is not None:
        return limit
    try:
        budget.reserve(("frame", type(source).__name__),
                       f"a frame of {width} x {height} (msaa {msaa})",
                       frame_bytes(source, width, height, msaa))
    except BudgetError as error:
        return str(error)
    return None


class Renderers:
    """The renderers one session made, one per kind and setting, the rasterizers and the
    tracer on one wgpu device; released together by `close`."""

    def __init__(self, proven: ProvenShaders | None) -> None:
        self._proven = proven
        self._device: wgpu.GPUDevice | None = None
        self._made: dict[tuple[str, str], Renderer | GlRenderer | RayTracer] = {}
        self.closed = False

    def _wgpu_device(self) -> wgpu.GPUDevice:
        if self._device is None:
            self._device = request_device()
        return self._device

    def rasterizer(self, binding: str) -> Renderer:
        made = self._made.get(("vulkan", binding))
        if made is None:
            made = self._made["vulkan", binding] = Renderer(
                self._wgpu_device(), binding=binding, proven=self._proven)
        assert isinstance(made, Renderer)
        return made

    def gl(self, gl_layout: str) -> GlRenderer:
        made = self._made.get(("gl", gl_layout))
        if made is None:
            made = self._made["gl", gl_layout] = GlRenderer(gl_layout)
        assert isinstance(made, GlRenderer)
        return made

    def tracer(self) -> RayTracer:
        made = self._made.get(("trace", ""))
        if made is None:
            made = self._made["trace", ""] = RayTracer(self._wgpu_device())
        assert isinstance(made, RayTracer)
        return made

    def close(self) -> None:
        """Close every renderer (their compile workers stop, their GPU objects are
        released) and let the device go; again, nothing happens."""
        made, self._made = list(self._made.values()), {}
        self._device = None
        self.closed = True
        for renderer in made:
            renderer.close()


def _choice(name: str, value: object, choices: tuple) -> None:
    if value not in choices:
        raise SessionError(f"render: {name} is one of {', '.join(map(repr, choices))}, "
                           f"got {value!r}")


def _flag(name: str, value: object) -> None:
    if not isinstance(value, bool):
        raise SessionError(f"render: {name} is True or False, got {value!r}")


class RenderingScene(LiveScene):
    """A live scene that draws itself: `render` makes the renderers it needs on first use
    and keeps them; `close` (or leaving a `with` block) releases them, and a session left
    unclosed releases them when it is garbage-collected."""

    def __init__(self, built: BuiltScene, path: Path, cache: ParseCache | None = None,
                 root: Path | None = None, memory_budget: int = DEFAULT_BUDGET) -> None:
        super().__init__(built, path, cache, root, memory_budget)
        self._renderers = Renderers(proven_shaders(root))
        # Not at exit: the process's end takes the compile workers and the GPU with it.
        weakref.finalize(self, self._renderers.close).atexit = False

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        """Release the renderers `render` made (compile workers, GPU objects, the device);
        the scene and its edits stay usable, but `render` is refused from then on.
        Closing again does nothing."""
        self._renderers.close()

    def render(self, size: object = None, *, backend: str = "vulkan", raytrace: bool = False,
               msaa: int = 1, binding: str | None = None, gl_layout: str | None = None,
               shadows: bool | None = None, bounces: int | None = None) -> RenderedImage:
        """The scene as it stands now, drawn offscreen as `wgshlb render` draws it with the
        same options: `size` (W, H), default the scene's `size`; `backend` "vulkan" or
        "gl" (msaa 1 only); `raytrace` (through wgpu); `msaa` 1 or 4; `binding`
        (rasterizer: "batched" or "per-material"), `gl_layout` (gl: "std140" or
        "shared"), `shadows` and `bounces` (tracer; default True and 1). An option given
        where it does nothing is refused, as on the command line. Raises SessionError
        for a refused option or size, DiagnosticError for a shader that does not
        compile or trace."""
        if self._renderers.closed:
            raise SessionError("render: this session was closed, and its renderers with it")
        width, height = self._frame_size(size)
        source = self._source(backend, raytrace, msaa, binding, gl_layout, shadows, bounces)
        tracer = source if isinstance(source, RayTracer) else None

        def draw() -> RenderedFrame:  # with its coverage: the PNG's alpha, as the CLI's
            return source.render(self.scene, self.actors, width, height, msaa, coverage=True)

        with self.loading() as budget:
            problem = frame_problem(source, width, height, msaa, budget)
            if problem is not None:
                raise SessionError(f"render: size {width} x {height}: {problem}")
            # The tracer draws holding the budget: it reserves its BVHs as it draws.
            frame = draw() if tracer is not None else None
        if frame is None:
            frame = draw()
        return RenderedImage(frame, tracer.last_stats if tracer is not None else None)

    def _frame_size(self, size: object) -> tuple[int, int]:
        if size is None:
            return self.scene.size
        try:
            width, height = coerce(_SIZE, size)
        except ValueRuleError as error:
            raise SessionError(f"render: size (W, H): {error}") from None
        if min(width, height) < 1:
            raise SessionError(f"render: size must be positive, got {width} x {height}")
        return int(width), int(height)

    def _source(self, backend: str, raytrace: bool, msaa: int, binding: str | None,
                gl_layout: str | None, shadows: bool | None,
                bounces: int | None) -> FrameSource:
        """The renderer for these options, each checked; one that does nothing for the
        chosen renderer is refused."""
        _choice("backend", backend, BACKENDS)
        _flag("raytrace", raytrace)
        _choice("msaa", msaa, SAMPLE_COUNTS)
        drawn_by = "raytrace=True" if raytrace else f"backend={backend!r}"
        for name, value, applies in (("binding", binding, "backend='vulkan'"),
                                     ("gl_layout", gl_layout, "backend='gl'"),
                                     ("shadows", shadows, "raytrace=True"),
                                     ("bounces", bounces, "raytrace=True")):
            if value is not None and applies != drawn_by:
                raise SessionError(f"render: {name} applies only with {applies}, not with "
                                   f"{drawn_by}")
        if raytrace:
            return self._tracer(backend, shadows, bounces)
        if backend == "gl":
            if msaa != 1:
                raise SessionError("render: the gl backend renders without MSAA: use msaa=1")
            _choice("gl_layout", gl_layout or GL_LAYOUTS[0], GL_LAYOUTS)
            return self._renderers.gl(gl_layout or GL_LAYOUTS[0])
        _choice("binding", binding or BINDINGS[0], BINDINGS)
        return self._renderers.rasterizer(binding or BINDINGS[0])

    def _tracer(self, backend: str, shadows: bool | None, bounces: int | None) -> RayTracer:
        if backend != "vulkan":
            raise SessionError("render: raytrace traces through wgpu: it takes no backend 'gl'")
        shadows = True if shadows is None else shadows
        bounces = 1 if bounces is None else bounces
        _flag("shadows", shadows)
        if isinstance(bounces, bool) or not isinstance(bounces, int) or bounces < 0:
            raise SessionError(f"render: bounces is a whole number >= 0, got {bounces!r}")
        problems = traceable_problems(self.actors)
        if problems:  # derivatives, discard, gl_FragCoord: at their lines
            raise DiagnosticError(problems)
        tracer = self._renderers.tracer()
        tracer.shadows, tracer.bounces = shadows, bounces
        tracer.reflectivity = self.reflectivity()
        return tracer
