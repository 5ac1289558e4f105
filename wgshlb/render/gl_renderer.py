"""The OpenGL backend (`wgshlb render --backend gl`): the same frame plan (plan.py) drawn
through OpenGL 4.5 core (moderngl on EGL, gpu/gl.py) from the `gl` target's GLSL, each
material's block filled at the offsets the driver reports (or, `gl_layout="shared"`, the
std140 bytes in a block of GL's default layout: a port's mistake). Programs follow the
one cache policy (programs.py); every GL object goes with its Shader, Material or Image
(README, "GL and Vulkan side by side")."""

from __future__ import annotations

import time
import weakref
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from wgshlb.diagnostics import DiagnosticError
from wgshlb.glsl.assemble import assemble_fragment
from wgshlb.glsl.bindings import (
    VERTEX_ATTRIBUTES,
    VERTEX_DTYPE,
    flattened_binding,
    texture_unit,
)
from wgshlb.glsl.glslang_check import driver_diagnostics
from wgshlb.glsl.targets import GL, GL_SHARED, Target
from wgshlb.gpu.gl import DriverUniform, block_uniforms, gl_context, gl_functions
from wgshlb.layout.block import member_view
from wgshlb.material import Material
from wgshlb.render.frame_data import ACTOR_DTYPE
from wgshlb.render.plan import FramePlan, FramePlanner, GroupKey
from wgshlb.render.programs import GpuObjects, Programs
from wgshlb.render.renderer import RenderedFrame
from wgshlb.render.stats import FrameStats, FrameTimes
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import MeshData
from wgshlb.scene.model import Scene
from wgshlb.texture.images import mip_chain
from wgshlb.texture.texture import Sampling, Texture

# --gl-layout: the material block in std140, or in GL's default `shared` layout.
GL_TARGETS: dict[str, Target] = {"std140": GL, "shared": GL_SHARED}
GL_LAYOUTS = tuple(GL_TARGETS)
_BLOCK = "MaterialBlock"
# ((width, height), moderngl framebuffer, its GL name, color, depth): one target for the
# process's context.
_TARGET: dict[str, tuple] = {}
_WRAP = {"repeat": "GL_REPEAT", "clamp": "GL_CLAMP_TO_EDGE", "mirror": "GL_MIRRORED_REPEAT"}


class GlBackendError(RuntimeError):
    """The GL driver refused a program; the message has its log."""


@dataclass(eq=False)
class _GlProgram:
    """A program's `gpu.module` here; its `gpu.variants` are its vertex arrays by mesh key."""

    program: Any  # moderngl.Program
    block_size: int
    uniforms: dict[str, DriverUniform]  # the material block as the driver laid it out


# GL objects are deleted only while the context is current, so what dies between frames
# waits in a renderer's `released` list until its next frame (or close).
def _release_program(released: list[Any], gpu: GpuObjects) -> None:
    released.extend(gpu.variants.values())
    if gpu.module is not None:
        released.append(gpu.module.program)
    gpu.clear()


def _release_block(blocks: dict[int, tuple[int, Any]], material_id: int,
                   released: list[Any]) -> None:
    entry = blocks.pop(material_id, None)
    if entry is not None:
        released.append(entry[1])


def _release_textures(textures: dict[tuple, Any], watched: set[int], image_id: int,
                      released: list[Any]) -> None:
    watched.discard(image_id)
    for key in [k for k in textures if k[0] == image_id]:
        released.append(textures.pop(key))


