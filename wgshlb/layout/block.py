"""Uniform block layouts computed in Python: std140 (what every target declares for the
material block), std430 and scalar for comparison, and the numpy buffer they describe.

Rules: OpenGL 4.6 section 7.6.2.2 (std140, std430), GL_EXT_scalar_block_layout. The
declared types of a std140 block follow the target's storage policy (storage.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wgshlb.language.model import Property
from wgshlb.language.types import PropertyType, ValueType
from wgshlb.layout.storage import NAGA_STORAGE, StoragePolicy

RULES = ("std140", "std430", "scalar")
_SCALAR_SIZE = 4
# A bool is one 4-byte word, 0 or 1, in every target's block.
_NUMPY_SCALAR = {"float": "<f4", "int": "<i4", "uint": "<u4", "bool": "<u4"}


def _round_up(value: int, multiple: int) -> int:
    return (value + multiple - 1) // multiple * multiple


@dataclass(frozen=True)
class MemberLayout:
    name: str
    type: PropertyType
    offset: int
    size: int
    align: int
    array_stride: int  # 0 when not an array
    matrix_stride: int  # 0 when not a matrix
    glsl_type: str  # as declared in the block (std140: by the storage policy)
    prop: Property | None = None  # the .shlb declaration it lays out

    @property
    def converted(self) -> bool:
        """Declared as another type than the method code reads (bool as uint, mat2 as vec4
        columns): the generated code rebuilds it."""
        return self.glsl_type != self.type.glsl


@dataclass(frozen=True)
class BlockLayout:
    rules: str
    size: int  # end of the last member rounded up to 16
    members: tuple[MemberLayout, ...]

    def member(self, name: str) -> MemberLayout:
        for member in self.members:
            if member.name == name:
                return member
        raise KeyError(name)

    def dtype(self) -> np.dtype:
        """A structured dtype with the members at their offsets (see `member_dtype`)."""
        return np.dtype(
            {
                "names": [m.name for m in self.members],
                "formats": [member_dtype(m) for m in self.members],
                "offsets": [m.offset for m in self.members],
                "itemsize": max(self.size, 1),
            }
        )


def _vector_align(rows: int, rules: str) -> int:
    if rules == "scalar":
        return _SCALAR_SIZE
    return _SCALAR_SIZE * (2 if rows == 2 else 4 if rows > 2 else 1)


def _element_layout(element: ValueType, rules: str) -> tuple[int, int, int]:
    """(size, align, matrix_stride) of one scalar, vector or column-major matrix."""
    if not element.is_matrix:
        return _SCALAR_SIZE * element.rows, _vector_align(element.rows, rules), 0
    # A matrix is laid out as an array of its column vectors.
    column_stride = _array_stride(ValueType("column", "float", 1, element.rows), rules)
    align = column_stride if rules != "scalar" else _SCALAR_SIZE
    if rules == "std140":
        align = _round_up(align, 16)
    return column_stride * element.columns, align, column_stride


def _array_stride(element: ValueType, rules: str) -> int:
    size, align, _ = _element_layout(element, rules)
    if rules == "std140":
        align = _round_up(align, 16)
    return _round_up(size, align)


def layout_member(name: str, prop_type: PropertyType, offset: int, rules: str,
                  storage: StoragePolicy = NAGA_STORAGE) -> MemberLayout:
    """Place one member at the first offset >= `offset` its alignment allows. Under
    std140 it is declared as `storage` says; std430 and scalar, which no target's uniform
    block uses, declare the type as written."""
    size, align, matrix_stride = _element_layout(prop_type.element, rules)
    array_stride = 0
    if prop_type.array_length:
        array_stride = _array_stride(prop_type.element, rules)
        size = array_stride * prop_type.array_length
        align = _round_up(align, 16) if rules == "std140" else align
    glsl_type = storage.block_type(prop_type) if rules == "std140" else prop_type.glsl
    return MemberLayout(
        name, prop_type, _round_up(offset, align), size, align, array_stride, matrix_stride,
        glsl_type,
    )


def layout_block(properties: Sequence[Property], rules: str = "std140",
                 storage: StoragePolicy = NAGA_STORAGE) -> BlockLayout:
    """The block of `properties` in order under `rules`; a target passes its policy."""
    if rules not in RULES:
        raise ValueError(f"unknown layout rules '{rules}'; choose one of {', '.join(RULES)}")
    members: list[MemberLayout] = []
    offset = 0
    for prop in properties:
        member = layout_member(prop.name, prop.type, offset, rules, storage)
        member = MemberLayout(**{**member.__dict__, "prop": prop})
        members.append(member)
        offset = member.offset + member.size
    return BlockLayout(rules, _round_up(offset, 16), tuple(members))


def member_dtype(member: MemberLayout) -> np.dtype | tuple:
    """The numpy type of one member.

    Scalars and vectors are plain (`buf["albedo"] = 0.3`). Array elements and matrix
    columns whose stride exceeds their size are padded records with one field, `value`,
    so `buf["weights"] = [1, 2, 3, 4]` and `buf["m"]["value"][column]` still work.
    """
    element = member.type.element
    scalar = _NUMPY_SCALAR[element.scalar]
    if element.is_matrix:
        column_size = _SCALAR_SIZE * element.rows
        column: np.dtype | tuple = (scalar, (element.rows,))
        if member.matrix_stride != column_size:
            column = np.dtype({"names": ["value"], "formats": [column],
                               "itemsize": member.matrix_stride})
        value: np.dtype | tuple = np.dtype((column, (element.columns,)))
    else:
        value = np.dtype(scalar) if element.rows == 1 else np.dtype((scalar, (element.rows,)))
    if not member.type.array_length:
        return value
    value = np.dtype(value)
    if member.array_stride != value.itemsize:
        value = np.dtype({"names": ["value"], "formats": [value],
                          "itemsize": member.array_stride})
    return np.dtype((value, (member.type.array_length,)))


def member_view(buffer: np.ndarray, member: MemberLayout) -> np.ndarray:
    """A strided float/int view of one member with its natural shape.

    Shape: (array length?, columns?, rows?) with size-1 axes dropped; writes go straight
    into the buffer's bytes, skipping the std140 padding.
    """
    element = member.type.element
    raw = buffer.reshape(-1).view(np.uint8)
    shape: list[int] = []
    strides: list[int] = []
    if member.type.array_length:
        shape.append(member.type.array_length)
        strides.append(member.array_stride)
    if element.is_matrix:
        shape.append(element.columns)
        strides.append(member.matrix_stride)
    if element.rows > 1:
        shape.append(element.rows)
        strides.append(_SCALAR_SIZE)
    return np.ndarray(
        tuple(shape), np.dtype(_NUMPY_SCALAR[element.scalar]), raw.data,
        member.offset, tuple(strides),
    )


def fill_defaults(buffer: np.ndarray, layout: BlockLayout) -> None:
    """Write every property's default into `buffer` (a record of `layout.dtype()`)."""
    for member in layout.members:
        if member.prop is not None:
            view = member_view(buffer, member)
            view[...] = np.asarray(member.prop.default).reshape(view.shape)
