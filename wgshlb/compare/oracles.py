"""The layout sources outside the Python engine, each asked the way its world asks it:

- `glslang_vulkan`: glslangValidator compiles the Vulkan target's block to SPIR-V;
  spirv-dis shows the Offset, ArrayStride and MatrixStride decorations.
- `naga`: a compute shader of the Vulkan target's material declarations, compiled by
  naga through wgpu, copies the first word of each member, of its second element and of
  its second column out of a uniform buffer filled with distinct words: where naga reads
  them is where it laid them out, whatever glslang says.
- `gl_driver`: the OpenGL driver links the block declared `std140`, `shared` or
  `packed` under `#version 450 core` or `400 core` and reports each active uniform's
  offset and strides (gpu/gl.py); a member a `packed` block dropped has no entry.

Each returns (block size or None, {row name: Cell or None}) or raises OracleMissing
with the reason it cannot run here.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from wgshlb.compare.blocks import Block, Cell, Row
from wgshlb.glsl.assemble import block_member, converted_name, material_declarations
from wgshlb.glsl.targets import GL, VULKAN
from wgshlb.gpu.gl import GlUnavailable, block_uniforms, gl_context

Column = tuple[int | None, dict[str, Cell | None]]
GL_RULES = ("std140", "shared", "packed")
GL_VERSIONS = ("450", "400")
# The words the naga probe fills the block with: normal floats (1.0 and up, one ulp a
# word), so no flush-to-zero or NaN quieting can change them on the way out.
_BASE_WORD = 0x3F800000
_LAYOUT = re.compile(r"layout\([^)]*\)\s*uniform")


class OracleMissing(RuntimeError):
    """The oracle cannot run here; the message says why."""


def _block_text(block: Block, rules: str, target_is_gl: bool) -> str:
    """The block's declaration (with the frame blocks' struct) under `rules`."""
    target = GL if target_is_gl else VULKAN
    if block.shader is not None:
        members = "".join(block_member(m) for m in target.layout(block.shader.properties).members)
        return f"layout({rules}) uniform {block.name} {{\n{members}}} material;\n"
    text = target.expand("frame_blocks.glsl")
    start = text.index("struct Light") if block.kind == "lights" else \
        text.index(_LAYOUT.search(text).group(0))
    chunk = text[start:]
    end = chunk.index("} camera;") + len("} camera;") if block.kind == "camera" else \
        chunk.index("} lights;") + len("} lights;")
    return _LAYOUT.sub(f"layout({rules}) uniform", chunk[:end]) + "\n"


# --- glslang ---

_NAME = re.compile(r'OpName (%\d+) "([^"]*)"$', re.M)
_MEMBER_NAME = re.compile(r'OpMemberName (%\d+) (\d+) "([^"]*)"$', re.M)
_MEMBER_DECORATE = re.compile(r"OpMemberDecorate (%\d+) (\d+) (Offset|MatrixStride) (\d+)$",
                              re.M)
_ARRAY_STRIDE = re.compile(r"OpDecorate (%\d+) ArrayStride (\d+)$", re.M)
_STRUCT = re.compile(r"(%\d+) = OpTypeStruct((?: %\d+)*)$", re.M)


def glslang_vulkan(block: Block) -> Column:
    """glslang's decorations of the block as the Vulkan target declares it."""
    tools = [t for t in ("glslangValidator", "spirv-dis") if shutil.which(t) is None]
    if tools:
        raise OracleMissing(f"{' and '.join(tools)} not installed (Debian: glslang-tools, "
                            f"spirv-tools)")
    if block.shader is not None:
        source = material_declarations(block.shader, VULKAN)
        body = "    wgshlb_loadMaterial();\n"
    else:
        source = VULKAN.expand("frame_blocks.glsl")
        body = ""
    code = (f"#version 450\n{source}\nlayout(location = 0) out vec4 wgshlb_out;\n"
            f"void main() {{\n{body}    wgshlb_out = vec4(0.0);\n}}\n")
    with tempfile.TemporaryDirectory() as folder:
        shader, binary = Path(folder, "block.frag"), Path(folder, "block.spv")
        shader.write_text(code, encoding="utf-8")
        done = subprocess.run(["glslangValidator", "-V", str(shader), "-o", str(binary)],
                              capture_output=True, text=True, timeout=60)
        if done.returncode != 0:
            raise OracleMissing(f"glslangValidator refused the block: "
                                f"{(done.stdout + done.stderr).strip().splitlines()[-1:]}")
        text = subprocess.run(["spirv-dis", "--raw-id", str(binary)], capture_output=True,
                              text=True, timeout=60, check=True).stdout
    return None, _decorated_cells(text, block)