class GlRenderer:
    """Renders plans through OpenGL; `render` has the wgpu Renderer's signature."""

    def __init__(self, gl_layout: str = "std140") -> None:
        if gl_layout not in GL_LAYOUTS:
            raise ValueError(f"gl_layout must be one of {', '.join(GL_LAYOUTS)}")
        self.gl_layout = gl_layout
        self.context = gl_context()
        self._gl = gl_functions()
        self._released: list[Any] = []  # GL objects to delete while the context is current
        # Compiled by the driver when first drawn (GlBackendError with its log on refusal).
        self._programs = Programs(partial(assemble_fragment, target=GL_TARGETS[gl_layout]),
                                  isolate=False, background=False,
                                  release=partial(_release_program, self._released))
        self._meshes: dict[str, tuple[Any, Any, int]] = {}  # key -> (vbo, ibo, indices)
        # Each entry popped (its objects released) when its Image or Material dies.
        self._textures: dict[tuple, Any] = {}  # (id(image), srgb, Sampling) -> texture
        self._watched: set[int] = set()  # ids of the Images with a finalizer
        self._blocks: dict[int, tuple[int, Any]] = {}  # id(material) -> (version, buffer)
        self._vertex = GL.vertex_source()
        self._planner = FramePlanner(self._material_group)
        # Reversed Z as on Vulkan: depth 0..1, not GL's -1..1 (context state, kept).
        self._gl.glClipControl(self._gl.GL_LOWER_LEFT, self._gl.GL_ZERO_TO_ONE)
        self._camera = self.context.buffer(reserve=256)
        self._lights = self.context.buffer(reserve=1024)

    def close(self) -> None:
        """Release this renderer's GL objects (the context is the process's: kept)."""
        self._programs.close()
        for vertices, indices, _ in self._meshes.values():
            self._released += (vertices, indices)
        self._released += self._textures.values()
        self._released += (buffer for _, buffer in self._blocks.values())
        self._meshes.clear()
        self._textures.clear()
        self._watched.clear()
        self._blocks.clear()
        self._release_dead()

    def _release_dead(self) -> None:
        """Delete the GL objects whose owners died (the context made current first)."""
        if self._released:
            gl_context()
            for made in self._released:
                made.release()
            self._released.clear()

    def gl_object_counts(self) -> dict[str, int]:
        """Live cache entries: materials (their blocks), meshes, textures, shaders (Shader
        objects seen), programs (distinct GLSL), pipelines (vertex arrays)."""
        counts = self._programs.counts()
        del counts["compiles_pending"]  # none: the driver compiles as it draws
        return {"materials": len(self._blocks), "meshes": len(self._meshes),
                "textures": len(self._textures), **counts}

    sample_bytes = 16 + 4  # rgba32float color and depth32float

    def size_problem(self, width: int, height: int, msaa: int = 1) -> str | None:
        """Over the driver's renderbuffer or viewport size (the framebuffer's limits)."""
        info = self.context.info
        largest = min(info["GL_MAX_RENDERBUFFER_SIZE"], *info["GL_MAX_VIEWPORT_DIMS"])
        if max(width, height) > largest:
            return f"this OpenGL driver's framebuffers are at most {largest} pixels a side"
        return None

    def __enter__(self) -> GlRenderer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _program(self, material: Material) -> GpuObjects:
        """The material's shader's program as linked here (`module`, a _GlProgram)."""
        program = self._programs.state(material.shader).program
        gpu = program.gpu
        if gpu.module is None:
            try:
                with self._programs.compile_clock():
                    linked = self.context.program(vertex_shader=self._vertex,
                                                  fragment_shader=program.glsl)
            except Exception as error:  # moderngl's compile or link error, with the log
                # The material's stage's errors at the user's lines, as naga's; the rest
                # (a link error, the shared vertex stage) as the driver words them.
                _, _, fragment_log = str(error).partition("fragment_shader")
                located = driver_diagnostics(
                    assemble_fragment(material.shader, GL_TARGETS[self.gl_layout]), fragment_log)
                if located:
                    raise DiagnosticError(located) from None
                raise GlBackendError(f"the GL driver refused shader "
                                     f"'{material.shader.name}': {error}") from None
            size, uniforms = block_uniforms(linked.glo, _BLOCK)
            gpu.module = _GlProgram(linked, size, uniforms)
        return gpu

    def _material_group(self, material: Material) -> tuple[GroupKey, int]:
        # Grouped, and so sorted, by the GLSL text: each material its own group.
        return (self._programs.state(material.shader).program.glsl, id(material)), 0

    def _block_bytes(self, material: Material, program: _GlProgram) -> bytes:
        """The material's values where the driver says they go (std140 mode); its std140
        bytes as they are (shared mode: the port's mistake)."""
        if self.gl_layout == "shared":
            data = material.tobytes()
            return data + bytes(max(program.block_size - len(data), 0))
        out = np.zeros(max(program.block_size, 16) // 4, np.uint32)
        for member in material.layout.members:
            found = program.uniforms.get(f"{_BLOCK}.{member.name}"
                                         f"{'[0]' if member.type.array_length else ''}")
            if found is None:  # not active in this program
                continue
            element = member.type.element
            values = member_view(material.buffer, member)
            words = np.ascontiguousarray(values, dtype=values.dtype).view(np.uint32).reshape(
                max(member.type.array_length, 1), element.columns if element.is_matrix else 1,
                element.rows)
            for index, elements in enumerate(words):
                for column, rows in enumerate(elements):
                    start = (found.offset + index * found.array_stride
                             + column * found.matrix_stride) // 4
                    out[start:start + len(rows)] = rows
        return out.tobytes()

    def _material_buffer(self, material: Material, program: _GlProgram,
                         stats: FrameStats) -> Any:
        kept = self._blocks.get(id(material))
        if kept is not None and kept[0] == material.version:
            return kept[1]
        data = self._block_bytes(material, program)
        if kept is None or kept[1].size < len(data):
            buffer = self.context.buffer(data)
        else:
            buffer = kept[1]
            buffer.write(data)
        stats.material_bytes += len(data)
        if kept is None:
            weakref.finalize(material, _release_block, self._blocks, id(material),
                             self._released).atexit = False
        elif buffer is not kept[1]:
            self._released.append(kept[1])
        self._blocks[id(material)] = (material.version, buffer)
        return buffer

    def _mesh(self, key: str, mesh: MeshData) -> tuple[Any, Any, int]:
        found = self._meshes.get(key)
        if found is None:
            found = self._meshes[key] = (self.context.buffer(mesh.vertices().tobytes()),
                                         self.context.buffer(mesh.indices.tobytes()),
                                         len(mesh.indices))
        return found

    def _vertex_array(self, gpu: GpuObjects, key: str, mesh: MeshData) -> tuple[Any, int]:
        vbo, ibo, count = self._mesh(key, mesh)
        array = gpu.variants.get(key)
        if array is None:
            program: _GlProgram = gpu.module
            formats, names = [], []
            for attribute, name in zip(VERTEX_ATTRIBUTES, VERTEX_DTYPE.names, strict=True):
                size = VERTEX_DTYPE.fields[name][0].itemsize
                if attribute.name in program.program:
                    formats.append(f"{size // 4}f")
                    names.append(attribute.name)
                else:  # dropped by the driver: skip its bytes
                    formats.append(f"{size}x")
            array = gpu.variants[key] = self.context.vertex_array(
                program.program, [(vbo, " ".join(formats), *names)], index_buffer=ibo,
                index_element_size=4)
        return array, count

    def _texture(self, texture: Texture) -> Any:
        sampling: Sampling = texture.sampling
        key = (id(texture.image), texture.srgb, sampling)
        found = self._textures.get(key)
        if found is not None:
            return found
        GL_ = self._gl
        levels = mip_chain(texture.image.pixels, texture.srgb) if sampling.mipmaps \
            else [texture.image.pixels]
        height, width = levels[0].shape[:2]
        made = self.context.texture((width, height), 4, np.ascontiguousarray(
            levels[0][::-1]).tobytes(), internal_format=GL_.GL_SRGB8_ALPHA8 if texture.srgb
            else None)
        if len(levels) > 1:
            made.build_mipmaps(0, len(levels) - 1)  # allocates the levels, then ours
            for level, pixels in enumerate(levels[1:], start=1):
                made.write(np.ascontiguousarray(pixels[::-1]).tobytes(), level=level)
        GL_.glBindTexture(GL_.GL_TEXTURE_2D, made.glo)
        linear = sampling.filter == "linear"
        minify = ((GL_.GL_LINEAR_MIPMAP_LINEAR if linear else GL_.GL_NEAREST_MIPMAP_NEAREST)
                  if len(levels) > 1 else (GL_.GL_LINEAR if linear else GL_.GL_NEAREST))
        GL_.glTexParameteri(GL_.GL_TEXTURE_2D, GL_.GL_TEXTURE_MIN_FILTER, minify)
        GL_.glTexParameteri(GL_.GL_TEXTURE_2D, GL_.GL_TEXTURE_MAG_FILTER,
                            GL_.GL_LINEAR if linear else GL_.GL_NEAREST)
        GL_.glTexParameteri(GL_.GL_TEXTURE_2D, GL_.GL_TEXTURE_MAX_LEVEL, len(levels) - 1)
        for axis in (GL_.GL_TEXTURE_WRAP_S, GL_.GL_TEXTURE_WRAP_T):
            GL_.glTexParameteri(GL_.GL_TEXTURE_2D, axis, getattr(GL_, _WRAP[sampling.wrap]))
        self._textures[key] = made
        if id(texture.image) not in self._watched:
            self._watched.add(id(texture.image))
            weakref.finalize(texture.image, _release_textures, self._textures, self._watched,
                             id(texture.image), self._released).atexit = False
        return made

    def _framebuffer(self, width: int, height: int) -> Any:
        """An rgba32float target with a depth32float buffer, as the wgpu renderer's (made
        through PyOpenGL: moderngl's depth buffers are 24-bit, which lose the depths a
        float buffer keeps near 0 under reversed Z), the process's for the last size, as
        the context is: moderngl rebinds the framebuffer bound before it makes a new one,
        so that one is released only after its successor is bound."""
        kept = _TARGET.get("last")
        if kept is None or kept[0] != (width, height):
            gl = self._gl
            color, depth = (int(name) for name in gl.glGenRenderbuffers(2))
            for name, storage in ((color, gl.GL_RGBA32F), (depth, gl.GL_DEPTH_COMPONENT32F)):
                gl.glBindRenderbuffer(gl.GL_RENDERBUFFER, name)
                gl.glRenderbufferStorage(gl.GL_RENDERBUFFER, storage, width, height)
            framebuffer = int(gl.glGenFramebuffers(1))
            gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, framebuffer)
            gl.glFramebufferRenderbuffer(gl.GL_FRAMEBUFFER, gl.GL_COLOR_ATTACHMENT0,
                                         gl.GL_RENDERBUFFER, color)
            gl.glFramebufferRenderbuffer(gl.GL_FRAMEBUFFER, gl.GL_DEPTH_ATTACHMENT,
                                         gl.GL_RENDERBUFFER, depth)
            made = ((width, height), self.context.detect_framebuffer(framebuffer),
                    framebuffer, color, depth)
            made[1].use()
            if kept is not None:
                gl.glDeleteFramebuffers(1, [kept[2]])
                gl.glDeleteRenderbuffers(2, kept[3:])
            kept = _TARGET["last"] = made
        return kept[1]

    def prepare(self, scene: Scene, actors: list[RenderActor], width: int,
                height: int) -> FramePlan:
        return self._planner.plan(scene, actors, width, height)

    def render(self, scene: Scene, actors: list[RenderActor], width: int, height: int,
               msaa: int = 1, coverage: bool = False) -> RenderedFrame:
        if msaa != 1:
            raise ValueError("the GL backend renders without MSAA (--msaa 1)")
        start = time.perf_counter()
        compiled = self._programs.compile_clock.seconds
        plan = self.prepare(scene, actors, width, height)
        stats = plan.stats
        context = gl_context()  # current again: a wgpu device may have been made since
        self._release_dead()
        target = self._framebuffer(width, height)
        target.use()
        context.enable(context.DEPTH_TEST)
        context.disable(context.CULL_FACE)
        context.depth_func = ">"
        target.clear(*plan.background, depth=0.0)
        self._camera.write(plan.camera_bytes)
        self._lights.write(plan.lights_bytes)
        stats.frame_bytes += len(plan.camera_bytes) + len(plan.lights_bytes)
        self._camera.bind_to_uniform_block(flattened_binding("Camera"))
        self._lights.bind_to_uniform_block(flattened_binding("Lights"))
        # A binding is never empty: one zero record when no actor is drawn.
        actors_buffer = context.buffer(plan.actor_bytes or bytes(ACTOR_DTYPE.itemsize))
        actors_buffer.bind_to_storage_buffer(flattened_binding("Actors"))
        stats.actor_bytes += len(plan.actor_bytes)
        planned = time.perf_counter()
        for run in plan.runs:
            gpu = self._program(run.material)
            program: _GlProgram = gpu.module
            self._material_buffer(run.material, program, stats).bind_to_uniform_block(
                flattened_binding("MaterialBlock"))
            for index, texture in enumerate(run.material.textures.values()):
                self._texture(texture).use(location=texture_unit(index))
            if "wgshlb_baseInstance" in program.program:
                program.program["wgshlb_baseInstance"].value = run.first_instance
            array, count = self._vertex_array(gpu, run.mesh_key, run.mesh)
            array.render(context.TRIANGLES, vertices=count, instances=run.instance_count)
        encoded = time.perf_counter()
        data = target.read(components=4, dtype="f4")
        image = np.frombuffer(data, np.float32).reshape(height, width, 4)[::-1].copy()
        actors_buffer.release()
        times = FrameTimes(update=planned - start, encode=encoded - planned,
                           gpu_readback=time.perf_counter() - encoded,
                           compile=self._programs.compile_clock.seconds - compiled)
        covered = None
        if coverage:  # drawn where the depth moved off its clear value (0, reversed Z)
            depth = np.frombuffer(target.read(components=1, attachment=-1, dtype="f4"),
                                  np.float32).reshape(height, width)[::-1]
            covered = np.where(depth > 0, 1.0, plan.background[3]).astype(np.float32)
        return RenderedFrame(image, stats, times, covered)
