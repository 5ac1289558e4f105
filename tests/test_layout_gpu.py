"""GPU readback through naga: the bytes the Python std140 layout writes are the values that
naga-compiled GLSL reads from the material block, for every property type, arrays included.

A compute shader made of `material_declarations(shader)` calls `wgshlb_loadMaterial()` and
copies every scalar of every property as method code sees it (the block member, or for bool
and mat2 the converted private global, so the conversions are tested too) as a 32-bit word
into a storage buffer, in the order of `member_view`'s axes: array element, column, row.
The uniform buffer is first filled with garbage, so that reading padding or another
member's bytes cannot pass by luck.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import pytest
import wgpu
from conftest import require_adapter
from hypothesis import given, settings
from hypothesis import strategies as st

from wgshlb.diagnostics import SourceFile
from wgshlb.glsl.assemble import converted_name, material_declarations
from wgshlb.gpu.device import request_device
from wgshlb.language.library import parse_source
from wgshlb.language.model import Shader
from wgshlb.language.types import TYPES, ValueType
from wgshlb.layout.block import BlockLayout, MemberLayout, fill_defaults, layout_block, member_view

TYPE_NAMES: tuple[str, ...] = (
    "float", "int", "uint", "bool",
    "vec2", "vec3", "vec4", "ivec2", "ivec3", "ivec4", "uvec2", "uvec3", "uvec4",
    "color", "mat2", "mat3", "mat4",
)
GARBAGE_BYTE = 0xA5  # written over the whole uniform buffer before the members
OUTPUT_SENTINEL = 0xEEEEEEEE  # what an output word holds if the shader did not write it


@dataclass(frozen=True)
class Decl:
    """One property of a generated .shlb shader."""

    type_name: str
    length: int = 0  # 0: not an array
    default: tuple[str, ...] | None = None  # initializer components as written in .shlb

    def line(self, index: int) -> str:
        suffix = f"[{self.length}]" if self.length else ""
        initializer = "" if self.default is None else " {" + ", ".join(self.default) + "}"
        return f"        {self.type_name} p{index}{suffix}{initializer}\n"


def shlb_source(decls: Sequence[Decl]) -> str:
    lines = "".join(decl.line(index) for index, decl in enumerate(decls))
    return (
        "Shader Readback {\n    Property {\n" + lines + "    }\n"
        "    Method {\n        color MainShader() { return vec4(1.0); }\n    }\n}\n"
    )


def parse_one(decls: Sequence[Decl]) -> Shader:
    source = shlb_source(decls)
    shaders, diagnostics = parse_source(SourceFile("readback.shlb", source))
    assert not diagnostics, f"{diagnostics}\n{source}"
    assert len(shaders) == 1
    return shaders[0]


# --- The compute shader ------------------------------------------------------------------


def material_ref(member: MemberLayout) -> str:
    """What method code's `material.NAME` reads: the block member, or for the types naga
    refuses in a uniform block (bool, mat2) the private global wgshlb_loadMaterial() fills
    and the assembler rewrites `material.NAME` to."""
    element = member.type.element
    if element.scalar == "bool" or (element.is_matrix and element.rows == 2):  # naga's rule
        return converted_name(member)
    return f"material.{member.name}"


def scalar_refs(member: MemberLayout) -> Iterator[str]:
    """GLSL expressions of every scalar of the member, in member_view's C order."""
    element, length = member.type.element, member.type.array_length
    for index in range(max(length, 1)):
        base = material_ref(member) + (f"[{index}]" if length else "")
        if element.is_matrix:
            for column in range(element.columns):
                for row in range(element.rows):
                    yield f"{base}[{column}][{row}]"
        elif element.rows > 1:
            for row in range(element.rows):
                yield f"{base}[{row}]"
        else:
            yield base


