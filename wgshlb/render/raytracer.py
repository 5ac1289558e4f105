"""The ray tracer (`wgshlb render --raytrace`): the same materials, shaded by the same
`MainShader()`, with shadows and reflections, in wgpu compute shaders (GLSL through naga;
wgpu-py has no ray-tracing API and lavapipe no ray queries).

A frame: the CPU makes the camera's rays (one a pixel, or four at MSAA 4's sample
positions) and the scene's two-level BVH in view space: one bottom level per mesh
(scene/bvh.py, cached), one top level over the actors' boxes, rebuilt each frame. The
trace kernel (shaders/trace_rays.glsl) finds each ray's nearest hit; then each material
in view gets one dispatch of its shader's shading kernel (the trace target's GLSL,
shaders/trace_shade.glsl), which shades that material's hits, its lightVector casting a
shadow ray per light. For a material whose scene entry sets `trace = { reflectivity = R }`
the CPU makes the reflected rays of its hits and the same passes shade them: a bounce,
repeated `bounces` times (no recursion in GLSL). Samples are averaged into pixels.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import wgpu

from wgshlb.diagnostics import DiagnosticError
from wgshlb.glsl import bindings
from wgshlb.glsl.assemble import assemble_fragment
from wgshlb.glsl.compile import IsolatedCompiler
from wgshlb.glsl.targets import TRACE
from wgshlb.glsl.templates import TRACE_RAYS_TEMPLATE
from wgshlb.gpu.device import request_device
from wgshlb.material import Material
from wgshlb.render.frame_data import (
    camera_record,
    lights_record,
    lights_sent,
    look_at,
    model_matrices,
    normal_matrices,
    projection_matrix,
)
from wgshlb.render.renderer import RenderedFrame
from wgshlb.render.resources import UNIFORM_USAGE, MaterialCache
from wgshlb.render.stats import FrameStats, FrameTimes
from wgshlb.render.textures import TextureCache, material_layout_entries
from wgshlb.scene.build import RenderActor
from wgshlb.scene.bvh import Bvh, build_bvh, mesh_bvh
from wgshlb.scene.meshes import MeshData
from wgshlb.scene.model import Scene

_COMPUTE = wgpu.ShaderStage.COMPUTE
_STORAGE = wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_DST | wgpu.BufferUsage.COPY_SRC
# MSAA 4's standard sample positions (Direct3D's, which Vulkan implementations use), in
# pixels from the pixel's centre, y down: four rays a pixel land where MSAA samples.
SAMPLE_OFFSETS = {1: np.zeros((1, 2)),
                  4: np.array([(-2, -6), (6, -2), (-6, 2), (2, 6)], np.float64) / 16}
INSTANCE_DTYPE = np.dtype([("viewToObject", "<f4", (4, 4)), ("modelView", "<f4", (4, 4)),
                           ("normalMatrix", "<f4", (4, 4)), ("info", "<u4", 4)])
REFLECTION_STEP = 1e-4  # a reflected ray starts this far off the surface, relative


class RayTracerError(ValueError):
    """A scene the tracer cannot draw as asked (the message says why)."""


@dataclass
class _SceneBuffers:
    """The meshes' bottom levels, concatenated: nodes, triangles and vertices."""

    nodes: np.ndarray  # (N, 8) float32, w columns holding uint bits
    triangles: np.ndarray  # (T, 4) uint32
    vertices: np.ndarray  # (2V, 4) float32
    roots: dict[str, int]  # mesh key -> its root node
    lower: dict[str, np.ndarray]  # mesh key -> its root box
    upper: dict[str, np.ndarray]


def _nodes(bvh: Bvh, node_offset: int, primitive_offset: int) -> np.ndarray:
    """A BVH's nodes as the shaders read them, its indices moved by the offsets of where
    its nodes and primitives go in the shared arrays."""
    packed = np.zeros((len(bvh.count), 8), np.float32)
    packed[:, 0:3], packed[:, 4:7] = bvh.lower, bvh.upper
    leaf = bvh.count > 0
    first = np.where(leaf, bvh.first + primitive_offset, bvh.first + node_offset)
    words = packed.view(np.uint32)
    words[:, 3], words[:, 7] = first.astype(np.uint32), bvh.count
    return packed


