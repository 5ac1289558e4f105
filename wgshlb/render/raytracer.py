"""The ray tracer (`wgshlb render --raytrace`): the same materials, shaded by the same
`MainShader()`, with shadows and reflections, in wgpu compute shaders (GLSL through naga).
A frame: a two-level BVH in view space (scene/bvh.py), a trace kernel finding each ray's
nearest hit, one dispatch of each material's shading kernel over its own hits, and
`bounces` passes of mirror rays. It shares with the other backends the actor table
(render/actor_table.py), the frame blocks (frame_data.py) and the program cache policy
(programs.py); it culls nothing (README, "Ray tracing")."""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import wgpu

from wgshlb.diagnostics import Diagnostic, DiagnosticError
from wgshlb.glsl import bindings
from wgshlb.glsl.assemble import assemble_fragment
from wgshlb.glsl.targets import TRACE
from wgshlb.glsl.templates import TRACE_RAYS_TEMPLATE
from wgshlb.gpu.device import request_device
from wgshlb.material import Material
from wgshlb.render.actor_table import ActorTable, current_table
from wgshlb.render.frame_data import (
    actor_records,
    camera_record,
    lights_record,
    lights_sent,
    normal_matrices,
    projection_matrix,
    view_matrix,
)
from wgshlb.render.lod import level_mesh_ids
from wgshlb.render.programs import FAILED, Compiler, Programs
from wgshlb.render.renderer import RenderedFrame, adapter_size_problem
from wgshlb.render.resources import UNIFORM_USAGE, MaterialCache
from wgshlb.render.stats import FrameStats, FrameTimes
from wgshlb.render.textures import MaterialLayouts, TextureCache
from wgshlb.scene.build import RenderActor
from wgshlb.scene.bvh import Bvh, build_bvh, levels, mesh_bvh
from wgshlb.scene.meshes import MeshData
from wgshlb.scene.model import Camera, Scene

_COMPUTE = wgpu.ShaderStage.COMPUTE
_STORAGE = wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_DST | wgpu.BufferUsage.COPY_SRC
# MSAA 4's standard sample positions (Direct3D's, which Vulkan implementations use), in
# pixels from the pixel's centre, y down: four rays a pixel land where MSAA samples.
SAMPLE_OFFSETS = {1: np.zeros((1, 2)),
                  4: np.array([(-2, -6), (6, -2), (-6, 2), (2, 6)], np.float64) / 16}
INSTANCE_DTYPE = np.dtype([("viewToObject", "<f4", (4, 4)), ("modelView", "<f4", (4, 4)),
                           ("normalMatrix", "<f4", (4, 4)), ("info", "<u4", 4)])
REFLECTION_STEP = 1e-4  # a reflected ray starts this far off the surface, relative
# An actor whose transform squeezes some direction below this fraction of its largest
# scale (a zero scale above all), or below FLAT_SCALE itself (its inverse's entries, and
# their products in the traversal, would overflow float32), has no view-to-object map for
# the traversal to carry rays by: its mesh is traced baked into world space instead
# (`_flattened`).
FLAT_SQUEEZE = 2.0**-20
FLAT_SCALE = 2.0**-60


# One dispatch's rays: 65,535 workgroups (WebGPU's largest dispatch dimension) of one ray
# per invocation.
MAX_RAYS = 65535 * bindings.TRACE_WORKGROUP


class RayTracerError(ValueError):
    """A scene the tracer cannot draw as asked (the message says why)."""


@dataclass
class _SceneBuffers:
    """The meshes' bottom levels, concatenated: nodes, triangles and vertices."""

    nodes: np.ndarray  # (N, 8) float32, w columns holding uint bits
    triangles: np.ndarray  # (T, 3) uint32: each triangle's corners, indices into vertices
    packed: np.ndarray  # (T, 12) float32: the corners' positions, their indices in w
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