def as_word(element: ValueType, ref: str) -> str:
    """`ref` (a scalar of the element's scalar type) as the uint written to the output."""
    if element.scalar == "float":
        return f"floatBitsToUint({ref})"
    if element.scalar == "int":
        return f"uint({ref})"
    if element.scalar == "bool":
        return f"({ref} ? 1u : 0u)"
    return ref


def readback_glsl(shader: Shader, layout: BlockLayout) -> tuple[str, int]:
    """The compute shader's GLSL and the number of words it writes."""
    writes: list[str] = []
    for member in layout.members:
        for ref in scalar_refs(member):
            writes.append(f"    outBuf.words[{len(writes)}] = {as_word(member.type.element, ref)};")
    code = (
        "#version 450\n"
        + material_declarations(shader)
        + "\nlayout(set = 0, binding = 0) buffer Out { uint words[]; } outBuf;\n\n"
        "layout(local_size_x = 1) in;\n\n"
        "void main() {\n    wgshlb_loadMaterial();\n" + "\n".join(writes) + "\n}\n"
    )
    return code, len(writes)


# --- Buffer contents and the words expected back -----------------------------------------


def garbage_buffer(layout: BlockLayout) -> np.ndarray:
    buffer = np.zeros((), layout.dtype())
    buffer.reshape(-1).view(np.uint8)[...] = GARBAGE_BYTE
    return buffer


def counter_value(scalar: str, counter: int) -> int | float:
    """A value unique to `counter` (bools alternate, true stored as varied nonzero words)."""
    sign = -1 if counter % 2 else 1
    if scalar == "float":
        return sign * (counter + 1.25)
    if scalar == "int":
        return sign * (2**24 + 1 + counter)  # not exactly representable as a float32
    if scalar == "uint":
        return 2**31 + 1 + counter  # above INT_MAX
    return 0 if counter % 2 == 0 else (counter * 2654435761 % 2**32) | 1


def expected_words(element: ValueType, values: np.ndarray) -> np.ndarray:
    """The output words for values of one member as stored (bool: uint words)."""
    flat = values.reshape(-1)
    if element.scalar == "float":
        return flat.astype("<f4").view("<u4")
    if element.scalar == "int":
        return flat.astype("<i8").astype("<i4").view("<u4")
    if element.scalar == "bool":
        return (flat != 0).astype("<u4")
    return flat.astype("<u4")


def fill_counters(buffer: np.ndarray, layout: BlockLayout) -> np.ndarray:
    """Write a distinct value into every scalar; the words the shader should write back."""
    expected: list[np.ndarray] = []
    counter = 0
    for member in layout.members:
        element = member.type.element
        view = member_view(buffer, member)
        count = int(np.prod(view.shape, dtype=np.int64))
        values = np.array(
            [counter_value(element.scalar, counter + i) for i in range(count)],
            dtype="<f8" if element.scalar == "float" else "<i8",
        ).reshape(view.shape)
        counter += count
        view[...] = values.astype(view.dtype)
        expected.append(expected_words(element, values))
    return np.concatenate(expected)


def default_words(layout: BlockLayout) -> np.ndarray:
    """The words the shader should write back after `fill_defaults`."""
    parts: list[np.ndarray] = []
    for member in layout.members:
        assert member.prop is not None
        values = np.asarray(member.prop.default,
                            dtype="<f8" if member.type.element.scalar == "float" else "<i8")
        parts.append(expected_words(member.type.element, values))
    return np.concatenate(parts)


# --- The device --------------------------------------------------------------------------


