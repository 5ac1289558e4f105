"""Batched materials (`Renderer(binding="batched")`, the default): the materials drawn
with one program (the same GLSL, so the same block layout) and the same textures keep
their std140 records in one array, in chunks of as many records as one uniform binding
holds (glsl/assemble.py's records_per_buffer). An actor's record carries its material's
index in its chunk, so the actors that share a program, a texture set, a chunk and a
mesh are one instanced draw whatever their materials. Only the records whose material
changed are written, one write a record: an edit of one material among 10,000 uploads
one record.

A material keeps its slot while it lives and stays in its batch; a finalizer frees the
slot when the Material is collected (as MaterialCache does for its buffers), and another
drops a program's batches, their buffers and bind groups, when the Program is collected.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from dataclasses import dataclass, field

import wgpu

from wgshlb.material import Material
from wgshlb.render.programs import Program
from wgshlb.render.resources import UNIFORM_USAGE
from wgshlb.render.stats import FrameStats
from wgshlb.render.textures import TextureCache

BatchKey = tuple[str, tuple]  # (program key, the texture keys)


@dataclass(eq=False)
class Chunk:
    buffer: wgpu.GPUBuffer | None = None  # made at its first draw
    bind_group: wgpu.GPUBindGroup | None = None


@dataclass(eq=False)
class Batch:
    """The records of one (program, texture set), `per_chunk` to a chunk."""

    stride: int
    per_chunk: int
    chunks: list[Chunk] = field(default_factory=list)
    free: list[int] = field(default_factory=list)  # slots of collected materials
    used: int = 0  # slots handed out, freed ones included


@dataclass(eq=False)
class Slot:
    batch: Batch
    key: BatchKey
    index: int  # over the whole batch: chunk index * per_chunk + index in the chunk
    version: int = -1  # of the values written there
    program: Program | None = None  # the program it was last drawn with as its own
    placed: int = -1  # the material's version when its batch was last checked
    place: tuple[int, int] | None = None  # what `place` answers for it, once known


def _release(slots: dict[int, Slot], material_id: int) -> None:
    slot = slots.pop(material_id, None)
    if slot is not None:
        slot.batch.free.append(slot.index)


def _drop_program(batches: dict[BatchKey, Batch], numbers: dict[tuple[BatchKey, int], int],
                  program_key: str) -> None:
    """A Program died: its batches go (the finalizer holds the dicts, not the arrays)."""
    for key in [k for k in batches if k[0] == program_key]:
        del batches[key]
    for key in [k for k in numbers if k[0][0] == program_key]:
        del numbers[key]


class MaterialArrays:
    """Every batch, and each live material's slot."""

    def __init__(self, device: wgpu.GPUDevice,
                 layout: Callable[[int], wgpu.GPUBindGroupLayout],
                 textures: TextureCache) -> None:
        self.device = device
        self._layout = layout
        self._textures = textures
        self._batches: dict[BatchKey, Batch] = {}
        self._numbers: dict[tuple[BatchKey, int], int] = {}  # (batch, chunk) -> a number
        self._next_number = 0
        self.slots: dict[int, Slot] = {}  # id(Material) -> its slot

    def place(self, material: Material, program: Program) -> tuple[int, int]:
        """(the number of the material's chunk, its record's index in it) in the batch of
        `program` and the material's textures: what the plan groups draws by. CPU only;
        a material moved to another batch frees its old slot."""
        slot = self._slot(material, program)
        if slot.place is None:
            chunk = slot.index // slot.batch.per_chunk
            number = self._numbers.get((slot.key, chunk))
            if number is None:
                number = self._numbers[(slot.key, chunk)] = self._next_number
                self._next_number += 1
            slot.place = number, slot.index % slot.batch.per_chunk
        return slot.place

    def _slot(self, material: Material, program: Program) -> Slot:
        slot = self.slots.get(id(material))
        # Its textures change only with its version: unchanged, the slot still fits.
        if slot is not None and slot.placed == material.version and slot.key[0] == program.key:
            return slot
        key = (program.key, tuple(t.key for t in material.textures.values()))
        if slot is not None and slot.key == key:
            slot.placed = material.version
            return slot
        batch = self._batches.get(key)
        if batch is None:
            batch = self._batches[key] = Batch(max(program.layout[0], 16), program.records)
            weakref.finalize(program, _drop_program, self._batches, self._numbers,
                             program.key).atexit = False
        if slot is None:  # the finalizer holds the dict, not this object
            weakref.finalize(material, _release, self.slots, id(material)).atexit = False
        else:
            slot.batch.free.append(slot.index)
        index = batch.free.pop() if batch.free else batch.used
        batch.used = max(batch.used, index + 1)
        slot = self.slots[id(material)] = Slot(batch, key, index, placed=material.version)
        return slot

    def get(self, material: Material) -> Slot | None:
        return self.slots.get(id(material))

    def bind_group(self, material: Material, stats: FrameStats) -> wgpu.GPUBindGroup:
        """The bind group of the chunk holding the material's record (made at its first
        draw, with the batch's textures)."""
        slot = self.slots[id(material)]
        batch = slot.batch
        number = slot.index // batch.per_chunk
        while len(batch.chunks) <= number:
            batch.chunks.append(Chunk())
        chunk = batch.chunks[number]
        if chunk.bind_group is None:
            chunk.buffer = self.device.create_buffer(size=batch.stride * batch.per_chunk,
                                                     usage=UNIFORM_USAGE)
            textures = list(material.textures.values())
            chunk.bind_group = self._textures.material_group(
                self._layout(len(textures)), chunk.buffer, textures, stats)
        return chunk.bind_group

    def upload(self, material: Material, stats: FrameStats) -> None:
        """Write the material's record if its values changed since the last write."""
        slot = self.slots[id(material)]
        if slot.version == material.version:
            return
        self.bind_group(material, stats)  # its chunk exists from here on
        batch = slot.batch
        chunk = batch.chunks[slot.index // batch.per_chunk]
        data = material.tobytes()
        if data:
            self.device.queue.write_buffer(
                chunk.buffer, (slot.index % batch.per_chunk) * batch.stride, data)
            stats.material_bytes += len(data)
        slot.version = material.version

    def __len__(self) -> int:
        return len(self.slots)

    def clear(self) -> None:
        self._batches.clear()
        self._numbers.clear()
        self.slots.clear()
