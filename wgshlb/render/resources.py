"""The GPU copies of materials and meshes, each kept only while its model object lives.

Both caches are keyed by object identity, and a finalizer on the Material or MeshData
drops the entry (and so the buffers and bind group) when the object is collected: an
editor that creates and deletes materials all day keeps only the live ones on the GPU.
The finalizers hold the caches' dicts, never the renderer, and are not run at exit.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import wgpu

from wgshlb.material import Material
from wgshlb.render.programs import Program
from wgshlb.render.stats import FrameStats
from wgshlb.render.textures import TextureCache
from wgshlb.scene.meshes import MeshData
from wgshlb.texture.texture import Texture

UNIFORM_USAGE = wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST  # every uniform buffer


@dataclass(eq=False)
class GpuMesh:
    vertices: wgpu.GPUBuffer
    indices: wgpu.GPUBuffer
    index_count: int


@dataclass(eq=False)
class GpuMaterial:
    buffer: wgpu.GPUBuffer
    bind_group: wgpu.GPUBindGroup
    size: int
    textures: tuple[Texture, ...] = ()  # what the bind group holds beside the buffer
    version: int = -1  # of the values in `buffer`
    # The program this material was last drawn with as its own shader's: what it is drawn
    # with while a newer version of its shader is compiling or broken. `buffer` still
    # holds the values laid out for it then (see MaterialCache.binding).
    last_good: Program | None = None


class MaterialCache:
    """One uniform buffer and bind group per live Material; its textures come from the
    shared TextureCache."""

    def __init__(self, device: wgpu.GPUDevice,
                 layout: Callable[[int], wgpu.GPUBindGroupLayout],
                 textures: TextureCache) -> None:
        self.device = device
        self._layout = layout  # the material group's layout for a count of textures
        self._textures = textures
        # id(Material) -> its GPU copy. Public for the renderer's per-material fast path
        # (a dict lookup and a version check instead of a call); only this class writes it.
        self.entries: dict[int, GpuMaterial] = {}

    def get(self, material: Material) -> GpuMaterial | None:
        return self.entries.get(id(material))

    def binding(self, material: Material, stats: FrameStats, upload: bool = True) -> GpuMaterial:
        """The material's buffer and bind group, written from its values only when they
        changed since the last write and `upload` allows it. The caller forbids it while
        the material is drawn with a program whose block layout differs from its current
        shader's: those bytes would be misread."""
        gpu = self.entries.get(id(material))
        if gpu is not None and (not upload or gpu.version == material.version):
            return gpu
        data = material.tobytes()  # a multiple of 16 bytes, as the copy alignment needs
        size = max(len(data), 16)  # an empty block still needs a bindable buffer
        textures = tuple(material.textures.values())
        if gpu is None or gpu.size != size or (upload and gpu.textures != textures):
            buffer = (gpu.buffer if gpu is not None and gpu.size == size
                      else self.device.create_buffer(size=size, usage=UNIFORM_USAGE))
            group = self._textures.material_group(self._layout(len(textures)), buffer,
                                                  textures, stats)
            if gpu is None:
                gpu = self.entries[id(material)] = GpuMaterial(buffer, group, size, textures)
                weakref.finalize(material, self.entries.pop, id(material), None).atexit = False
            else:
                gpu.buffer, gpu.bind_group, gpu.size, gpu.textures = buffer, group, size, textures
        if upload and data:
            self.device.queue.write_buffer(gpu.buffer, 0, data)
            stats.material_bytes += len(data)
        if upload:
            gpu.version = material.version
        return gpu

    def __len__(self) -> int:
        return len(self.entries)

    def clear(self) -> None:
        self.entries.clear()


def _release_mesh(meshes: dict[str, tuple[GpuMesh, int]],
                  owners: dict[tuple[int, str], None], owner: tuple[int, str]) -> None:
    """A MeshData died: it no longer holds its key's GPU mesh."""
    if owner not in owners:  # released already, by clear() or an earlier finalizer
        return
    del owners[owner]
    key = owner[1]
    entry = meshes.get(key)
    if entry is not None:
        if entry[1] <= 1:
            del meshes[key]
        else:
            meshes[key] = (entry[0], entry[1] - 1)


class MeshCache:
    """One vertex and index buffer pair per mesh key (actors with equal keys share it),
    kept while a MeshData drawn under that key lives."""

    def __init__(self, device: wgpu.GPUDevice) -> None:
        self.device = device
        self._meshes: dict[str, tuple[GpuMesh, int]] = {}  # key -> (mesh, live owners)
        self._owners: dict[tuple[int, str], None] = {}  # (id(MeshData), key) registered

    def buffers(self, key: str, mesh: MeshData) -> GpuMesh:
        entry = self._meshes.get(key)
        owner = (id(mesh), key)
        if entry is not None and owner in self._owners:
            return entry[0]
        if entry is None:
            vertex_buffer = self.device.create_buffer_with_data(
                data=mesh.vertices().tobytes(), usage=wgpu.BufferUsage.VERTEX)
            indices = np.ascontiguousarray(mesh.indices, dtype=np.uint32)
            index_buffer = self.device.create_buffer_with_data(
                data=indices.tobytes(), usage=wgpu.BufferUsage.INDEX)
            entry = (GpuMesh(vertex_buffer, index_buffer, len(indices)), 0)
        self._meshes[key] = (entry[0], entry[1] + 1)
        self._owners[owner] = None
        weakref.finalize(mesh, _release_mesh, self._meshes, self._owners, owner).atexit = False
        return entry[0]

    def __len__(self) -> int:
        return len(self._meshes)

    def clear(self) -> None:
        self._meshes.clear()
        self._owners.clear()
