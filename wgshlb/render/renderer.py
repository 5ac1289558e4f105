"""The wgpu backend: executes a FramePlan (wgshlb.render.plan) into a FrameTarget, Ds's
begin, actors and end phases, each actor drawn with its own material's shader (or its
last good version, or the fallback: render/programs.py) and nothing drawn, bound or
uploaded that the frame does not need. `render` plans, draws offscreen and reads back;
an editor calls `prepare`, `execute` into its own target and `read_back` (README,
"The renderer")."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Protocol

import numpy as np
import wgpu

from wgshlb.diagnostics import Diagnostic, DiagnosticError
from wgshlb.glsl.assemble import assemble_fragment
from wgshlb.glsl.bindings import (
    ACTORS_BINDING,
    ACTORS_GROUP,
    CAMERA_BINDING,
    FRAME_GROUP,
    LIGHTS_BINDING,
    MATERIAL_GROUP,
)
from wgshlb.glsl.pipeline_state import create_material_pipeline, vertex_module
from wgshlb.glsl.proven import ProvenShaders
from wgshlb.gpu.device import request_device
from wgshlb.material import CHANGES, Material
from wgshlb.render.batches import MaterialArrays
from wgshlb.render.frame_data import ACTOR_DTYPE, CAMERA_DTYPE, LIGHTS_DTYPE
from wgshlb.render.plan import FramePlan, FramePlanner, GroupKey, Run
from wgshlb.render.programs import (
    FAILED,
    PENDING,
    READY,
    Assemble,
    CompileClock,
    Compiler,
    Program,
    Programs,
    ShaderState,
)
from wgshlb.render.resources import (
    UNIFORM_USAGE,
    GpuMaterial,
    GpuMesh,
    MaterialCache,
    MeshCache,
)
from wgshlb.render.stats import FrameStats, FrameTimes
from wgshlb.render.targets import (
    MSAA_FORMAT,
    OFFSCREEN_FORMAT,
    FrameTarget,
    TargetPool,
    read_image,
)
from wgshlb.render.textures import MaterialLayouts, TextureCache
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import MeshData
from wgshlb.scene.model import Scene

__all__ = [
    "MSAA_FORMAT", "OFFSCREEN_FORMAT", "DrawCommand", "DrawnFrame", "FramePlan", "FrameStats",
    "FrameSource", "FrameTarget", "FrameTimes", "GpuMaterial", "GpuMesh", "RenderedFrame",
    "Renderer", "Run",
    "encode_draws",
]

# How a draw shows its material: with its own shader, with the last good version of it,
# or with the fallback.
OWN, STALE, FALLBACK = 0, 1, 2
# How materials reach the shaders: all of a program's (and texture set's) in one array of
# records, indexed by the actor's record (render/batches.py), or each in its own buffer
# and bind group.
BINDINGS = ("batched", "per-material")
_STAGES = wgpu.ShaderStage.VERTEX | wgpu.ShaderStage.FRAGMENT


@dataclass(slots=True)  # made once per draw every frame: slots make that cheap
class DrawCommand:
    """One draw call; the pipeline, material bind group and mesh only where they change."""

    index_count: int
    instance_count: int
    first_instance: int
    pipeline: wgpu.GPURenderPipeline | None = None
    bind_group: wgpu.GPUBindGroup | None = None
    mesh: GpuMesh | None = None


def changed_ranges(old: bytes, new: bytes, record: int) -> list[tuple[int, int]]:
    """The byte ranges of whole `record`-sized records where `new` differs from `old`
    (everything when their sizes differ), each run of changed records one range: a frame
    where one actor moved writes one record."""
    if len(old) != len(new):
        return [(0, len(new))]
    rows = np.frombuffer(new, np.uint8).reshape(-1, record)
    changed = np.flatnonzero((rows != np.frombuffer(old, np.uint8).reshape(-1, record))
                             .any(axis=1))
    if not len(changed):
        return []
    breaks = np.flatnonzero(np.diff(changed) > 1)
    starts = np.concatenate([changed[:1], changed[breaks + 1]])
    ends = np.concatenate([changed[breaks], changed[-1:]]) + 1
    return [(int(a) * record, int(b) * record) for a, b in zip(starts, ends, strict=True)]


def encode_draws(pass_: wgpu.GPURenderPassEncoder, draws: list[DrawCommand]) -> None:
    for draw in draws:
        if draw.pipeline is not None:
            pass_.set_pipeline(draw.pipeline)
        if draw.bind_group is not None:
            pass_.set_bind_group(MATERIAL_GROUP, draw.bind_group)
        if draw.mesh is not None:
            pass_.set_vertex_buffer(0, draw.mesh.vertices)
            pass_.set_index_buffer(draw.mesh.indices, wgpu.IndexFormat.uint32)
        pass_.draw_indexed(draw.index_count, draw.instance_count, 0, 0, draw.first_instance)


def _coverage_draws(plan: FramePlan, meshes: MeshCache, pipeline: wgpu.GPURenderPipeline,
                    group: wgpu.GPUBindGroup) -> list[DrawCommand]:
    """The plan's runs, all drawn with one pipeline and material group."""
    draws = [DrawCommand(m.index_count, r.instance_count, r.first_instance, mesh=m)
             for r in plan.runs for m in [meshes.buffers(r.mesh_key, r.mesh)]]
    if draws:
        draws[0].pipeline, draws[0].bind_group = pipeline, group
    return draws