class Readback:
    """One wgpu device running readback compute shaders."""

    def __init__(self, device: wgpu.GPUDevice) -> None:
        self.device = device
        compute = wgpu.ShaderStage.COMPUTE
        self.out_layout = device.create_bind_group_layout(entries=[{
            "binding": 0, "visibility": compute,
            "buffer": {"type": wgpu.BufferBindingType.storage},
        }])
        self.material_layout = device.create_bind_group_layout(entries=[{
            "binding": 0, "visibility": compute,
            "buffer": {"type": wgpu.BufferBindingType.uniform},
        }])
        self.pipeline_layout = device.create_pipeline_layout(
            bind_group_layouts=[self.out_layout, self.material_layout])

    def pipeline(self, code: str) -> wgpu.GPUComputePipeline:
        try:
            module = self.device.create_shader_module(label="readback_comp", code=code)
            return self.device.create_compute_pipeline(
                layout=self.pipeline_layout, compute={"module": module, "entry_point": "main"})
        except wgpu.GPUValidationError as error:
            numbered = "\n".join(f"{n:4} {line}" for n, line in enumerate(code.splitlines(), 1))
            pytest.fail(f"naga refused the readback shader: {error}\n{numbered}")

    def run(self, pipeline: wgpu.GPUComputePipeline, block: bytes, words: int) -> np.ndarray:
        usage = wgpu.BufferUsage
        material = self.device.create_buffer_with_data(data=block, usage=usage.UNIFORM)
        out = self.device.create_buffer_with_data(
            data=np.full(max(words, 4), OUTPUT_SENTINEL, "<u4").tobytes(),
            usage=usage.STORAGE | usage.COPY_SRC,
        )
        groups = [
            self.device.create_bind_group(layout=self.out_layout, entries=[
                {"binding": 0, "resource": {"buffer": out, "offset": 0, "size": out.size}}]),
            self.device.create_bind_group(layout=self.material_layout, entries=[
                {"binding": 0, "resource": {"buffer": material, "offset": 0,
                                            "size": material.size}}]),
        ]
        encoder = self.device.create_command_encoder()
        compute_pass = encoder.begin_compute_pass()
        compute_pass.set_pipeline(pipeline)
        for index, group in enumerate(groups):
            compute_pass.set_bind_group(index, group)
        compute_pass.dispatch_workgroups(1)
        compute_pass.end()
        self.device.queue.submit([encoder.finish()])
        data = self.device.queue.read_buffer(out)
        return np.frombuffer(bytes(data), "<u4")[:words].copy()


@pytest.fixture(scope="module")
def readback() -> Readback:
    require_adapter()
    return Readback(request_device())


# --- Checks ------------------------------------------------------------------------------


def describe_mismatch(layout: BlockLayout, got: np.ndarray, expected: np.ndarray) -> str:
    """Which member and scalar each differing word belongs to."""
    owners: list[tuple[MemberLayout, int]] = []
    for member in layout.members:
        owners += [(member, i) for i in range(member.type.components)]
    lines = []
    for index in np.flatnonzero(got != expected)[:20]:
        member, scalar = owners[index]
        lines.append(
            f"word {index}: {member.name} ({member.type.shlb}, offset {member.offset}, "
            f"stored {member.glsl_type}) scalar {scalar}: got 0x{got[index]:08x}, "
            f"expected 0x{expected[index]:08x}"
        )
    return "\n".join(lines)


def check_readback(readback: Readback, decls: Sequence[Decl], defaults: bool = False) -> None:
    shader = parse_one(decls)
    layout = layout_block(shader.properties)
    code, words = readback_glsl(shader, layout)
    assert words == sum(m.type.components for m in layout.members)
    pipeline = readback.pipeline(code)

    buffer = garbage_buffer(layout)
    expected = fill_counters(buffer, layout)
    assert buffer.nbytes >= layout.size
    got = readback.run(pipeline, buffer.tobytes(), words)
    assert np.array_equal(got, expected), (
        "counters:\n" + describe_mismatch(layout, got, expected) + "\n" + code)

    if defaults:
        buffer = garbage_buffer(layout)
        fill_defaults(buffer, layout)
        expected = default_words(layout)
        got = readback.run(pipeline, buffer.tobytes(), words)
        assert np.array_equal(got, expected), (
            "defaults:\n" + describe_mismatch(layout, got, expected) + "\n" + code)