def _mesh_buffers(meshes: Mapping[str, MeshData]) -> _SceneBuffers:
    nodes, triangles, vertices = [], [], []
    roots, lower, upper = {}, {}, {}
    node_count = triangle_count = vertex_count = 0
    for key, mesh in meshes.items():
        bvh = mesh_bvh(mesh)
        nodes.append(_nodes(bvh, node_count, triangle_count))
        corners = mesh.indices.reshape(-1, 3)[bvh.order].astype(np.uint32) + vertex_count
        triangles.append(np.concatenate([corners, np.zeros((len(corners), 1), np.uint32)], 1))
        packed = np.zeros((mesh.vertex_count, 2, 4), np.float32)
        packed[:, 0, :3], packed[:, 0, 3] = mesh.positions, mesh.texcoords[:, 0]
        packed[:, 1, :3], packed[:, 1, 3] = mesh.normals, mesh.texcoords[:, 1]
        vertices.append(packed.reshape(-1, 4))
        roots[key], lower[key], upper[key] = node_count, bvh.lower[0], bvh.upper[0]
        node_count += len(bvh.count)
        triangle_count += len(corners)
        vertex_count += mesh.vertex_count
    return _SceneBuffers(np.concatenate(nodes), np.concatenate(triangles),
                         np.concatenate(vertices), roots, lower, upper)


def pixel_steps(projection: np.ndarray, width: int, height: int) -> tuple[float, float]:
    """One pixel across and down (y grows downwards) in view space: of a camera ray's
    direction in perspective (at z = -1), of its origin in a parallel projection."""
    return 2 / (width * projection[0, 0]), -2 / (height * projection[1, 1])


def camera_rays(scene: Scene, projection: np.ndarray, width: int, height: int,
                samples: int) -> np.ndarray:
    """(H * W * samples, 12) float32 view-space rays, row 0 the top, each pixel's samples
    together: origin and near, direction and far, cone width and spread, and 1 + the
    pixel's column in its 2x2 quad and its row there (a rasterizer's derivatives are
    differences across a quad: the shading kernel finds them from the quad's rays, see
    `pixel_steps`). The near and far planes bound t as the rasterizer clips (a
    direction's z is -1)."""
    camera = scene.camera
    offsets = SAMPLE_OFFSETS[samples]
    ys, xs = np.mgrid[0:height, 0:width]
    x = (xs[..., None] + 0.5 + offsets[:, 0]) / width * 2 - 1
    y = 1 - (ys[..., None] + 0.5 + offsets[:, 1]) / height * 2
    sx, sy = x / projection[0, 0], y / projection[1, 1]
    rays = np.zeros((height, width, samples, 12), np.float32)
    rays[..., 3], rays[..., 6], rays[..., 7] = camera.near, -1.0, camera.far
    rays[..., 10], rays[..., 11] = 1.0 + (xs % 2)[..., None], (ys % 2)[..., None]
    if camera.projection == "perspective":
        rays[..., 4], rays[..., 5] = sx, sy
        # The cone's spread per unit of t: a pixel's angle at the ray's direction, which
        # shrinks as cos^2 off the axis (cos = 1 / |direction|), per unit of distance
        # (|direction| per unit of t). A surface facing the camera gets the footprint a
        # rasterizer's derivatives give it: its depth times the pixel's angle.
        length = np.sqrt(sx * sx + sy * sy + 1.0)
        rays[..., 9] = 2 / (projection[1, 1] * height) / length
    else:
        rays[..., 0], rays[..., 1] = sx, sy
        rays[..., 8] = 2 / (projection[1, 1] * height)  # one pixel's width, constant
    return rays.reshape(-1, 12)


@dataclass(eq=False)
class _Frame:
    """One frame's scene on the GPU: the meshes, the instances, the materials by slot."""

    meshes: _SceneBuffers
    instances: np.ndarray  # INSTANCE_DTYPE records, in top-level leaf order
    materials: list[Material]
    buffers: list  # nodes, triangles, vertices, instances (the trace group's first four)
    root: int  # the top level's root node
    groups: list  # each slot's Dispatch bind group
    node_count: int
    build_seconds: float
    pixel: tuple[float, float] = (0.0, 0.0)  # pixel_steps of the camera rays


@dataclass
class TraceStats:
    rays: int = 0
    bounce_rays: int = 0
    instances: int = 0
    triangles: int = 0
    bvh_nodes: int = 0
    times: dict[str, float] = field(default_factory=dict)