def _traversable(bvh: Bvh, what: str) -> Bvh:
    """`bvh`, if the kernels' traversal stack holds its depth."""
    depth = levels(bvh)
    if depth > bindings.TRACE_STACK:
        raise RayTracerError(f"the BVH of {what} is {depth} levels deep; the ray tracer's "
                             f"traversal stack holds {bindings.TRACE_STACK}")
    return bvh


def _mesh_buffers(meshes: Mapping[str, MeshData]) -> _SceneBuffers:
    nodes, triangles, vertices = [], [], []
    roots, lower, upper = {}, {}, {}
    node_count = triangle_count = vertex_count = 0
    for key, mesh in meshes.items():
        bvh = _traversable(mesh_bvh(mesh), f"mesh {key}")
        nodes.append(_nodes(bvh, node_count, triangle_count))
        triangles.append(mesh.indices.reshape(-1, 3)[bvh.order].astype(np.uint32)
                         + vertex_count)
        packed = np.zeros((mesh.vertex_count, 2, 4), np.float32)
        packed[:, 0, :3], packed[:, 0, 3] = mesh.positions, mesh.texcoords[:, 0]
        packed[:, 1, :3], packed[:, 1, 3] = mesh.normals, mesh.texcoords[:, 1]
        vertices.append(packed.reshape(-1, 4))
        roots[key], lower[key], upper[key] = node_count, bvh.lower[0], bvh.upper[0]
        node_count += len(bvh.count)
        triangle_count += len(triangles[-1])
        vertex_count += mesh.vertex_count
    corners, points = np.concatenate(triangles), np.concatenate(vertices).reshape(-1, 2, 4)
    packed = np.zeros((len(corners), 3, 4), np.float32)
    packed[..., :3] = points[corners, 0, :3]
    packed.view(np.uint32)[..., 3] = corners
    return _SceneBuffers(np.concatenate(nodes), corners, packed.reshape(-1, 12),
                         np.concatenate(vertices), roots, lower, upper)


def _flattened(mesh: MeshData, model: np.ndarray) -> MeshData:
    """`mesh` moved into world space by `model`, which cannot be inverted: a zero scale
    leaves a flat surface the rasterizer draws. Its normals are mapped by the normal matrix
    the rasterizer maps them by (frame_data.normal_matrices), not made unit again: gNormal
    interpolates them as the rasterizer's does."""
    positions = mesh.positions.astype(np.float64) @ model[:3, :3].T + model[:3, 3]
    normals = mesh.normals.astype(np.float64) @ normal_matrices(model[:3, :3])[0].T
    center = model[:3, :3] @ mesh.center + model[:3, 3]
    radius = float(np.linalg.norm(positions - center, axis=1).max(initial=0.0))
    return MeshData(positions, normals, mesh.texcoords, mesh.indices, center, radius)


