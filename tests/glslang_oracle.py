"""glslang as an oracle for block layouts: what offsets and strides does it decorate?

Blocks are declared in a GLSL 450 fragment shader, compiled to Vulkan SPIR-V with
`glslangValidator -V` and disassembled with `spirv-dis`; the `Offset`, `MatrixStride` and
`ArrayStride` decorations are read back per member. Many blocks, of any rules, go into one
shader so a whole batch costs one compile:

- std140: `layout(std140, set = 0, binding = N) uniform BN { ... } bN;`
- std430: `layout(std430, set = 0, binding = N) readonly buffer BN { ... } bN;`
- scalar: `layout(scalar, set = 0, binding = N) uniform BN { ... } bN;` under
  `#extension GL_EXT_scalar_block_layout : require`; glslangValidator needs nothing more
  (`--scalar-block-layout` is a spirv-val option, for validating the result).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

RULES = ("std140", "std430", "scalar")

# (glsl_type, name, array_length); array_length 0 means not an array.
Member = tuple[str, str, int]

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_VECTOR = re.compile(r"[iub]?vec[234]")
_MATRIX = re.compile(r"mat[234](x[234])?")
_SCALARS = ("float", "int", "uint", "bool")

# Lines of `spirv-dis --raw-id` output, found in the whole text at once (fast).
_NAME = re.compile(r'OpName (%\d+) "([^"]*)"$', re.MULTILINE)
_MEMBER_NAME = re.compile(r'OpMemberName (%\d+) (\d+) "([^"]*)"$', re.MULTILINE)
_MEMBER_DECORATE = re.compile(
    r"OpMemberDecorate (%\d+) (\d+) (Offset|MatrixStride) (\d+)$", re.MULTILINE
)
_ARRAY_STRIDE = re.compile(r"OpDecorate (%\d+) ArrayStride (\d+)$", re.MULTILINE)
_STRUCT = re.compile(r"(%\d+) = OpTypeStruct((?: %\d+)*)$", re.MULTILINE)


class GlslangError(RuntimeError):
    """glslangValidator or spirv-dis refused the generated shader."""


@dataclass(frozen=True)
class GlslangMember:
    """One block member as glslang decorates it."""

    offset: int
    array_stride: int  # 0 when not an array
    matrix_stride: int  # 0 when not a matrix (or an array of them)


def missing_tools() -> str | None:
    """Why the oracle cannot run here, or None when it can."""
    if shutil.which("glslangValidator") is None:
        return "glslangValidator not found: install glslang-tools"
    if shutil.which("spirv-dis") is None:
        return "spirv-dis not found: install spirv-tools"
    return None


def _check_member(glsl_type: str, name: str, array_length: int) -> None:
    known = glsl_type in _SCALARS or _VECTOR.fullmatch(glsl_type) or _MATRIX.fullmatch(glsl_type)
    if not known:
        raise ValueError(f"unsupported GLSL type '{glsl_type}'")
    if not _IDENTIFIER.fullmatch(name):
        raise ValueError(f"member name '{name}' is not an identifier")
    if array_length < 0:
        raise ValueError(f"negative array length {array_length} for '{name}'")


def _read_expression(instance: str, member: Member) -> str:
    """A float expression reading (one component of) `member`, so the block is used."""
    glsl_type, name, array_length = member
    expr = f"{instance}.{name}" + ("[0]" if array_length else "")
    if _MATRIX.fullmatch(glsl_type):
        expr += "[0][0]"
    elif _VECTOR.fullmatch(glsl_type):
        expr += ".x"
    return f"float({expr})"


def shader_source(blocks: Sequence[tuple[Sequence[Member], str]]) -> str:
    """The fragment shader declaring block `Bi` (instance `bi`) for each (members, rules)."""
    lines = ["#version 450"]
    if any(rules == "scalar" for _, rules in blocks):
        lines.append("#extension GL_EXT_scalar_block_layout : require")
    lines.append("layout(location = 0) out vec4 out_color;")
    reads: list[str] = []
    for index, (members, rules) in enumerate(blocks):
        if rules not in RULES:
            raise ValueError(f"unknown rules '{rules}'; choose one of {', '.join(RULES)}")
        if not members:
            raise ValueError(f"block {index} has no members")
        names = [name for _, name, _ in members]
        if len(set(names)) != len(names):
            raise ValueError(f"block {index} has duplicate member names: {names}")
        storage = "readonly buffer" if rules == "std430" else "uniform"
        lines.append(f"layout({rules}, set = 0, binding = {index}) {storage} B{index} {{")
        for glsl_type, name, array_length in members:
            _check_member(glsl_type, name, array_length)
            suffix = f"[{array_length}]" if array_length else ""
            lines.append(f"    {glsl_type} {name}{suffix};")
        lines.append(f"}} b{index};")
        reads.append(_read_expression(f"b{index}", members[0]))
    lines.append("void main() {")
    lines.append("    float total = 0.0;")
    lines.extend(f"    total += {read};" for read in reads)
    lines.append("    out_color = vec4(total);")
    lines.append("}")
    return "\n".join(lines) + "\n"


def _run(command: list[str], what: str) -> str:
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise GlslangError(f"{what} failed ({result.returncode}):\n{result.stdout}{result.stderr}")
    return result.stdout


_compiles = 0


def compile_count() -> int:
    """How many shaders this module has compiled so far."""
    return _compiles


def compile_to_disassembly(source: str, stage: str = "frag") -> str:
    """`spirv-dis --raw-id` of the Vulkan SPIR-V glslang makes of a shader stage."""
    global _compiles
    _compiles += 1
    with tempfile.TemporaryDirectory(prefix="glslang-oracle-") as folder:
        frag = Path(folder) / f"blocks.{stage}"
        spv = Path(folder) / "blocks.spv"
        frag.write_text(source)
        try:
            _run(["glslangValidator", "-V", "-S", stage, str(frag), "-o", str(spv)],
                 "glslangValidator")
        except GlslangError as error:
            raise GlslangError(f"{error}\n--- shader ---\n{source}") from None
        return _run(["spirv-dis", "--raw-id", str(spv)], "spirv-dis")


@dataclass(frozen=True)
class Disassembly:
    """The names, decorations and struct types of one `spirv-dis --raw-id` text."""

    struct_ids: dict[str, list[str]]  # name -> result ids (a local copy of a block
    #                                    struct is another, undecorated type)
    member_names: dict[str, dict[int, str]]
    member_decorations: dict[tuple[str, int], dict[str, int]]
    array_strides: dict[str, int]
    struct_members: dict[str, list[str]]

    @classmethod
    def parse(cls, text: str) -> Disassembly:
        struct_ids: dict[str, list[str]] = {}
        for match in _NAME.finditer(text):
            struct_ids.setdefault(match[2], []).append(match[1])
        member_names: dict[str, dict[int, str]] = {}
        for match in _MEMBER_NAME.finditer(text):
            member_names.setdefault(match[1], {})[int(match[2])] = match[3]
        member_decorations: dict[tuple[str, int], dict[str, int]] = {}
        for match in _MEMBER_DECORATE.finditer(text):
            member_decorations.setdefault((match[1], int(match[2])), {})[match[3]] = int(match[4])
        return cls(
            struct_ids, member_names, member_decorations,
            {match[1]: int(match[2]) for match in _ARRAY_STRIDE.finditer(text)},
            {match[1]: match[2].split() for match in _STRUCT.finditer(text)},
        )

    def struct_layout(self, name: str) -> dict[str, GlslangMember]:
        """Each member of struct or block `name`, by member name, in declaration order."""
        laid_out = [i for i in self.struct_ids.get(name, [])
                    if i in self.struct_members and (i, 0) in self.member_decorations]
        if not laid_out:
            raise GlslangError(f"struct {name} with offsets is missing from the SPIR-V")
        struct = laid_out[0]
        names = self.member_names.get(struct, {})
        layout: dict[str, GlslangMember] = {}
        for position, member_type in enumerate(self.struct_members[struct]):
            decorations = self.member_decorations.get((struct, position), {})
            if "Offset" not in decorations:
                raise GlslangError(f"{name} member {position} has no Offset")
            layout[names.get(position, str(position))] = GlslangMember(
                offset=decorations["Offset"],
                array_stride=self.array_strides.get(member_type, 0),
                matrix_stride=decorations.get("MatrixStride", 0),
            )
        return layout


def parse_disassembly(
    disassembly: str, blocks: Sequence[tuple[Sequence[Member], str]]
) -> list[dict[str, GlslangMember]]:
    """Per block `Bi`, its members' decorations, keyed by member name."""
    parsed = Disassembly.parse(disassembly)
    layouts: list[dict[str, GlslangMember]] = []
    for index, (members, _) in enumerate(blocks):
        layout = parsed.struct_layout(f"B{index}")
        expected = [name for _, name, _ in members]
        if list(layout) != expected:
            raise GlslangError(f"B{index} has members {list(layout)}, expected {expected}")
        layouts.append(layout)
    return layouts


_BlockKey = tuple[tuple[Member, ...], str]
_CACHE: dict[_BlockKey, dict[str, GlslangMember]] = {}
_CACHE_LIMIT = 200_000


def glslang_layouts(
    blocks: Sequence[tuple[Sequence[Member], str]],
) -> list[dict[str, GlslangMember]]:
    """glslang's layout of each (members, rules) block.

    The blocks not seen before are compiled together in one shader; results are cached,
    so checking a batch again with one block changed compiles only that block.
    """
    keys = [(tuple(members), rules) for members, rules in blocks]
    new = list(dict.fromkeys(key for key in keys if key not in _CACHE))
    if new:
        if len(_CACHE) + len(new) > _CACHE_LIMIT:
            _CACHE.clear()
        source = shader_source(new)
        for key, layout in zip(new, parse_disassembly(compile_to_disassembly(source), new),
                               strict=True):
            _CACHE[key] = layout
    return [dict(_CACHE[key]) for key in keys]


def glslang_layout(members: Sequence[Member], rules: str) -> dict[str, GlslangMember]:
    """glslang's offset, array stride and matrix stride for each member of one block."""
    return glslang_layouts([(members, rules)])[0]