@dataclass
class DrawnFrame:
    """What `execute` did: submitted, not waited for."""

    stats: FrameStats = field(default_factory=FrameStats)
    times: FrameTimes = field(default_factory=FrameTimes)


@dataclass
class RenderedFrame:
    image: np.ndarray  # (H, W, 4) float32, the shaders' outputs
    stats: FrameStats = field(default_factory=FrameStats)
    times: FrameTimes = field(default_factory=FrameTimes)
    # render(..., coverage=True): (H, W) float32, 1 where something was drawn, the
    # background's alpha elsewhere (with MSAA, the samples' mean): the PNG's alpha.
    coverage: np.ndarray | None = None


class FrameSource(Protocol):
    """What draws a whole frame offscreen and reads it back: the Renderer, the GL
    backend, the ray tracer; what --frames and --check-nan draw with."""

    def render(self, scene: Scene, actors: list[RenderActor], width: int, height: int,
               msaa: int = 1, coverage: bool = False) -> RenderedFrame: ...

    # The bytes a frame's targets and buffers take per sample (see frame_bytes).
    sample_bytes: int

    def size_problem(self, width: int, height: int, msaa: int = 1) -> str | None:
        """Why a frame of this size cannot be drawn here, naming the limit; else None."""
        ...


# Per pixel, whichever backend drew it: the float32 image read back, and its copy as an
# array (the resolve target on MSAA is counted with the samples).
_PIXEL_BYTES = 2 * 16


def frame_bytes(source: FrameSource, width: int, height: int, msaa: int = 1) -> int:
    """What drawing one frame takes: the source's per-sample targets and the image."""
    return width * height * (msaa * source.sample_bytes + _PIXEL_BYTES)


class FragmentPipelines:
    """What the rasterizer makes of a program (Program.gpu): its shader module, and a
    pipeline per (color format, sample count) over the pipeline layout for its count of
    material textures."""

    def __init__(self, device: wgpu.GPUDevice,
                 layout: Callable[[int], wgpu.GPUPipelineLayout], clock: CompileClock) -> None:
        self.device = device
        self._layout = layout
        self._clock = clock
        self._vertex = vertex_module(device)

    def __call__(self, program: Program, color_format: str, sample_count: int,
                 stats: FrameStats) -> wgpu.GPURenderPipeline:
        gpu = program.gpu
        pipeline = gpu.variants.get((color_format, sample_count))
        if pipeline is None:
            with self._clock():
                if gpu.module is None:
                    gpu.module = self.device.create_shader_module(code=program.glsl,
                                                                  label="material_frag")
                pipeline = create_material_pipeline(
                    self.device, self._vertex, gpu.module, color_format, sample_count,
                    self._layout(program.textures))
            gpu.variants[(color_format, sample_count)] = pipeline
            stats.pipelines_compiled += 1
        return pipeline


