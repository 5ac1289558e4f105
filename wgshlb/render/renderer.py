"""The offscreen renderer: Ds's frame phases (update, begin, lights, actors, end) on wgpu,
each actor drawn with its own material's shader, skipping all the frame does not need."""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field

import numpy as np
import wgpu

from wgshlb.diagnostics import DiagnosticError
from wgshlb.glsl.assemble import assemble_fragment
from wgshlb.glsl.compile import IsolatedCompiler
from wgshlb.glsl.pipeline_state import DEPTH_FORMAT, create_material_pipeline, vertex_module
from wgshlb.gpu.device import request_device
from wgshlb.language.model import Shader
from wgshlb.material import Material
from wgshlb.render.frame_data import (
    ACTOR_DTYPE,
    CAMERA_DTYPE,
    LIGHTS_DTYPE,
    actor_records,
    camera_record,
    frustum_planes,
    lights_record,
    lights_sent,
    look_at,
    model_matrices,
    projection_matrix,
)
from wgshlb.scene.build import RenderActor
from wgshlb.scene.model import Scene

FLOAT_FORMAT = "rgba32float"  # exact shader outputs; not multisampleable in WebGPU
MSAA_FORMAT = "rgba16float"  # the float format that multisamples and resolves
_UNIFORM = wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST
_STAGES = wgpu.ShaderStage.VERTEX | wgpu.ShaderStage.FRAGMENT


@dataclass
class FrameStats:
    draws: int = 0
    instanced_groups: int = 0  # draws of more than one instance
    pipeline_switches: int = 0
    bind_group_switches: int = 0  # material bind groups set
    material_bytes: int = 0
    frame_bytes: int = 0  # camera and lights
    actor_bytes: int = 0
    actors_drawn: int = 0
    actors_hidden: int = 0
    actors_culled: int = 0
    lights_sent: int = 0
    pipelines_compiled: int = 0

    @property
    def bytes_uploaded(self) -> int:
        return self.material_bytes + self.frame_bytes + self.actor_bytes


@dataclass
class GpuMesh:
    vertices: wgpu.GPUBuffer
    indices: wgpu.GPUBuffer
    index_count: int


@dataclass
class GpuMaterial:
    material: Material  # kept so that its id cannot be reused by another object
    buffer: wgpu.GPUBuffer
    bind_group: wgpu.GPUBindGroup
    size: int
    version: int = -1  # of the values on the GPU


@dataclass
class _Targets:
    color: wgpu.GPUTexture
    resolve: wgpu.GPUTexture | None
    depth: wgpu.GPUTexture


@dataclass
class FrameTimes:
    """Seconds spent in each part of a frame."""

    update: float = 0.0  # culling, sorting, uploads, the draw plan
    encode: float = 0.0
    submit: float = 0.0
    gpu_readback: float = 0.0  # waiting for the GPU and copying the image back


@dataclass
class DrawCommand:
    """One draw call; the pipeline, material bind group and mesh only where they change."""

    index_count: int
    instance_count: int
    first_instance: int
    pipeline: wgpu.GPURenderPipeline | None = None
    bind_group: wgpu.GPUBindGroup | None = None
    mesh: GpuMesh | None = None


def encode_draws(pass_: wgpu.GPURenderPassEncoder, draws: list[DrawCommand]) -> None:
    for draw in draws:
        if draw.pipeline is not None:
            pass_.set_pipeline(draw.pipeline)
        if draw.bind_group is not None:
            pass_.set_bind_group(1, draw.bind_group)
        if draw.mesh is not None:
            pass_.set_vertex_buffer(0, draw.mesh.vertices)
            pass_.set_index_buffer(draw.mesh.indices, wgpu.IndexFormat.uint32)
        pass_.draw_indexed(draw.index_count, draw.instance_count, 0, 0, draw.first_instance)


@dataclass
class FramePlan:
    targets: _Targets
    background: tuple[float, float, float, float]
    width: int
    height: int
    msaa: int
    draws: list[DrawCommand]
    stats: FrameStats
    times: FrameTimes = field(default_factory=FrameTimes)


@dataclass
class RenderedFrame:
    image: np.ndarray  # (H, W, 4) float32, the shaders' outputs
    stats: FrameStats = field(default_factory=FrameStats)
    times: FrameTimes = field(default_factory=FrameTimes)


def _shader_key(glsl: str) -> str:
    return hashlib.sha256(glsl.encode("utf-8")).hexdigest()[:16]


