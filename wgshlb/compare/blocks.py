"""The blocks `wgshlb layout --compare` compares, as rows that every layout source can
answer: the material block of a shader, and the frame blocks (camera, lights) of the
templates. A row is one member (a struct array's fields are rows of their own, at
element 0, after a row for the array itself), with how GLSL declares it and how each
oracle finds it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wgshlb.glsl.targets import GL, VULKAN
from wgshlb.language.model import Shader
from wgshlb.layout.block import RULES, BlockLayout, MemberLayout, layout_block
from wgshlb.render.frame_data import CAMERA_DTYPE, LIGHTS_DTYPE

BLOCKS = ("material", "camera", "lights")
# GLSL's names of the blocks (GL reports members under the block's name).
BLOCK_NAMES = {"material": "MaterialBlock", "camera": "Camera", "lights": "Lights"}


@dataclass(frozen=True)
class Cell:
    offset: int
    array_stride: int | None  # 0 when not an array; None where a source cannot see it
    matrix_stride: int  # 0 when not a matrix

    def agrees(self, other: Cell | None) -> bool:
        """Equal, where both know: an unseen stride is no difference."""
        return other is not None and self.offset == other.offset \
            and self.matrix_stride == other.matrix_stride \
            and None in (self.array_stride, other.array_stride) \
            or self == other

    def as_json(self) -> dict[str, int | None]:
        return {"offset": self.offset, "array_stride": self.array_stride,
                "matrix_stride": self.matrix_stride}


@dataclass(frozen=True)
class Row:
    name: str  # as the table shows it: `fa`, `props`, `props[0].color`
    type: str  # as declared: the .shlb type (`float[3]`, `color`); GLSL's (`Light[8]`)
    path: tuple[str, ...]  # member names from the block down: ("props", "color")
    array_length: int = 0
    member: MemberLayout | None = None  # the material member it is (material block)


@dataclass(frozen=True)
class Block:
    kind: str  # one of BLOCKS
    name: str  # its GLSL block name
    rows: tuple[Row, ...]
    shader: Shader | None = None  # the material block's shader


def material_block(shader: Shader) -> Block:
    layout = VULKAN.layout(shader.properties)
    rows = tuple(Row(m.name, m.type.shlb, (m.name,), m.type.array_length, m)
                 for m in layout.members)
    return Block("material", BLOCK_NAMES["material"], rows, shader)


_DTYPE_TYPES = {("<f4", (4, 4)): "mat4", ("<f4", (4,)): "vec4", ("<f4", (3,)): "vec3",
                ("<i4", ()): "int", ("<f4", ()): "float"}


def _glsl_type(dtype: np.dtype) -> str:
    base = dtype.base if dtype.subdtype is None else dtype.subdtype[0]
    shape = () if dtype.subdtype is None else dtype.subdtype[1]
    return _DTYPE_TYPES[(base.str, shape)]


def frame_block(kind: str) -> Block:
    """The camera or lights block, its rows from render/frame_data.py's std140 dtypes
    (tests/test_frame_data.py holds those to glslang)."""
    dtype = CAMERA_DTYPE if kind == "camera" else LIGHTS_DTYPE
    rows: list[Row] = []
    for name in dtype.names:
        field = dtype.fields[name][0]
        if field.subdtype is not None and field.subdtype[0].names:  # Light props[N]
            element, (length,) = field.subdtype
            rows.append(Row(name, f"Light[{length}]", (name,), length))
            rows += [Row(f"{name}[0].{part}", _glsl_type(element.fields[part][0]),
                         (name, part)) for part in element.names]
        else:
            rows.append(Row(name, _glsl_type(field), (name,)))
    return Block(kind, BLOCK_NAMES[kind], tuple(rows))


def wgshlb_columns(block: Block) -> dict[str, tuple[int | None, dict[str, Cell] | str]]:
    """The Python layout engine's columns: `wgshlb-RULES` -> (size, cells), or why not."""
    if block.shader is not None:
        columns = {}
        for rules in RULES:
            layout = layout_block(block.shader.properties, rules, GL.storage)
            columns[f"wgshlb-{rules}"] = (layout.size, _member_cells(layout))
        return columns
    dtype = CAMERA_DTYPE if block.kind == "camera" else LIGHTS_DTYPE
    cells = {}
    for row in block.rows:
        field, offset = dtype.fields[row.path[0]][:2]
        if len(row.path) == 2:
            element = field.subdtype[0]
            cells[row.name] = _dtype_cell(element.fields[row.path[1]][0],
                                          offset + element.fields[row.path[1]][1])
        elif row.array_length:
            cells[row.name] = Cell(offset, field.subdtype[0].itemsize, 0)
        else:
            cells[row.name] = _dtype_cell(field, offset)
    why = ("the layout engine lays out material properties; the frame blocks are fixed "
           "std140 records (render/frame_data.py)")
    return {"wgshlb-std140": (dtype.itemsize, cells), "wgshlb-std430": (None, why),
            "wgshlb-scalar": (None, why)}


def _dtype_cell(field: np.dtype, offset: int) -> Cell:
    is_matrix = field.subdtype is not None and len(field.subdtype[1]) == 2
    return Cell(offset, 0, 16 if is_matrix else 0)


def _member_cells(layout: BlockLayout) -> dict[str, Cell]:
    return {m.name: Cell(m.offset, m.array_stride, m.matrix_stride) for m in layout.members}