def adapter_size_problem(device: wgpu.GPUDevice, width: int, height: int) -> str | None:
    """A frame's image over the largest texture the wgpu adapter makes, else None."""
    largest = device.limits["max-texture-dimension-2d"]
    if max(width, height) > largest:
        return f"this adapter's images are at most {largest} pixels a side"
    return None


def fragment_assembler(batched: bool) -> Assemble:
    """How the rasterizer makes a Shader's GLSL: its programs', and what a caller asks
    to know which shaders those programs will send to the compile worker."""
    return partial(assemble_fragment, batched=batched)


class Renderer:
    """Owns the GPU objects: pipelines, material and mesh buffers, frame blocks, targets.

    Compiling (see programs.Programs):
    - `isolate` (default): every new fragment shader is compiled first in a worker
      process, so a naga abort on user code (gfx-rs/wgpu#4540) is a diagnostic, not a
      dead process. Without `background` the frame waits for it and a shader error
      raises DiagnosticError, as `wgshlb render` needs.
    - `background`: the frame never waits. Until a shader's compile answers, or when it
      fails, each of its materials is drawn with the last good version of its shader
      (its own last one, else the newest good one of the same name with the same block
      layout), or else with the magenta fallback; FrameStats counts these draws, and
      `shader_errors` holds the failures.
    - `compiler`: an object with IsolatedCompiler's submit/result/wait/compile API to use
      instead of starting one (not closed by the renderer).
    - `binding`: "batched" (the default) or "per-material" (see BINDINGS).
    - `proven`: shaders the worker passed before (glsl/proven.py) skip it.
    """

    def __init__(self, device: wgpu.GPUDevice | None = None, isolate: bool = True,
                 background: bool = False, compiler: Compiler | None = None,
                 binding: str = "batched", proven: ProvenShaders | None = None) -> None:
        if binding not in BINDINGS:
            raise ValueError(f"binding must be one of {', '.join(BINDINGS)}, not {binding!r}")
        self.binding = binding
        self.batched = binding == "batched"
        self.device = device or request_device()
        frame_layout = self.device.create_bind_group_layout(entries=[
            {"binding": CAMERA_BINDING, "visibility": _STAGES, "buffer": {"type": "uniform"}},
            {"binding": LIGHTS_BINDING, "visibility": _STAGES, "buffer": {"type": "uniform"}},
        ])
        self._actors_layout = self.device.create_bind_group_layout(entries=[
            {"binding": ACTORS_BINDING, "visibility": wgpu.ShaderStage.VERTEX,
             "buffer": {"type": "read-only-storage"}},
        ])
        self._frame_layout = frame_layout
        # The material group's layout, and so the pipeline layout, per count of textures.
        self._material_layout = MaterialLayouts(self.device)
        self._pipeline_layouts: dict[int, wgpu.GPUPipelineLayout] = {}
        self._programs = Programs(fragment_assembler(self.batched),
                                  isolate=isolate, background=background, compiler=compiler,
                                  proven=proven)
        self._pipelines = FragmentPipelines(self.device, self._pipeline_layout,
                                            self._programs.compile_clock)
        self._states = self._programs.states
        self._textures = TextureCache(self.device)
        self._materials = MaterialCache(self.device, self._material_layout, self._textures)
        self._arrays = MaterialArrays(self.device, self._material_layout, self._textures)
        self._meshes = MeshCache(self.device)
        self._targets = TargetPool(self.device)
        self._camera_buffer = self.device.create_buffer(size=CAMERA_DTYPE.itemsize,
                                                        usage=UNIFORM_USAGE)
        self._lights_buffer = self.device.create_buffer(size=LIGHTS_DTYPE.itemsize,
                                                        usage=UNIFORM_USAGE)
        self._frame_group = self.device.create_bind_group(layout=frame_layout, entries=[
            {"binding": CAMERA_BINDING, "resource": {"buffer": self._camera_buffer}},
            {"binding": LIGHTS_BINDING, "resource": {"buffer": self._lights_buffer}},
        ])
        self._frame_bytes = b""  # what the camera and lights buffers hold
        self._actor_buffer, self._actor_group = self._actor_storage(ACTOR_DTYPE.itemsize)
        self._actor_bytes = b""  # what the actor buffer holds
        self._fallback_group: wgpu.GPUBindGroup | None = None
        self._planner = FramePlanner(self._material_group, lambda: self._programs.generation)
        # Batched: the materials list, material stamp and program generation of the last
        # records written; a frame where none moved writes no record and asks no material.
        self._records_written: tuple[list[Material], int, int] = ([], -1, -1)

    def _pipeline_layout(self, textures: int) -> wgpu.GPUPipelineLayout:
        layout = self._pipeline_layouts.get(textures)
        if layout is None:
            groups = {FRAME_GROUP: self._frame_layout,
                      MATERIAL_GROUP: self._material_layout(textures),
                      ACTORS_GROUP: self._actors_layout}
            layout = self._pipeline_layouts[textures] = self.device.create_pipeline_layout(
                bind_group_layouts=[groups[index] for index in sorted(groups)])
        return layout

    @property
    def isolate(self) -> bool:
        return self._programs.isolate

    @property
    def background(self) -> bool:
        return self._programs.background

    @property
    def shader_errors(self) -> dict[str, list[Diagnostic]]:
        """Shader name -> the diagnostics of its newest version that failed to compile,
        until a newer version compiles (background mode; blocking mode raises them)."""
        return self._programs.errors

    sample_bytes = 16 + 4 + 16  # rgba32float color and depth32float; the MSAA resolve

    def size_problem(self, width: int, height: int, msaa: int = 1) -> str | None:
        return adapter_size_problem(self.device, width, height)

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the compile worker and release the cached GPU objects."""
        self._programs.close()
        self._materials.clear()
        self._arrays.clear()
        self._textures.clear()
        self._meshes.clear()
        self._targets.clear()

    def wait_for_shaders(self, timeout: float | None = None) -> bool:
        """Wait for the background compiles in flight (each up to `timeout` seconds);
        True when none is left pending."""
        return self._programs.wait(timeout)

    def gpu_object_counts(self) -> dict[str, int]:
        """Live cache entries: materials, meshes, textures, shaders (Shader objects seen),
        programs (distinct GLSL), pipelines, compiles_pending, targets, depth_buffers."""
        return {"materials": len(self._arrays) if self.batched else len(self._materials),
                "meshes": len(self._meshes),
                "textures": len(self._textures),
                **self._programs.counts(), **self._targets.counts()}

    # --- cached GPU objects ---

    def _choose(self, material: Material) -> tuple[Program, ShaderState]:
        """The program to draw `material` with now, and its own shader's state."""
        # Once per material and frame, twice: kept to two dict lookups when all is well.
        state = self._states.get(id(material.shader))
        if state is None:
            state = self._programs.state(material.shader)
        program = state.program
        if program.status is READY:
            return program, state
        return self._stand_in(material, state), state

    def _stand_in(self, material: Material, state: ShaderState) -> Program:
        """What draws a material whose shader is still compiling or failed: its own last
        good program, else its shader name's newest good one if that reads the same
        block layout, else the fallback. A blocking renderer raises the failure."""
        if state.program.status is FAILED and not self._programs.background:
            raise DiagnosticError(state.program.diagnostics)
        last = self._last_good_of(material)
        if last is not None:
            return last
        named = self._programs.last_good(state.name)
        if named is not None and named.layout == state.layout:
            return named
        return self._programs.fallback

    def _last_good_of(self, material: Material) -> Program | None:
        """The program the material was last drawn with as its own shader's."""
        if self.batched:
            slot = self._arrays.get(material)
            return None if slot is None else slot.program
        gpu = self._materials.get(material)
        return None if gpu is None else gpu.last_good

    def _material_group(self, material: Material) -> tuple[GroupKey, int]:
        """The plan's question: the program the material is drawn with now, the group of
        materials it is drawn in, and its record's index there. Per material: a group of
        its own. Batched: its slot in the batch of that program and its textures (a
        stand-in is its last good program, where it still has the slot it was drawn
        from, with the bytes written for that layout)."""
        program, state = self._choose(material)
        if program is self._programs.fallback:
            return (program.key, 0), 0
        if not self.batched:
            return (program.key, id(material)), 0
        number, index = self._arrays.place(material, program)
        return (program.key, number), index

    def pipeline_for(self, material: Material, color_format: str, sample_count: int,
                     stats: FrameStats) -> wgpu.GPURenderPipeline:
        """The pipeline `material` is drawn with now into targets of this format."""
        return self._pipelines(self._choose(material)[0], color_format, sample_count, stats)

    def material_binding(self, material: Material, stats: FrameStats) -> GpuMaterial:
        """The material's buffer and bind group, written only when its values changed."""
        return self._materials.binding(material, stats)

    def mesh_buffers(self, mesh_key: str, mesh: MeshData) -> GpuMesh:
        return self._meshes.buffers(mesh_key, mesh)

    def offscreen_target(self, width: int, height: int, msaa: int = 1) -> FrameTarget:
        """The renderer's own target of this size: rgba32float (exact outputs) without
        MSAA, rgba16float resolved with it; only the last size of each is kept."""
        return self._targets.offscreen(width, height, msaa)

    def _fallback_binding(self) -> wgpu.GPUBindGroup:
        """A material group for fallback draws: the pipeline layout needs one bound,
        though the fallback shader reads none."""
        if self._fallback_group is None:
            buffer = self.device.create_buffer(size=16, usage=UNIFORM_USAGE)
            self._fallback_group = self._textures.material_group(
                self._material_layout(0), buffer, (), FrameStats())
        return self._fallback_group

    def _actor_storage(self, size: int) -> tuple[wgpu.GPUBuffer, wgpu.GPUBindGroup]:
        buffer = self.device.create_buffer(
            size=size, usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_DST)
        group = self.device.create_bind_group(
            layout=self._actors_layout,
            entries=[{"binding": ACTORS_BINDING, "resource": {"buffer": buffer}}])
        return buffer, group

    # --- the frame ---

    def render(self, scene: Scene, actors: list[RenderActor], width: int, height: int,
               msaa: int = 1, coverage: bool = False) -> RenderedFrame:
        """Plan, draw into its own target, read the image back (and its `coverage`)."""
        compiled = self._programs.compile_clock.seconds
        target = self.offscreen_target(width, height, msaa)
        plan = self.prepare(scene, actors, width, height)
        drawn = self.execute(plan, target)
        start = time.perf_counter()
        image = self.read_back(target)
        drawn.times.gpu_readback = time.perf_counter() - start
        covered = self._coverage(plan, target) if coverage else None
        drawn.times.compile = self._programs.compile_clock.seconds - compiled
        return RenderedFrame(image, drawn.stats, drawn.times, covered)

    def _coverage(self, plan: FramePlan, target: FrameTarget) -> np.ndarray:
        """The plan drawn by the opaque fallback over the background's alpha: its alpha."""
        pipeline = self._pipelines(self._programs.fallback, target.format, target.sample_count,
                                   FrameStats())
        draws = _coverage_draws(plan, self._meshes, pipeline, self._fallback_binding())
        encoder = self.device.create_command_encoder()
        pass_ = self.begin_pass(encoder, target, (0.0, 0.0, 0.0, plan.background[3]))
        encode_draws(pass_, draws)
        pass_.end()
        self.device.queue.submit([encoder.finish()])
        return self.read_back(target)[..., 3]

    def prepare(self, scene: Scene, actors: list[RenderActor], width: int,
                height: int) -> FramePlan:
        """The update and lights phases (plan.FramePlanner), with the materials sorted by
        the pipeline each is drawn with now. Collects finished background compiles
        first; a blocking renderer compiles each new shader here."""
        self._programs.poll()
        return self._planner.plan(scene, actors, width, height)

    def execute(self, plan: FramePlan, target: FrameTarget) -> DrawnFrame:
        """Upload what changed, encode the planned draws into `target` and submit;
        waits for nothing (read_back does)."""
        if (plan.width, plan.height) != (target.width, target.height):
            raise ValueError(f"a plan for {plan.width}x{plan.height} cannot draw into a "
                             f"{target.width}x{target.height} target")
        start = time.perf_counter()
        stats = replace(plan.stats)
        self.upload(plan, stats)
        if self.batched:
            self.upload_records(plan, stats)
        draws = self.draw_commands(plan, target, stats)
        planned = time.perf_counter()
        encoder = self.device.create_command_encoder()
        pass_ = self.begin_pass(encoder, target, plan.background)
        encode_draws(pass_, draws)
        pass_.end()
        commands = encoder.finish()
        encoded = time.perf_counter()
        self.device.queue.submit([commands])
        times = FrameTimes(update=plan.seconds + planned - start, encode=encoded - planned,
                           submit=time.perf_counter() - encoded)
        return DrawnFrame(stats, times)

    def read_back(self, target: FrameTarget) -> np.ndarray:
        """The target's image as (H, W, 4) float32 (the resolved one with MSAA); waits
        for the GPU."""
        return read_image(self.device, target.image)

    def upload(self, plan: FramePlan, stats: FrameStats) -> None:
        """Write the camera, lights and actor blocks where they differ from the buffers."""
        frame = plan.camera_bytes + plan.lights_bytes
        if frame != self._frame_bytes:
            self.device.queue.write_buffer(self._camera_buffer, 0, plan.camera_bytes)
            self.device.queue.write_buffer(self._lights_buffer, 0, plan.lights_bytes)
            stats.frame_bytes += len(frame)
            self._frame_bytes = frame
        data = plan.actor_bytes or bytes(ACTOR_DTYPE.itemsize)  # a binding is never empty
        if self._actor_buffer.size < len(data):
            self._actor_buffer, self._actor_group = self._actor_storage(
                max(len(data), 2 * self._actor_buffer.size))
            self._actor_bytes = b""
        if data != self._actor_bytes:
            for start, end in changed_ranges(self._actor_bytes, data, ACTOR_DTYPE.itemsize):
                self.device.queue.write_buffer(self._actor_buffer, start, data[start:end])
                stats.actor_bytes += end - start
            self._actor_bytes = data

    def upload_records(self, plan: FramePlan, stats: FrameStats) -> None:
        """Batched: write the records of the materials in view whose values changed. A
        material drawn with a stand-in reading another block layout keeps the bytes it
        had (they would be misread)."""
        listed, stamp, generation = self._records_written
        materials = plan.materials
        if materials is listed and generation == self._programs.generation:
            if stamp == CHANGES.count:
                return
            materials = [m for m in materials if m.stamp > stamp]
        self._records_written = (plan.materials, CHANGES.count, self._programs.generation)
        fallback = self._programs.fallback
        for material in materials:
            program, state = self._choose(material)
            if program is fallback:
                continue
            if program is state.program:
                self._arrays.upload(material, stats)
                self._arrays.slots[id(material)].program = program
            elif program.layout == state.layout:
                self._arrays.upload(material, stats)

    def draw_commands(self, plan: FramePlan, target: FrameTarget,
                      stats: FrameStats) -> list[DrawCommand]:
        """The plan's runs as draws into targets like `target`, naming the pipeline, bind
        group and buffers only where they change; writes the materials that changed."""
        draws: list[DrawCommand] = []
        append = draws.append
        current_pipeline = current_group = current_gpu_mesh = None
        current_material: Material | None = None
        current_mesh: MeshData | None = None
        pipeline = group = gpu_mesh = None
        drawn_as = OWN
        pipeline_switches = group_switches = stale = fallbacks = 0
        unready: set[Program] = set()
        fallback = self._programs.fallback
        materials = self._materials.entries
        variant = (target.format, target.sample_count)  # a key of FragmentPipelines
        for run in plan.runs:
            material = run.material
            if material is not current_material:
                current_material = material
                program, state = self._choose(material)
                pipeline = program.gpu.variants.get(variant) or self._pipelines(
                    program, target.format, target.sample_count, stats)
                if self.batched and program is not fallback:
                    group = self._arrays.bind_group(material, stats)
                    drawn_as = OWN if program is state.program else STALE
                    if drawn_as:
                        unready.add(state.program)
                elif program is state.program:
                    binding = materials.get(id(material))
                    if binding is None or binding.version != material.version:
                        binding = self._materials.binding(material, stats)
                    binding.last_good, group, drawn_as = program, binding.bind_group, OWN
                else:
                    unready.add(state.program)
                    if program is fallback:
                        group, drawn_as = self._fallback_binding(), FALLBACK
                    else:
                        # Values laid out for another block would be misread: while the
                        # layouts differ the buffer keeps those of the last good version.
                        upload = program.layout == state.layout
                        group = self._materials.binding(material, stats, upload).bind_group
                        drawn_as = STALE
            if run.mesh is not current_mesh:
                current_mesh, gpu_mesh = run.mesh, self._meshes.buffers(run.mesh_key, run.mesh)
            command = DrawCommand(gpu_mesh.index_count, run.instance_count, run.first_instance)
            if pipeline is not current_pipeline:
                command.pipeline = current_pipeline = pipeline
                pipeline_switches += 1
            if group is not current_group:
                command.bind_group = current_group = group
                group_switches += 1
            if gpu_mesh is not current_gpu_mesh:
                command.mesh = current_gpu_mesh = gpu_mesh
            append(command)
            if drawn_as:
                stale += drawn_as == STALE
                fallbacks += drawn_as == FALLBACK
        stats.pipeline_switches += pipeline_switches
        stats.bind_group_switches += group_switches
        stats.stale_draws += stale
        stats.fallback_draws += fallbacks
        stats.shaders_pending = sum(p.status is PENDING for p in unready)
        stats.shaders_failed = sum(p.status is FAILED for p in unready)
        return draws

    def begin_pass(self, encoder: wgpu.GPUCommandEncoder, target: FrameTarget,
                   background: tuple[float, float, float, float]) -> wgpu.GPURenderPassEncoder:
        """A pass that clears `target` to `background` (depth to 0: reversed Z), with the
        frame and actor groups bound."""
        depth = target.depth_view or self._targets.depth(target.width, target.height,
                                                         target.sample_count)
        pass_ = encoder.begin_render_pass(
            color_attachments=[{
                "view": target.view, "resolve_target": target.resolve_view,
                "clear_value": background, "load_op": "clear",
                # Once resolved, the multisampled texels are not needed.
                "store_op": "store" if target.resolve_view is None else "discard",
            }],
            depth_stencil_attachment={
                "view": depth, "depth_clear_value": 0.0,
                "depth_load_op": "clear", "depth_store_op": "discard",
            },
        )
        pass_.set_bind_group(FRAME_GROUP, self._frame_group)
        pass_.set_bind_group(ACTORS_GROUP, self._actor_group)
        return pass_