class Renderer:
    """Owns the GPU objects; `render` draws a scene's actors into an offscreen target.

    With `isolate`, every new fragment shader is compiled first in a worker process, so
    a naga abort on user code (gfx-rs/wgpu#4540) is a diagnostic, not a dead process.
    """

    def __init__(self, device: wgpu.GPUDevice | None = None, isolate: bool = True) -> None:
        self.device = device or request_device()
        self.isolate = isolate
        self._compiler: IsolatedCompiler | None = None  # started at the first new shader
        self._checked: set[str] = set()
        self._vertex = vertex_module(self.device)
        self._frame_layout = self.device.create_bind_group_layout(entries=[
            {"binding": 0, "visibility": _STAGES, "buffer": {"type": "uniform"}},
            {"binding": 1, "visibility": _STAGES, "buffer": {"type": "uniform"}},
        ])
        self._material_layout = self.device.create_bind_group_layout(entries=[
            {"binding": 0, "visibility": wgpu.ShaderStage.FRAGMENT, "buffer": {"type": "uniform"}},
        ])
        self._actors_layout = self.device.create_bind_group_layout(entries=[
            {"binding": 0, "visibility": wgpu.ShaderStage.VERTEX,
             "buffer": {"type": "read-only-storage"}},
        ])
        self._pipeline_layout = self.device.create_pipeline_layout(
            bind_group_layouts=[self._frame_layout, self._material_layout, self._actors_layout])
        self._camera_buffer = self.device.create_buffer(size=CAMERA_DTYPE.itemsize, usage=_UNIFORM)
        self._lights_buffer = self.device.create_buffer(size=LIGHTS_DTYPE.itemsize, usage=_UNIFORM)
        self._frame_group = self.device.create_bind_group(layout=self._frame_layout, entries=[
            {"binding": 0, "resource": {"buffer": self._camera_buffer}},
            {"binding": 1, "resource": {"buffer": self._lights_buffer}},
        ])
        self._frame_bytes = b""
        self._actor_buffer: wgpu.GPUBuffer | None = None
        self._actor_group: wgpu.GPUBindGroup | None = None
        self._actor_bytes = b""
        self._pipelines: dict[tuple[str, str, int], wgpu.GPURenderPipeline] = {}
        # (id(Shader), msaa) -> (the Shader, its key, its pipeline)
        self._resolved: dict[tuple[int, int], tuple[Shader, str, wgpu.GPURenderPipeline]] = {}
        self._meshes: dict[str, GpuMesh] = {}
        self._materials: dict[int, GpuMaterial] = {}
        self._targets: dict[tuple[int, int, int], _Targets] = {}

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the compile worker (GPU objects go with the Renderer)."""
        if self._compiler is not None:
            self._compiler.close()
            self._compiler = None

    # --- cached GPU objects ---

    def pipeline_for(self, material: Material, msaa: int,
                     stats: FrameStats) -> tuple[str, wgpu.GPURenderPipeline]:
        """(shader key, pipeline) of the material's shader: assembled, checked and
        compiled at its first use, then cached per (shader version, format, MSAA)."""
        shader = material.shader
        resolved = self._resolved.get((id(shader), msaa))
        if resolved is not None and resolved[0] is shader:
            return resolved[1], resolved[2]
        assembled = assemble_fragment(shader)
        key = _shader_key(assembled.glsl)
        if self.isolate and key not in self._checked:
            if self._compiler is None:
                self._compiler = IsolatedCompiler()
            diagnostics = self._compiler.compile(assembled)
            if diagnostics:
                raise DiagnosticError(diagnostics)
            self._checked.add(key)
        color_format = FLOAT_FORMAT if msaa == 1 else MSAA_FORMAT
        cache_key = (key, color_format, msaa)
        if cache_key not in self._pipelines:
            fragment = self.device.create_shader_module(code=assembled.glsl,
                                                        label="material_frag")
            self._pipelines[cache_key] = create_material_pipeline(
                self.device, self._vertex, fragment, color_format, msaa, self._pipeline_layout)
            stats.pipelines_compiled += 1
        # The shader itself is kept so that its id cannot be reused by another object.
        self._resolved[(id(shader), msaa)] = (shader, key, self._pipelines[cache_key])
        return key, self._pipelines[cache_key]

    def mesh_buffers(self, actor: RenderActor) -> GpuMesh:
        if actor.mesh_key not in self._meshes:
            vertices = actor.mesh.vertices()
            vertex_buffer = self.device.create_buffer_with_data(
                data=vertices.tobytes(), usage=wgpu.BufferUsage.VERTEX)
            indices = np.ascontiguousarray(actor.mesh.indices, dtype=np.uint32)
            index_buffer = self.device.create_buffer_with_data(
                data=indices.tobytes(), usage=wgpu.BufferUsage.INDEX)
            self._meshes[actor.mesh_key] = GpuMesh(vertex_buffer, index_buffer, len(indices))
        return self._meshes[actor.mesh_key]

    def material_binding(self, material: Material, stats: FrameStats) -> GpuMaterial:
        """The material's buffer and bind group, written only when its values changed."""
        gpu = self._materials.get(id(material))
        if gpu is not None and gpu.material is material and gpu.version == material.version:
            return gpu
        data = material.tobytes()  # a multiple of 16 bytes, as the copy alignment needs
        size = max(len(data), 16)  # an empty block still needs a bindable buffer
        if gpu is None or gpu.material is not material or gpu.size != size:
            buffer = self.device.create_buffer(size=size, usage=_UNIFORM)
            group = self.device.create_bind_group(layout=self._material_layout, entries=[
                {"binding": 0, "resource": {"buffer": buffer}}])
            gpu = self._materials[id(material)] = GpuMaterial(material, buffer, group, size)
        if data:
            self.device.queue.write_buffer(gpu.buffer, 0, data)
            stats.material_bytes += len(data)
        gpu.version = material.version
        return gpu

    def _target(self, width: int, height: int, msaa: int) -> _Targets:
        key = (width, height, msaa)
        if key not in self._targets:
            size = (width, height, 1)
            usage = wgpu.TextureUsage.RENDER_ATTACHMENT | wgpu.TextureUsage.COPY_SRC
            if msaa == 1:
                color = self.device.create_texture(size=size, format=FLOAT_FORMAT, usage=usage)
                resolve = None
            else:
                color = self.device.create_texture(
                    size=size, format=MSAA_FORMAT, sample_count=msaa,
                    usage=wgpu.TextureUsage.RENDER_ATTACHMENT)
                resolve = self.device.create_texture(size=size, format=MSAA_FORMAT, usage=usage)
            depth = self.device.create_texture(size=size, format=DEPTH_FORMAT, sample_count=msaa,
                                               usage=wgpu.TextureUsage.RENDER_ATTACHMENT)
            self._targets[key] = _Targets(color, resolve, depth)
        return self._targets[key]

    def _upload_actors(self, records: np.ndarray, stats: FrameStats) -> None:
        data = records.tobytes() or bytes(ACTOR_DTYPE.itemsize)
        if self._actor_buffer is None or self._actor_buffer.size < len(data):
            size = max(len(data), 2 * (self._actor_buffer.size if self._actor_buffer else 0))
            self._actor_buffer = self.device.create_buffer(
                size=size, usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_DST)
            self._actor_group = self.device.create_bind_group(
                layout=self._actors_layout,
                entries=[{"binding": 0, "resource": {"buffer": self._actor_buffer}}])
            self._actor_bytes = b""
        if data != self._actor_bytes:
            self.device.queue.write_buffer(self._actor_buffer, 0, data)
            stats.actor_bytes += len(data)
            self._actor_bytes = data

    # --- the frame ---

    def render(self, scene: Scene, actors: list[RenderActor], width: int, height: int,
               msaa: int = 1) -> RenderedFrame:
        return self.execute(self.prepare(scene, actors, width, height, msaa))

    def prepare(self, scene: Scene, actors: list[RenderActor], width: int, height: int,
                msaa: int = 1) -> FramePlan:
        """The update and lights phases: cull and sort the actors, upload what changed,
        and plan the draws."""
        start = time.perf_counter()
        stats = FrameStats()
        camera = scene.camera
        view = look_at(*(np.asarray(v, dtype=np.float64)
                         for v in (camera.position, camera.target, camera.up)))
        projection = projection_matrix(camera, width / height)
        shown = [a for a in actors if a.visible]
        stats.actors_hidden = len(actors) - len(shown)
        drawn, models = self._cull(shown, view, projection, stats)
        shader_keys = {id(a.material): self.pipeline_for(a.material, msaa, stats)[0]
                       for a in drawn}
        sort_keys = [(shader_keys[id(a.material)], id(a.material), a.mesh_key) for a in drawn]
        order = sorted(range(len(drawn)), key=sort_keys.__getitem__)
        drawn = [drawn[i] for i in order]
        models = models[order] if len(order) else models
        self._upload_actors(actor_records(view, models), stats)
        frame = camera_record(camera, view, projection).tobytes() + \
            lights_record(scene, view).tobytes()
        stats.lights_sent = len(lights_sent(scene))
        if frame != self._frame_bytes:
            self.device.queue.write_buffer(self._camera_buffer, 0, frame[:CAMERA_DTYPE.itemsize])
            self.device.queue.write_buffer(self._lights_buffer, 0, frame[CAMERA_DTYPE.itemsize:])
            stats.frame_bytes += len(frame)
            self._frame_bytes = frame
        plan = FramePlan(self._target(width, height, msaa), scene.background, width, height,
                         msaa, self._plan_draws(drawn, msaa, stats), stats)
        plan.times.update = time.perf_counter() - start
        return plan

    def execute(self, plan: FramePlan) -> RenderedFrame:
        """The begin, actors and end phases: encode the planned draws, submit, read back."""
        start = time.perf_counter()
        targets = plan.targets
        encoder = self.device.create_command_encoder()
        pass_ = encoder.begin_render_pass(
            color_attachments=[{
                "view": targets.color.create_view(),
                "resolve_target": targets.resolve.create_view() if targets.resolve else None,
                "clear_value": plan.background, "load_op": "clear",
                "store_op": "store" if plan.msaa == 1 else "discard",
            }],
            depth_stencil_attachment={
                "view": targets.depth.create_view(), "depth_clear_value": 0.0,
                "depth_load_op": "clear", "depth_store_op": "discard",
            },
        )
        pass_.set_bind_group(0, self._frame_group)
        pass_.set_bind_group(2, self._actor_group)
        encode_draws(pass_, plan.draws)
        pass_.end()
        commands = encoder.finish()
        encoded = time.perf_counter()
        self.device.queue.submit([commands])
        submitted = time.perf_counter()
        image = self._read(targets.resolve or targets.color, plan.width, plan.height, plan.msaa)
        times = plan.times
        times.encode, times.submit = encoded - start, submitted - encoded
        times.gpu_readback = time.perf_counter() - submitted
        return RenderedFrame(image, plan.stats, times)

    def _cull(self, actors: list[RenderActor], view: np.ndarray, projection: np.ndarray,
              stats: FrameStats) -> tuple[list[RenderActor], np.ndarray]:
        if not actors:
            return [], np.zeros((0, 4, 4))
        models = model_matrices(
            np.array([a.position for a in actors], dtype=np.float64),
            np.array([a.rotation for a in actors], dtype=np.float64),
            np.array([a.scale for a in actors], dtype=np.float64))
        centers = np.array([a.mesh.center for a in actors], dtype=np.float64)
        radii = np.array([a.mesh.radius for a in actors]) * np.abs(
            np.array([a.scale for a in actors])).max(axis=1)
        world = np.einsum("nij,nj->ni", models[:, :3, :3], centers) + models[:, :3, 3]
        eye = world @ view[:3, :3].T + view[:3, 3]
        planes = frustum_planes(projection)
        distances = eye @ planes[:, :3].T + planes[:, 3]
        inside = (distances >= -radii[:, None]).all(axis=1)
        stats.actors_culled = int((~inside).sum())
        return [a for a, keep in zip(actors, inside, strict=True) if keep], models[inside]

    def _plan_draws(self, drawn: list[RenderActor], msaa: int,
                    stats: FrameStats) -> list[DrawCommand]:
        """One draw per run of actors sharing material and mesh (instanced), with the
        pipeline, bind group and buffers named only where they change."""
        draws: list[DrawCommand] = []
        current_pipeline = current_material = current_mesh = None
        start = 0
        while start < len(drawn):
            actor = drawn[start]
            end = start + 1
            while end < len(drawn) and drawn[end].material is actor.material \
                    and drawn[end].mesh_key == actor.mesh_key:
                end += 1
            _, pipeline = self.pipeline_for(actor.material, msaa, stats)
            mesh = self.mesh_buffers(actor)
            command = DrawCommand(mesh.index_count, end - start, start)
            if pipeline is not current_pipeline:
                command.pipeline = current_pipeline = pipeline
                stats.pipeline_switches += 1
            if actor.material is not current_material:
                command.bind_group = self.material_binding(actor.material, stats).bind_group
                current_material = actor.material
                stats.bind_group_switches += 1
            if mesh is not current_mesh:
                command.mesh = current_mesh = mesh
            draws.append(command)
            stats.instanced_groups += int(end - start > 1)
            start = end
        stats.draws = len(draws)
        stats.actors_drawn = len(drawn)
        return draws

    def _read(self, texture: wgpu.GPUTexture, width: int, height: int, msaa: int) -> np.ndarray:
        pixel_bytes = 16 if msaa == 1 else 8
        data = self.device.queue.read_texture(
            {"texture": texture}, {"bytes_per_row": width * pixel_bytes}, (width, height, 1))
        dtype = np.float32 if msaa == 1 else np.float16
        return np.frombuffer(data, dtype).reshape(height, width, 4).astype(np.float32)