class RayTracer:
    """Traces scenes; `render` has the Renderer's signature and outputs."""

    def __init__(self, device: wgpu.GPUDevice | None = None, shadows: bool = True,
                 bounces: int = 1, isolate: bool = True,
                 compiler: IsolatedCompiler | None = None) -> None:
        if bounces < 0:
            raise RayTracerError(f"bounces must be at least 0, got {bounces}")
        self.device = device or request_device()
        self.shadows, self.bounces = shadows, bounces
        self._compiler = compiler
        self._own_compiler = compiler is None and isolate
        self._isolate = isolate
        self._frame_layout = self.device.create_bind_group_layout(entries=[
            {"binding": b, "visibility": _COMPUTE, "buffer": {"type": "uniform"}}
            for b in (bindings.CAMERA_BINDING, bindings.LIGHTS_BINDING)])
        self._trace_layout = self.device.create_bind_group_layout(entries=[
            *({"binding": r.binding, "visibility": _COMPUTE,
               "buffer": {"type": "storage" if r.block in bindings.TRACE_WRITTEN
                          else "read-only-storage"}}
              for r in bindings.TRACE_RESOURCES if r.kind == "storage"),
            {"binding": bindings.resource("Trace").binding, "visibility": _COMPUTE,
             "buffer": {"type": "uniform"}}])
        self._dispatch_layout = self.device.create_bind_group_layout(entries=[
            {"binding": bindings.resource("Dispatch").binding, "visibility": _COMPUTE,
             "buffer": {"type": "uniform"}}])
        self._empty_layout = self.device.create_bind_group_layout(entries=[])
        self._material_layouts: dict[int, wgpu.GPUBindGroupLayout] = {}
        self._textures = TextureCache(self.device)
        self._materials = MaterialCache(self.device, self._material_layout, self._textures)
        self._kernels: dict[str, wgpu.GPUComputePipeline] = {}  # by GLSL
        self._camera = self.device.create_buffer(size=256, usage=UNIFORM_USAGE)
        self._lights = self.device.create_buffer(size=1024, usage=UNIFORM_USAGE)
        self._frame_group = self.device.create_bind_group(layout=self._frame_layout, entries=[
            {"binding": bindings.CAMERA_BINDING, "resource": {"buffer": self._camera}},
            {"binding": bindings.LIGHTS_BINDING, "resource": {"buffer": self._lights}}])
        self._empty_group = self.device.create_bind_group(layout=self._empty_layout, entries=[])
        self._rays_kernel = self._pipeline(
            TRACE.expand(TRACE_RAYS_TEMPLATE),
            [self._frame_layout, self._empty_layout, self._trace_layout])
        self._meshes: tuple[tuple[str, ...], _SceneBuffers] | None = None
        self.last_stats = TraceStats()
        self.last_frame: _Frame | None = None

    def close(self) -> None:
        if self._compiler is not None and self._own_compiler:
            self._compiler.close()
            self._compiler = None
        self._materials.clear()
        self._textures.clear()
        self._kernels.clear()

    def __enter__(self) -> RayTracer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _material_layout(self, textures: int) -> wgpu.GPUBindGroupLayout:
        layout = self._material_layouts.get(textures)
        if layout is None:
            entries = material_layout_entries(textures)
            for entry in entries:
                entry["visibility"] = _COMPUTE
            layout = self._material_layouts[textures] = \
                self.device.create_bind_group_layout(entries=entries)
        return layout

    def _pipeline(self, glsl: str, layouts: list) -> wgpu.GPUComputePipeline:
        module = self.device.create_shader_module(code=glsl, label="trace_comp")
        layout = self.device.create_pipeline_layout(bind_group_layouts=layouts)
        return self.device.create_compute_pipeline(layout=layout, compute={
            "module": module, "entry_point": "main"})

    def _shading_kernel(self, material: Material) -> wgpu.GPUComputePipeline:
        """The material's shader's kernel, compiled in the worker first (user code: naga
        may abort on it) unless the tracer was made not to isolate."""
        assembled = assemble_fragment(material.shader, TRACE)
        kernel = self._kernels.get(assembled.glsl)
        if kernel is None:
            if self._isolate:
                if self._compiler is None:
                    self._compiler = IsolatedCompiler()
                problems = self._compiler.compile(assembled)
                if problems:
                    raise DiagnosticError(problems)
            kernel = self._kernels[assembled.glsl] = self._pipeline(assembled.glsl, [
                self._frame_layout, self._material_layout(len(material.shader.textures)),
                self._trace_layout, self._dispatch_layout])
        return kernel

    def _scene_meshes(self, drawn: list[RenderActor]) -> _SceneBuffers:
        meshes = {a.mesh_key: a.mesh for a in drawn}
        keys = tuple(meshes)
        if self._meshes is None or self._meshes[0] != keys:
            self._meshes = keys, _mesh_buffers(meshes)
        return self._meshes[1]

    def _storage(self, data: np.ndarray) -> wgpu.GPUBuffer:
        raw = np.ascontiguousarray(data).tobytes() or bytes(16)
        return self.device.create_buffer_with_data(data=raw, usage=_STORAGE)

    def render(self, scene: Scene, actors: list[RenderActor], width: int, height: int,
               msaa: int = 1, reflectivity: Mapping[int, float] | None = None) -> RenderedFrame:
        """`reflectivity`: id(Material) -> R in 0..1, for the materials that reflect."""
        if msaa not in SAMPLE_OFFSETS:
            raise RayTracerError(f"msaa must be 1 or 4, got {msaa}")
        start = time.perf_counter()
        stats = FrameStats()
        trace = TraceStats()
        reflectivity = reflectivity or {}
        camera = scene.camera
        view = look_at(*(np.asarray(v, dtype=np.float64)
                         for v in (camera.position, camera.target, camera.up)))
        projection = projection_matrix(camera, width / height)
        drawn = [a for a in actors if a.visible]
        stats.actors_hidden = len(actors) - len(drawn)
        rays = camera_rays(scene, projection, width, height, msaa)
        background = np.asarray(scene.background, np.float32)
        colors = np.broadcast_to(background, (len(rays), 4)).copy()
        self.device.queue.write_buffer(self._camera, 0,
                                       camera_record(camera, view, projection).tobytes())
        self.device.queue.write_buffer(self._lights, 0, lights_record(scene, view).tobytes())
        if drawn:
            colors = self._trace_frame(scene, drawn, view, rays, colors, reflectivity,
                                       pixel_steps(projection, width, height), stats, trace)
        image = colors.reshape(height, width, msaa, 4).mean(axis=2, dtype=np.float64)
        stats.actors_drawn = len(drawn)
        stats.lights_sent = len(lights_sent(scene))
        trace.times["total"] = time.perf_counter() - start
        self.last_stats = trace
        return RenderedFrame(image.astype(np.float32), stats,
                             FrameTimes(update=trace.times.get("build", 0.0),
                                        gpu_readback=trace.times.get("gpu", 0.0)))

    def _instances(self, drawn: list[RenderActor], view: np.ndarray,
                   meshes: _SceneBuffers) -> tuple[np.ndarray, np.ndarray, list[Material]]:
        """The instance records (in top-level leaf order), the top level's nodes and the
        materials by slot."""
        models = model_matrices(np.array([a.position for a in drawn], np.float64),
                                np.array([a.rotation for a in drawn], np.float64),
                                np.array([a.scale for a in drawn], np.float64))
        model_view = view @ models
        usable = np.abs(np.linalg.det(model_view[:, :3, :3])) > 1e-30  # flat: no area
        slots: dict[int, int] = {}
        materials: list[Material] = []
        for actor in drawn:
            if id(actor.material) not in slots:
                slots[id(actor.material)] = len(materials)
                materials.append(actor.material)
        keep = np.flatnonzero(usable)
        # Each actor's view-space box: its mesh's root box, its 8 corners carried over.
        lows = np.array([meshes.lower[drawn[i].mesh_key] for i in keep], np.float64)
        highs = np.array([meshes.upper[drawn[i].mesh_key] for i in keep], np.float64)
        corners = np.stack([np.where(np.array(bits, bool), highs, lows)
                            for bits in np.ndindex(2, 2, 2)], axis=1)  # (K, 8, 3)
        carried = np.einsum("kij,kcj->kci", model_view[keep, :3, :3], corners) \
            + model_view[keep, None, :3, 3]
        top = build_bvh(carried.min(axis=1).astype(np.float32),
                        carried.max(axis=1).astype(np.float32))
        order = keep[top.order]
        records = np.zeros(len(order), INSTANCE_DTYPE)
        chosen = model_view[order]
        records["modelView"] = np.transpose(chosen, (0, 2, 1))
        records["viewToObject"] = np.transpose(np.linalg.inv(chosen), (0, 2, 1))
        normal = np.zeros_like(chosen)
        normal[:, :3, :3] = normal_matrices(chosen[:, :3, :3])
        normal[:, 3, 3] = 1.0
        records["normalMatrix"] = np.transpose(normal, (0, 2, 1))
        records["info"][:, 0] = [meshes.roots[drawn[i].mesh_key] for i in order]
        records["info"][:, 1] = [slots[id(drawn[i].material)] for i in order]
        return records, _nodes(top, len(meshes.nodes), 0), materials

    def _prepare(self, drawn: list[RenderActor], view: np.ndarray) -> _Frame:
        built = time.perf_counter()
        meshes = self._scene_meshes(drawn)
        instances, top_nodes, materials = self._instances(drawn, view, meshes)
        nodes = np.concatenate([meshes.nodes, top_nodes])
        buffers = [self._storage(a) for a in (nodes, meshes.triangles, meshes.vertices,
                                             instances)]
        groups = [self.device.create_bind_group(layout=self._dispatch_layout, entries=[{
            "binding": 0, "resource": {"buffer": self.device.create_buffer_with_data(
                data=np.array([slot, 0, 0, 0], np.uint32).tobytes(), usage=UNIFORM_USAGE)}}])
            for slot in range(len(materials))]
        return _Frame(meshes, instances, materials, buffers, len(meshes.nodes), groups,
                      len(nodes), time.perf_counter() - built)

    def trace_rays(self, scene: Scene, actors: list[RenderActor],
                   rays: np.ndarray) -> np.ndarray:
        """The nearest hit of each view-space ray ((N, 12) as camera_rays makes them):
        (N, 6) float64 columns t, u, v, instance, triangle (the index into the scene's
        triangle array), hit (1 or 0). No shading: what tests and benchmarks measure."""
        camera = scene.camera
        view = look_at(*(np.asarray(v, dtype=np.float64)
                         for v in (camera.position, camera.target, camera.up)))
        frame = self._prepare([a for a in actors if a.visible], view)
        self.last_frame = frame
        hits, _ = self._pass(np.ascontiguousarray(rays, np.float32),
                             np.zeros((len(rays), 4)), frame, [], FrameStats())
        return hits[:, [0, 1, 2, 4, 5, 6]].astype(np.float64)

    def _trace_frame(self, scene: Scene, drawn: list[RenderActor], view: np.ndarray,
                     rays: np.ndarray, colors: np.ndarray, reflectivity: Mapping[int, float],
                     pixel: tuple[float, float], stats: FrameStats,
                     trace: TraceStats) -> np.ndarray:
        frame = self._prepare(drawn, view)
        frame.pixel = pixel
        instances, materials = frame.instances, frame.materials
        trace.instances, trace.triangles = len(instances), len(frame.meshes.triangles)
        trace.bvh_nodes = frame.node_count
        trace.times["build"] = frame.build_seconds
        weights = np.ones(len(rays), np.float64)
        result = np.zeros((len(rays), 4), np.float64)
        pending, active = rays, np.arange(len(rays))
        slot_reflect = np.array([reflectivity.get(id(m), 0.0) for m in materials])
        gpu = 0.0
        for bounce in range(self.bounces + 1):
            began = time.perf_counter()
            hits, shaded = self._pass(pending, colors[active], frame, materials, stats)
            gpu += time.perf_counter() - began
            trace.rays += len(pending)
            hit = hits[:, 6] == 1
            slots = instances["info"][np.where(hit, hits[:, 4], 0).astype(np.intp), 1]
            mirror = np.where(hit, slot_reflect[slots], 0.0)
            if bounce == self.bounces or not (mirror > 0).any():
                result[active] += weights[active, None] * shaded
                break
            result[active] += (weights[active] * (1 - mirror))[:, None] * shaded
            again = np.flatnonzero(mirror > 0)
            weights[active[again]] *= mirror[again]
            pending = self._reflected(pending[again], hits[again], instances, frame.meshes)
            active = active[again]
            trace.bounce_rays += len(pending)
        trace.times["gpu"] = gpu
        return result.astype(np.float32)

    def _pass(self, rays: np.ndarray, background: np.ndarray, frame: _Frame,
              materials: list[Material], stats: FrameStats) -> tuple[np.ndarray, np.ndarray]:
        """Trace `rays`, shade their hits with each material's kernel; (hits, colors)
        read back, a miss keeping its `background` color."""
        count = len(rays)
        rays_buffer = self._storage(rays)
        hits_buffer = self.device.create_buffer(size=max(32 * count, 32), usage=_STORAGE)
        colors_buffer = self._storage(np.ascontiguousarray(background, np.float32))
        params = self.device.create_buffer_with_data(
            data=np.array([count, frame.root, int(self.shadows), 0], np.uint32).tobytes()
        + np.array([*frame.pixel, 0.0, 0.0], np.float32).tobytes(),
            usage=UNIFORM_USAGE)
        group = self.device.create_bind_group(layout=self._trace_layout, entries=[
            *({"binding": index, "resource": {"buffer": buffer}} for index, buffer in
              enumerate([*frame.buffers, rays_buffer, hits_buffer, colors_buffer])),
            {"binding": bindings.resource("Trace").binding, "resource": {"buffer": params}}])
        workgroups = -(-count // bindings.TRACE_WORKGROUP)
        if workgroups > 65535:
            raise RayTracerError(f"{count} rays are more than one dispatch takes: use a "
                                 f"smaller --size")
        encoder = self.device.create_command_encoder()
        compute = encoder.begin_compute_pass()
        compute.set_pipeline(self._rays_kernel)
        compute.set_bind_group(0, self._frame_group)
        compute.set_bind_group(1, self._empty_group)
        compute.set_bind_group(2, group)
        compute.dispatch_workgroups(workgroups)
        for slot, material in enumerate(materials):
            compute.set_pipeline(self._shading_kernel(material))
            compute.set_bind_group(0, self._frame_group)
            compute.set_bind_group(1, self._materials.binding(material, stats).bind_group)
            compute.set_bind_group(2, group)
            compute.set_bind_group(3, frame.groups[slot])
            compute.dispatch_workgroups(workgroups)
        compute.end()
        self.device.queue.submit([encoder.finish()])
        hits = np.frombuffer(self.device.queue.read_buffer(hits_buffer), np.float32)
        hits = hits[:count * 8].reshape(count, 8).copy()
        hits[:, 4:8] = hits[:, 4:8].view(np.uint32).astype(np.float32)
        shaded = np.frombuffer(self.device.queue.read_buffer(colors_buffer), np.float32)
        return hits, shaded[:count * 4].reshape(count, 4).astype(np.float64)

    @staticmethod
    def _reflected(rays: np.ndarray, hits: np.ndarray, instances: np.ndarray,
                   meshes: _SceneBuffers) -> np.ndarray:
        """The mirror rays of hits: from the hit point off the surface, the direction
        reflected about the interpolated normal turned to face the ray."""
        t, u, v = hits[:, 0], hits[:, 1], hits[:, 2]
        records = instances[hits[:, 4].astype(np.intp)]
        corners = meshes.triangles[hits[:, 5].astype(np.intp), :3].astype(np.intp)
        vertex = meshes.vertices.reshape(-1, 2, 4)
        weights = np.stack([1 - u - v, u, v], axis=1)[..., None]
        normal = (vertex[corners, 1, :3] * weights).sum(axis=1)
        normal_matrix = np.transpose(records["normalMatrix"], (0, 2, 1))[:, :3, :3]
        normal = np.einsum("nij,nj->ni", normal_matrix.astype(np.float64), normal)
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-30)
        direction = rays[:, 4:7].astype(np.float64)
        point = rays[:, 0:3] + t[:, None] * direction
        facing = np.where((normal * direction).sum(axis=1, keepdims=True) > 0, -normal, normal)
        reflected = direction - 2 * (direction * facing).sum(axis=1, keepdims=True) * facing
        step = REFLECTION_STEP * np.maximum(1.0, np.linalg.norm(point, axis=1, keepdims=True))
        out = np.zeros((len(rays), 12), np.float32)
        out[:, 0:3] = point + step * facing
        out[:, 3], out[:, 7] = 0.0, 3.4e38
        out[:, 4:7] = reflected
        width = rays[:, 8] + rays[:, 9] * t
        out[:, 8] = width
        out[:, 9] = rays[:, 9] / np.linalg.norm(direction, axis=1) * np.linalg.norm(
            reflected, axis=1)
        return out