def _decorated_cells(text: str, block: Block) -> dict[str, Cell | None]:
    names = {name: ident for ident, name in _NAME.findall(text)}
    members: dict[tuple[str, str], int] = {(i, n): int(k) for i, k, n in _MEMBER_NAME.findall(text)}
    decorations: dict[tuple[str, int, str], int] = {
        (i, int(k), what): int(v) for i, k, what, v in _MEMBER_DECORATE.findall(text)}
    strides = dict(_ARRAY_STRIDE.findall(text))
    struct_members = {i: ids.split() for i, ids in _STRUCT.findall(text)}

    def lookup(struct: str, member: str) -> tuple[int, int, int]:
        index = members[(struct, member)]
        type_id = struct_members[struct][index]
        return (decorations[(struct, index, "Offset")], int(strides.get(type_id, 0)),
                decorations.get((struct, index, "MatrixStride"), 0))

    top = names[block.name]
    cells: dict[str, Cell | None] = {}
    for row in block.rows:
        if len(row.path) == 2:
            base = lookup(top, row.path[0])[0]
            offset, stride, matrix = lookup(names["Light"], row.path[1])
            cells[row.name] = Cell(base + offset, stride, matrix)
        else:
            cells[row.name] = _as_property(row, Cell(*lookup(top, row.name)))
    return cells


def _as_property(row: Row, declared: Cell) -> Cell:
    """A member as its property type sees it, where the Vulkan target declares another
    type: a two-row matrix stored as vec4 columns (`mat2 m[N]` as `vec4 m[2N]`) has its
    columns one vec4 apart and its elements `columns` vec4s apart."""
    member = row.member
    if member is None or member.glsl_type.partition("[")[0] == member.type.element.glsl \
            or not member.type.element.is_matrix:
        return declared
    columns = member.type.element.columns
    return Cell(declared.offset, declared.array_stride * columns if row.array_length else 0,
                declared.array_stride)


# --- naga, through wgpu ---

def naga(block: Block, device: object | None = None) -> Column:
    """Where naga reads each member of the material block (a GPU readback)."""
    if block.shader is None:
        raise OracleMissing("the naga probe reads material blocks (the frame blocks' "
                            "bytes are checked by the renderer's own tests)")
    import wgpu

    from wgshlb.gpu.device import request_device

    device = device or request_device()
    layout = VULKAN.layout(block.shader.properties)
    reads: list[tuple[str, str, str]] = []  # (row, what, GLSL expression of one uint)
    for member in layout.members:
        for what, expression in _probe_reads(member):
            reads.append((member.name, what, expression))
    if not reads:
        return None, {}
    stores = "".join(f"    probe.words[{i}] = {expression};\n"
                     for i, (_, _, expression) in enumerate(reads))
    code = (f"#version 450\n{material_declarations(block.shader, VULKAN)}\n"
            "layout(std430, set = 0, binding = 0) buffer Probe { uint words[]; } probe;\n"
            "layout(local_size_x = 1) in;\n"
            f"void main() {{\n    wgshlb_loadMaterial();\n{stores}}}\n")
    module = device.create_shader_module(code=code, label="layout_probe_comp")
    pipeline = device.create_compute_pipeline(layout="auto",
                                              compute={"module": module, "entry_point": "main"})
    words = max(layout.size, 16) // 4
    uniform = device.create_buffer_with_data(
        data=(_BASE_WORD + np.arange(words, dtype=np.uint32)).tobytes(),
        usage=wgpu.BufferUsage.UNIFORM)
    output = device.create_buffer(size=4 * len(reads),
                                  usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC)
    groups = [device.create_bind_group(layout=pipeline.get_bind_group_layout(index), entries=[
        {"binding": 0, "resource": {"buffer": buffer}}]) for index, buffer in
        ((0, output), (1, uniform))]
    encoder = device.create_command_encoder()
    compute = encoder.begin_compute_pass()
    compute.set_pipeline(pipeline)
    for index, group in enumerate(groups):
        compute.set_bind_group(index, group)
    compute.dispatch_workgroups(1)
    compute.end()
    device.queue.submit([encoder.finish()])
    read = np.frombuffer(device.queue.read_buffer(output), np.uint32)
    offsets = {(name, what): (int(word) - _BASE_WORD) * 4
               for (name, what, _), word in zip(reads, read, strict=True)}
    cells: dict[str, Cell | None] = {}
    for member in layout.members:
        first = offsets[(member.name, "first")]
        element = offsets.get((member.name, "element"))
        cells[member.name] = Cell(
            first, None if element is None and member.type.array_length else
            (element - first if member.type.array_length else 0),
            offsets[(member.name, "column")] - first if member.type.element.is_matrix else 0)
    return None, cells