def _outward(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """float64 boxes as float32 ones that hold them: rounded outwards, so that a ray at
    a box's face, or through a flat (zero-extent) box, is not lost to rounding."""
    low, high = lower.astype(np.float32), upper.astype(np.float32)
    low = np.where(low > lower, np.nextafter(low, np.float32(-np.inf)), low)
    high = np.where(high < upper, np.nextafter(high, np.float32(np.inf)), high)
    return low, high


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


def _reflected(rays: np.ndarray, hits: np.ndarray, instances: np.ndarray,
               meshes: _SceneBuffers) -> np.ndarray:
    """The mirror rays of hits: from the hit point off the surface, the direction
    reflected about the interpolated normal turned to face the ray."""
    t, u, v = hits[:, 0], hits[:, 1], hits[:, 2]
    records = instances[hits[:, 4].astype(np.intp)]
    corners = meshes.triangles[hits[:, 5].astype(np.intp)].astype(np.intp)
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


def _traced_mesh_ids(table: ActorTable, rows: np.ndarray, camera: Camera, view: np.ndarray,
                     height: int) -> np.ndarray:
    """The mesh each drawn actor is traced with: the level of detail the rasterizer draws
    it at on an image `height` pixels high (render/lod.py)."""
    depths = -(table.centers[rows] @ view[2, :3] + view[2, 3])
    return level_mesh_ids(table, camera, rows, depths, height)


@dataclass(eq=False)
class _Frame:
    """One frame's scene on the GPU: the meshes, the instances, the materials by slot."""

    meshes: _SceneBuffers
    instances: np.ndarray  # INSTANCE_DTYPE records, in top-level leaf order
    materials: list[Material]
    buffers: list  # nodes, triangles, vertices, instances (the trace group's first four)
    root: int  # the top level's root node
    node_count: int
    build_seconds: float
    # The camera's rays: the image, the projection, the background.
    width: int = 1
    height: int = 1
    samples: int = 1
    projection: np.ndarray = field(default_factory=lambda: np.identity(4))
    near_far: tuple[float, float] = (0.0, 0.0)
    background: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    @property
    def camera_rays(self) -> int:
        return self.width * self.height * self.samples

    def parameters(self, rays: int, shadows: int, camera: bool) -> bytes:
        """The Trace block (trace_scene.glsl) for a pass of `rays` rays."""
        lens = (*self.near_far, 1 / self.projection[0, 0], 1 / self.projection[1, 1])
        offsets = np.zeros((4, 4), np.float32)
        offsets[:self.samples, :2] = SAMPLE_OFFSETS[self.samples]
        return b"".join([
            np.array([rays, self.root, shadows, int(camera)], np.uint32).tobytes(),
            np.array([self.width, self.height, self.samples, 0], np.uint32).tobytes(),
            np.array([*pixel_steps(self.projection, self.width, self.height), 0, 0],
                     np.float32).tobytes(),
            np.array(lens, np.float32).tobytes(),
            np.array(self.background, np.float32).tobytes(), offsets.tobytes()])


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
                 bounces: int = 1, isolate: bool = True, compiler: Compiler | None = None,
                 reflectivity: Mapping[int, float] | None = None) -> None:
        """`reflectivity`: id(Material) -> R in 0..1, for the materials that reflect
        (Session.reflectivity); others do not."""
        if bounces < 0:
            raise RayTracerError(f"bounces must be at least 0, got {bounces}")
        self.device = device or request_device()
        self.shadows, self.bounces = shadows, bounces
        self.reflectivity = dict(reflectivity or {})
        # The shading kernels: each checked in the worker first (user code: naga may abort
        # on it) unless the tracer was made not to isolate; a failure raises.
        self._programs = Programs(partial(assemble_fragment, target=TRACE), isolate=isolate,
                                  background=False, compiler=compiler)
        self._frame_layout = self.device.create_bind_group_layout(entries=[
            {"binding": b, "visibility": _COMPUTE, "buffer": {"type": "uniform"}}
            for b in (bindings.CAMERA_BINDING, bindings.LIGHTS_BINDING)])
        self._trace_layout = self.device.create_bind_group_layout(entries=[
            *({"binding": r.binding, "visibility": _COMPUTE,
               "buffer": {"type": "storage" if r.block in bindings.TRACE_WRITTEN
                          else "read-only-storage"}}
              for r in bindings.TRACE_RESOURCES
              if r.kind == "storage" and r.group == bindings.TRACE_GROUP),
            {"binding": bindings.resource("Trace").binding, "visibility": _COMPUTE,
             "buffer": {"type": "uniform"}}])
        self._dispatch_layout = self.device.create_bind_group_layout(entries=[
            {"binding": bindings.resource("Dispatch").binding, "visibility": _COMPUTE,
             "buffer": {"type": "uniform"}},
            {"binding": bindings.resource("Shaded").binding, "visibility": _COMPUTE,
             "buffer": {"type": "read-only-storage"}}])
        self._empty_layout = self.device.create_bind_group_layout(entries=[])
        self._material_layout = MaterialLayouts(self.device, _COMPUTE)
        self._textures = TextureCache(self.device)
        self._materials = MaterialCache(self.device, self._material_layout, self._textures)
        self._camera = self.device.create_buffer(size=256, usage=UNIFORM_USAGE)
        self._lights = self.device.create_buffer(size=1024, usage=UNIFORM_USAGE)
        self._frame_group = self.device.create_bind_group(layout=self._frame_layout, entries=[
            {"binding": bindings.CAMERA_BINDING, "resource": {"buffer": self._camera}},
            {"binding": bindings.LIGHTS_BINDING, "resource": {"buffer": self._lights}}])
        self._empty_group = self.device.create_bind_group(layout=self._empty_layout, entries=[])
        self._rays_kernel: wgpu.GPUComputePipeline | None = None  # made at the first trace
        self._meshes: tuple[dict[str, MeshData], _SceneBuffers] | None = None
        self._table: ActorTable | None = None  # the actors of the last frame, as arrays
        # The flattened actors' meshes baked into world space, by their keys (the mesh's
        # and the model matrix): those of the last frame (see _placed).
        self._baked: dict[str, MeshData] = {}
        # The meshes' arrays on the GPU: (whose, nodes with room for the top level,
        # triangles, vertices).
        self._mesh_gpu: tuple[_SceneBuffers, wgpu.GPUBuffer, wgpu.GPUBuffer,
                              wgpu.GPUBuffer] | None = None
        self.last_stats = TraceStats()
        self.last_frame: _Frame | None = None
        self._buffers: dict[str, wgpu.GPUBuffer] = {}  # see _scratch

    def close(self) -> None:
        self._programs.close()
        self._materials.clear()
        self._textures.clear()
        self._buffers.clear()
        self._meshes = self._mesh_gpu = self._table = None
        self._baked.clear()

    # Per ray: its rays, hits, colors and shaded-index buffers (48 + 32 + 16 + 4 bytes) and
    # their CPU copies while hits are sorted by material and bounce rays made.
    sample_bytes = 2 * (48 + 32 + 16 + 4)

    def size_problem(self, width: int, height: int, msaa: int = 1) -> str | None:
        """Over the adapter's image size (as the rasterizer), or more camera rays than one
        dispatch of the trace kernel takes."""
        problem = adapter_size_problem(self.device, width, height)
        if problem is None and width * height * msaa > MAX_RAYS:
            problem = (f"the ray tracer casts at most {MAX_RAYS} rays a frame "
                       f"({width * height * msaa} asked, msaa {msaa})")
        return problem

    def __enter__(self) -> RayTracer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _pipeline(self, glsl: str, layouts: list) -> wgpu.GPUComputePipeline:
        with self._programs.compile_clock():
            module = self.device.create_shader_module(code=glsl, label="trace_comp")
            layout = self.device.create_pipeline_layout(bind_group_layouts=layouts)
            return self.device.create_compute_pipeline(layout=layout, compute={
                "module": module, "entry_point": "main"})

    def _shading_kernel(self, material: Material) -> wgpu.GPUComputePipeline:
        """The material's shader's kernel (its program's `gpu.module`)."""
        program = self._programs.state(material.shader).program
        if program.status is FAILED:
            raise DiagnosticError(program.diagnostics)
        if program.gpu.module is None:
            program.gpu.module = self._pipeline(program.glsl, [
                self._frame_layout, self._material_layout(program.textures),
                self._trace_layout, self._dispatch_layout])
        return program.gpu.module

    def _scene_meshes(self, meshes: dict[str, MeshData]) -> _SceneBuffers:
        """The meshes' concatenated arrays, made again when the set of meshes changes (by
        key and object: the cache holds the meshes, so an id is never reused under it)."""
        kept = self._meshes
        if kept is None or list(kept[0]) != list(meshes) or any(
                kept[0][key] is not mesh for key, mesh in meshes.items()):
            self._meshes = kept = meshes, _mesh_buffers(meshes)
        return kept[1]

    def _storage(self, data: np.ndarray) -> wgpu.GPUBuffer:
        raw = np.ascontiguousarray(data).tobytes() or bytes(16)
        return self.device.create_buffer_with_data(data=raw, usage=_STORAGE)

    def render(self, scene: Scene, actors: list[RenderActor], width: int, height: int,
               msaa: int = 1, coverage: bool = False) -> RenderedFrame:
        if msaa not in SAMPLE_OFFSETS:
            raise RayTracerError(f"msaa must be 1 or 4, got {msaa}")
        compiled = self._programs.compile_clock.seconds
        stats = FrameStats()
        trace = TraceStats()
        camera = scene.camera
        view = view_matrix(camera)
        projection = projection_matrix(camera, width / height)
        table, drawn = self._visible(actors)
        stats.actors_hidden = len(actors) - len(drawn)
        self.device.queue.write_buffer(self._camera, 0,
                                       camera_record(camera, view, projection).tobytes())
        self.device.queue.write_buffer(self._lights, 0, lights_record(scene, view).tobytes())
        if len(drawn):
            frame = self._prepare(table, drawn, view,
                                  _traced_mesh_ids(table, drawn, camera, view, height))
            frame.width, frame.height, frame.samples = width, height, msaa
            frame.projection, frame.near_far = projection, (camera.near, camera.far)
            frame.background = scene.background
            colors, hit = self._trace_frame(scene, frame, stats, trace)
        else:
            colors = np.broadcast_to(np.asarray(scene.background, np.float32),
                                     (width * height * msaa, 4))
            hit = np.zeros(width * height * msaa, bool)
        image = colors.reshape(height, width, 4) if msaa == 1 else \
            colors.reshape(height, width, msaa, 4).mean(axis=2, dtype=np.float64)
        covered = None
        if coverage:  # as the rasterizer's resolve: the samples' mean
            covered = np.where(hit, 1.0, scene.background[3]).reshape(height, width, msaa
                                                                       ).mean(axis=2)
        stats.actors_drawn = len(drawn)
        stats.lights_sent = len(lights_sent(scene))
        self.last_stats = trace
        return RenderedFrame(image.astype(np.float32), stats,
                             FrameTimes(update=trace.times.get("build", 0.0),
                                        gpu_readback=trace.times.get("gpu", 0.0),
                                        compile=self._programs.compile_clock.seconds - compiled),
                             None if covered is None else covered.astype(np.float32))

    def _visible(self, actors: list[RenderActor]) -> tuple[ActorTable, np.ndarray]:
        """The actor table of `actors` (kept between frames) and the rows it draws: every
        visible actor (one out of view still casts shadows and shows in mirrors)."""
        table = self._table = current_table(self._table, actors)
        return table, np.flatnonzero(table.visible)

    def _placed(self, table: ActorTable, rows: np.ndarray, mesh_ids: np.ndarray
                ) -> tuple[list[str], dict[str, MeshData], np.ndarray]:
        """Each drawn actor's mesh key, the meshes by key and the actors' model matrices
        (the table's rows, drawn with `mesh_ids`): an actor that FLAT_SQUEEZE or
        FLAT_SCALE calls flat gets its mesh baked into world space (kept while it stays
        so) and the identity for a model."""
        drawn = [table.meshes[mesh_id] for mesh_id in mesh_ids.tolist()]
        models = table.models[rows]
        scales = np.linalg.svd(models[:, :3, :3], compute_uv=False)  # descending
        flat = scales[:, 2] <= np.maximum(scales[:, 0] * FLAT_SQUEEZE, FLAT_SCALE)
        keys = [key for _, key in drawn]
        meshes = {key: mesh for (mesh, key), f in zip(drawn, flat, strict=True) if not f}
        baked: dict[str, MeshData] = {}
        for index in np.flatnonzero(flat):
            (own, own_key), model = drawn[index], models[index]
            key = f"{own_key} flattened by {model[:3].tolist()}"  # exact: repr
            mesh = baked.get(key) or self._baked.get(key) or _flattened(own, model)
            keys[index], meshes[key] = key, mesh
            baked[key] = mesh
            models[index] = np.identity(4)
        self._baked = baked
        return keys, meshes, models

    @staticmethod
    def _instances(slots: np.ndarray, keys: list[str], models: np.ndarray, view: np.ndarray,
                   meshes: _SceneBuffers) -> tuple[np.ndarray, np.ndarray]:
        """The instance records (in top-level leaf order) and the top level's nodes of the
        actors placed by `_placed`, `slots` their materials' indices in the table."""
        # Each actor's view-space box: its mesh's root box, its 8 corners carried over.
        model_view = view @ models
        lows = np.array([meshes.lower[key] for key in keys], np.float64)
        highs = np.array([meshes.upper[key] for key in keys], np.float64)
        corners = np.stack([np.where(np.array(bits, bool), highs, lows)
                            for bits in np.ndindex(2, 2, 2)], axis=1)  # (K, 8, 3)
        carried = np.einsum("kij,kcj->kci", model_view[:, :3, :3], corners) \
            + model_view[:, None, :3, 3]
        top = _traversable(build_bvh(*_outward(carried.min(axis=1), carried.max(axis=1))),
                           "the actors")
        order = top.order.astype(np.intp)
        # The rasterizer's matrices (its normal matrix too), in the same GLSL layout.
        placed = actor_records(view, models[order])
        records = np.zeros(len(order), INSTANCE_DTYPE)
        records["modelView"] = placed["modelViewMatrix"]
        records["normalMatrix"] = placed["normalMatrix"]
        records["viewToObject"] = np.transpose(np.linalg.inv(model_view[order]), (0, 2, 1))
        records["info"][:, 0] = [meshes.roots[keys[i]] for i in order]
        records["info"][:, 1] = slots[order]
        return records, _nodes(top, len(meshes.nodes), 0)

    def _prepare(self, table: ActorTable, rows: np.ndarray, view: np.ndarray,
                 mesh_ids: np.ndarray) -> _Frame:
        """The frame's scene on the GPU, the table's materials by slot. The meshes' arrays
        are uploaded when they change; the top level (its nodes after the meshes', and
        the instances) every frame."""
        built = time.perf_counter()
        keys, by_key, models = self._placed(table, rows, mesh_ids)
        meshes = self._scene_meshes(by_key)
        instances, top_nodes = self._instances(table.material_ids[rows], keys, models, view,
                                               meshes)
        materials = table.materials
        gpu = self._mesh_gpu
        blas = len(meshes.nodes)
        if gpu is None or gpu[0] is not meshes or gpu[1].size < 32 * (blas + len(top_nodes)):
            nodes = self.device.create_buffer(size=32 * (blas + 2 * len(top_nodes) + 1),
                                              usage=_STORAGE)  # room for more actors
            self.device.queue.write_buffer(nodes, 0, meshes.nodes.tobytes())
            gpu = self._mesh_gpu = (meshes, nodes, self._storage(meshes.packed),
                                    self._storage(meshes.vertices))
        self.device.queue.write_buffer(gpu[1], 32 * blas, top_nodes.tobytes())
        buffers = [gpu[1], gpu[2], gpu[3], self._storage(instances)]
        return _Frame(meshes, instances, materials, buffers, blas, blas + len(top_nodes),
                      time.perf_counter() - built)

    def trace_rays(self, scene: Scene, actors: list[RenderActor],
                   rays: np.ndarray) -> np.ndarray:
        """The nearest hit of each view-space ray ((N, 12) as camera_rays makes them):
        (N, 6) float64 columns t, u, v, instance, triangle (the index into the scene's
        triangle array), hit (1 or 0). No shading: what tests and benchmarks measure."""
        camera = scene.camera
        view = view_matrix(camera)
        table, rows = self._visible(actors)
        frame = self._prepare(table, rows, view, table.mesh_ids[rows])  # no image: own meshes
        self.last_frame = frame
        hits, _, _ = self._pass(np.ascontiguousarray(rays, np.float32), frame, [],
                                FrameStats(), read_hits=True)
        return hits[:, [0, 1, 2, 4, 5, 6]].astype(np.float64)

    def _trace_frame(self, scene: Scene, frame: _Frame, stats: FrameStats,
                     trace: TraceStats) -> tuple[np.ndarray, np.ndarray]:
        """Each camera ray's color, its reflections (bounces) blended in, and whether it
        hit anything."""
        instances, materials = frame.instances, frame.materials
        trace.instances, trace.triangles = len(instances), len(frame.meshes.triangles)
        trace.bvh_nodes = frame.node_count
        trace.times["build"] = frame.build_seconds
        slot_reflect = np.array([self.reflectivity.get(id(m), 0.0) for m in materials])
        reflects = self.bounces > 0 and bool((slot_reflect > 0).any())
        # A ray's color: sum over its bounces k of W_k (1 - R_k) c_k, with R_k the
        # reflectivity of what the k-th ray hit (0 at the last bounce, and for a miss),
        # c_k its shaded color and W_k the product of the R before it.
        rays: np.ndarray | None = None  # the camera's, made on the GPU
        active = np.arange(frame.camera_rays)  # the ray each pending one continues
        weights = np.ones(frame.camera_rays)
        result = np.zeros((frame.camera_rays, 4))
        gpu = 0.0
        for bounce in range(self.bounces + 1 if reflects else 1):
            more = bounce < self.bounces and reflects
            began = time.perf_counter()
            hits, colors, hit = self._pass(rays, frame, materials, stats, read_hits=more)
            if bounce == 0:
                camera_hit = hit  # the image's coverage
            gpu += time.perf_counter() - began
            trace.rays += len(colors)
            if not reflects:
                result = colors  # one pass: nothing to blend
                break
            mirror = np.zeros(len(colors))
            if more:
                hit = hits[:, 6] == 1
                slots = instances["info"][np.where(hit, hits[:, 4], 0).astype(np.intp), 1]
                mirror = np.where(hit, slot_reflect[slots], 0.0)
            result[active] += (weights * (1 - mirror))[:, None] * colors
            again = np.flatnonzero(mirror > 0)
            if not len(again):
                break
            incoming = rays if rays is not None else camera_rays(
                scene, frame.projection, frame.width, frame.height, frame.samples)
            rays = _reflected(incoming[again], hits[again], instances, frame.meshes)
            active, weights = active[again], weights[again] * mirror[again]
            trace.bounce_rays += len(rays)
        trace.times["gpu"] = gpu
        return result.astype(np.float32), camera_hit

    def _scratch(self, name: str, size: int) -> wgpu.GPUBuffer:
        """A storage buffer of at least `size` bytes kept between passes (wgpu clears each
        new buffer: making them anew every pass cost more than the tracing)."""
        buffer = self._buffers.get(name)
        if buffer is None or buffer.size < size:
            buffer = self._buffers[name] = self.device.create_buffer(
                size=max(size, 64), usage=_STORAGE)
        return buffer

    def _pass(self, rays: np.ndarray | None, frame: _Frame, materials: list[Material],
              stats: FrameStats, read_hits: bool
              ) -> tuple[np.ndarray | None, np.ndarray, np.ndarray]:
        """Trace rays, shade their hits with each material's kernel: the camera's
        (`rays` None: made on the GPU) or `rays`. (hits if asked for, colors, whether
        each ray hit) read back."""
        count = frame.camera_rays if rays is None else len(rays)
        rays_buffer = self._scratch("rays", 48 * (1 if rays is None else count))
        if rays is not None and count:
            self.device.queue.write_buffer(rays_buffer, 0, np.ascontiguousarray(rays).tobytes())
        hits_buffer = self._scratch("hits", 32 * count)
        colors_buffer = self._scratch("colors", 16 * count)
        group = self._trace_group(frame, [rays_buffer, hits_buffer, colors_buffer],
                                  frame.parameters(count, int(self.shadows), rays is None))
        self._dispatch_rays(group, count)
        words = np.frombuffer(self.device.queue.read_buffer(hits_buffer, 0, 32 * count),
                              np.uint32).reshape(count, 8)
        if materials:
            self._shade(words, materials, group, stats)
        hits = None
        if read_hits:
            hits = words.view(np.float32).copy()
            hits[:, 4:8] = words[:, 4:8].astype(np.float32)
        shaded = np.frombuffer(self.device.queue.read_buffer(colors_buffer, 0, 16 * count),
                               np.float32)
        return hits, shaded.reshape(count, 4), words[:, 6] == 1

    def _trace_group(self, frame: _Frame, passes: list[wgpu.GPUBuffer],
                     parameters: bytes) -> wgpu.GPUBindGroup:
        """The trace group of a pass: the frame's scene, the pass's rays, hits and colors
        buffers, and its Trace block."""
        params = self.device.create_buffer_with_data(data=parameters, usage=UNIFORM_USAGE)
        return self.device.create_bind_group(layout=self._trace_layout, entries=[
            *({"binding": index, "resource": {"buffer": buffer}} for index, buffer in
              enumerate([*frame.buffers, *passes])),
            {"binding": bindings.resource("Trace").binding, "resource": {"buffer": params}}])

    def _dispatch_rays(self, group: wgpu.GPUBindGroup, count: int) -> None:
        """Submit the trace kernel over `count` rays (waits for nothing)."""
        if count > MAX_RAYS:
            raise RayTracerError(f"{count} rays are more than one dispatch takes: use a "
                                 f"smaller --size")
        workgroups = -(-count // bindings.TRACE_WORKGROUP)
        if self._rays_kernel is None:  # in the first frame's compile time
            self._rays_kernel = self._pipeline(
                TRACE.expand(TRACE_RAYS_TEMPLATE),
                [self._frame_layout, self._empty_layout, self._trace_layout])
        encoder = self.device.create_command_encoder()
        compute = encoder.begin_compute_pass()
        compute.set_pipeline(self._rays_kernel)
        compute.set_bind_group(0, self._frame_group)
        compute.set_bind_group(1, self._empty_group)
        compute.set_bind_group(2, group)
        compute.dispatch_workgroups(workgroups)
        compute.end()
        self.device.queue.submit([encoder.finish()])

    def _shade(self, words: np.ndarray, materials: list[Material], group: wgpu.GPUBindGroup,
               stats: FrameStats) -> None:
        """One dispatch per material over its own hits only (sorted by slot here): a
        dispatch over every ray, most of them another material's, cost more than the
        shading."""
        hit = words[:, 6] == 1
        slots = np.where(hit, words[:, 7], len(materials)).astype(np.intp)
        order = np.argsort(slots, kind="stable").astype(np.uint32)
        counts = np.bincount(slots, minlength=len(materials) + 1)[:len(materials)]
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        shaded = self._scratch("shaded", 4 * len(order))
        self.device.queue.write_buffer(shaded, 0, order.tobytes())
        encoder = self.device.create_command_encoder()
        compute = encoder.begin_compute_pass()
        for slot, material in enumerate(materials):
            kernel = self._shading_kernel(material)  # hit or not: one verdict for its code
            if not counts[slot]:
                continue
            dispatch = self.device.create_bind_group(layout=self._dispatch_layout, entries=[
                {"binding": bindings.resource("Dispatch").binding, "resource": {
                    "buffer": self.device.create_buffer_with_data(data=np.array(
                        [slot, starts[slot], counts[slot], 0], np.uint32).tobytes(),
                        usage=UNIFORM_USAGE)}},
                {"binding": bindings.resource("Shaded").binding,
                 "resource": {"buffer": shaded}}])
            compute.set_pipeline(kernel)
            compute.set_bind_group(0, self._frame_group)
            compute.set_bind_group(1, self._materials.binding(material, stats).bind_group)
            compute.set_bind_group(2, group)
            compute.set_bind_group(3, dispatch)
            compute.dispatch_workgroups(-(-int(counts[slot]) // bindings.TRACE_WORKGROUP))
        compute.end()
        self.device.queue.submit([encoder.finish()])


def traceable_problems(actors: Iterable[RenderActor]) -> list[Diagnostic]:
    """What the trace target refuses in the shaders the visible actors draw, each at its
    line (derivatives, discard, gl_FragCoord): asked before a frame is traced."""
    shaders = {id(a.material.shader): a.material.shader for a in actors if a.visible}
    return [d for shader in shaders.values() for d in TRACE.check(shader)]