def spelled_decls(types: Sequence[str]) -> list[Decl]:
    """Decls from spellings like `vec3` and `mat2[2]`."""
    decls = []
    for spelled in types:
        name, _, length = spelled.partition("[")
        decls.append(Decl(name, int(length.rstrip("]") or 0)))
    return decls


def test_every_type_scalar_and_arrays(readback: Readback) -> None:
    decls = [Decl(name, length) for length in (0, 3, 1) for name in TYPE_NAMES]
    check_readback(readback, decls, defaults=True)


@pytest.mark.parametrize("types", [
    ["vec3", "float"],  # the float packs into the vec3's .w
    ["float", "vec3"],
    ["float", "vec2", "float", "vec2"],
    ["bool", "vec3", "bool", "mat2", "bool"],
    ["mat2", "float", "mat3", "float", "mat4", "float"],
    ["float[3]", "float", "bool[2]", "int"],
    ["mat2[2]", "vec2", "mat3[2]", "uint"],
    ["bool", "mat2", "float", "mat2[1]", "vec2", "mat2[3]"],
    ["ivec3", "int", "uvec3", "uint", "color", "bool"],
])
def test_alignment_neighbours(readback: Readback, types: list[str]) -> None:
    check_readback(readback, spelled_decls(types))


def test_written_defaults(readback: Readback) -> None:
    decls = [
        Decl("float", 0, ("-2.5",)),
        Decl("bool", 2, ("true", "false")),
        Decl("mat2", 0, ("1", "2", "3", "4")),
        Decl("mat3", 0, tuple(str(v) for v in range(1, 10))),
        Decl("int", 0, ("-2147483648",)),
        Decl("uint", 0, ("4294967295",)),
        Decl("vec3", 2, ("1", "2", "3", "4", "5", "6")),
        Decl("mat2", 2, tuple(str(v) for v in range(8))),
        Decl("mat4", 2, tuple(str(v) for v in range(32))),
        Decl("bool", 0, ("1",)),
        Decl("mat3"),  # omitted: identity
        Decl("color"),  # omitted: opaque white
    ]
    shader = parse_one(decls)
    assert shader.properties[2].default == (1.0, 2.0, 3.0, 4.0)
    check_readback(readback, decls, defaults=True)


# --- Random property lists ---------------------------------------------------------------


def _component(element: ValueType) -> st.SearchStrategy[str]:
    scalar = element.scalar
    if element.name == "color":  # a color's default range is 0..1
        return st.integers(0, 4).map(lambda q: repr(q / 4))
    if scalar == "float":
        return st.integers(-400, 400).map(lambda q: repr(q / 4))
    if scalar == "int":
        return st.integers(-(2**31), 2**31 - 1).map(str)
    if scalar == "uint":
        return st.integers(0, 2**32 - 1).map(str)
    return st.sampled_from(["true", "false", "0", "1"])


@st.composite
def decl_strategy(draw: st.DrawFn) -> Decl:
    name = draw(st.sampled_from(TYPE_NAMES))
    length = draw(st.sampled_from([0, 0, 0, 1, 2, 3, 5]))
    element = TYPES[name]
    default: tuple[str, ...] | None = None
    if draw(st.booleans()):
        count = element.components * max(length, 1)
        default = tuple(draw(st.lists(_component(element), min_size=count,
                                      max_size=count)))
    return Decl(name, length, default)


@settings(max_examples=25, deadline=None)
@given(decls=st.lists(decl_strategy(), min_size=1, max_size=20))
def test_random_property_lists(readback: Readback, decls: list[Decl]) -> None:
    shader = parse_one(decls)
    for decl, prop in zip(decls, shader.properties, strict=True):
        if decl.default is not None:  # the source's numbers are the defaults laid out
            words = {"true": 1.0, "false": 0.0}
            written = [words[c] if c in words else float(c) for c in decl.default]
            assert list(prop.default) == written
    check_readback(readback, decls, defaults=True)