def _probe_reads(member: object) -> list[tuple[str, str]]:
    """GLSL expressions, each one uint: the first word of the member, of its element 1
    (arrays) and of its column 1 (matrices), read as method code reads it (a converted
    matrix from its private global) except bool, read as the uint the block stores."""
    element = member.type.element
    converted = member.converted and element.is_matrix
    base = converted_name(member) if converted else f"material.{member.name}"
    to_word = {"float": "floatBitsToUint", "int": "uint", "uint": "", "bool": ""}[
        "uint" if element.scalar == "bool" else element.scalar]

    def scalar(prefix: str, column: int) -> str:
        if element.is_matrix:
            return f"{to_word}({prefix}[{column}][0])"
        return f"{to_word}({prefix}{'.x' if element.rows > 1 else ''})"

    def at(index: int) -> str:
        return f"{base}[{index}]" if member.type.array_length else base

    reads = [("first", scalar(at(0), 0))]
    if member.type.array_length > 1:  # one element: its stride cannot be seen
        reads.append(("element", scalar(at(1), 0)))
    if element.is_matrix:
        reads.append(("column", scalar(at(0), 1)))
    return reads


# --- the OpenGL driver ---

def gl_driver(block: Block, rules: str, version: str) -> Column:
    """The driver's layout of the block declared `layout(rules)` under `#version
    VERSION core`, reading in main() what the shader's methods read (a packed block
    may drop the rest)."""
    try:
        context = gl_context()
    except GlUnavailable as error:
        raise OracleMissing(str(error)) from None
    reads = " + ".join(_gl_reads(block)) or "0.0"
    fragment = (f"#version {version} core\n{_block_text(block, rules, target_is_gl=True)}"
                f"out vec4 wgshlb_out;\nvoid main() {{ wgshlb_out = vec4({reads}); }}\n")
    vertex = f"#version {version} core\nvoid main() {{ gl_Position = vec4(0.0); }}\n"
    try:
        program = context.program(vertex_shader=vertex, fragment_shader=fragment)
    except Exception as error:  # moderngl's compile or link error
        raise OracleMissing(f"the driver refused the block: {str(error).strip()[:200]}") from None
    try:
        size, uniforms = block_uniforms(program.glo, block.name)
    finally:
        program.release()
    cells: dict[str, Cell | None] = {}
    for row in block.rows:
        if len(row.path) == 2 or not row.array_length or row.member is not None:
            found = uniforms.get(_gl_name(block, row))
            cells[row.name] = None if found is None else Cell(
                found.offset, found.array_stride, found.matrix_stride)
        else:  # a struct array: from its elements' first fields
            first = next(r for r in block.rows if r.path[:1] == row.path and len(r.path) == 2)
            zero = uniforms.get(f"{block.name}.{row.name}[0].{first.path[1]}")
            one = uniforms.get(f"{block.name}.{row.name}[1].{first.path[1]}")
            cells[row.name] = None if zero is None or one is None else Cell(
                zero.offset, one.offset - zero.offset, 0)
    return size, cells


def _gl_name(block: Block, row: Row) -> str:
    return f"{block.name}.{row.name}{'[0]' if row.array_length else ''}"


def _gl_reads(block: Block) -> list[str]:
    """A float from each member the shader's methods read (the frame blocks: all)."""
    if block.shader is None:
        instance = "camera" if block.kind == "camera" else "lights"
        return [f"float({instance}.{_first_scalar(row)})" for row in block.rows
                if not row.array_length]
    used = set(re.findall(r"\bmaterial\s*\.\s*(\w+)", block.shader.source.text))
    return [f"float(material.{_first_scalar(row)})" for row in block.rows if row.name in used]


def _first_scalar(row: Row) -> str:
    """`name[0]...` down to one scalar of a row of a given GLSL type."""
    base, _, _ = row.type.partition("[")
    path = ".".join(row.path) if len(row.path) == 1 else f"{row.path[0]}[0].{row.path[1]}"
    index = "[0]" if row.array_length else ""
    if base.startswith("mat"):
        return f"{path}{index}[0][0]"
    if "vec" in base or base == "color":
        return f"{path}{index}.x"
    return f"{path}{index}"
