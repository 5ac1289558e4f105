"""`wgshlb layout FILE --compare`: one row per member of a block, one column per layout
source (the Python engine under three rules, glslang for Vulkan, naga as it reads, the
OpenGL driver under three declared layouts), differences from `wgshlb-std140` marked.
A source that cannot run here is a column that says `missing` and why.

The GL columns are the driver's answers under `#version 450 core`; the same block is
linked under `#version 400 core` (the seed's version) too, and `gl_400_core` says for
each GL column whether the driver laid it out the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from wgshlb.compare import oracles
from wgshlb.compare.blocks import Block, Cell, wgshlb_columns

COLUMNS = ("wgshlb-std140", "wgshlb-std430", "wgshlb-scalar", "glslang-vulkan", "naga",
           "gl-std140", "gl-shared", "gl-packed")
REFERENCE = "wgshlb-std140"
# Why the oracles are not asked about a block without members: the shader declares none
# (an empty uniform block is not valid GLSL), so there is nothing to compile.
NO_BLOCK = ("not asked: no material block (no property of the shader is stored in one; "
            "textures are bound apart), and an empty uniform block is not valid GLSL")


@dataclass
class LayoutComparison:
    name: str  # the shader's name (or the frame block's)
    block: Block
    sizes: dict[str, int | None] = field(default_factory=dict)
    cells: dict[str, dict[str, Cell | None]] = field(default_factory=dict)  # column -> row
    missing: dict[str, str] = field(default_factory=dict)
    gl_400_core: dict[str, str | list[str]] = field(default_factory=dict)

    def differs(self, row: str) -> list[str]:
        reference = self.cells[REFERENCE][row]
        return [c for c in COLUMNS if c in self.cells and c != REFERENCE
                and (self.cells[c].get(row) is None or not reference.agrees(self.cells[c][row]))]

    def as_json(self) -> dict:
        return {
            "name": self.name, "block": self.block.kind, "sizes": dict(self.sizes),
            "members": [{"name": row.name, "type": row.type,
                         "columns": {c: (None if c not in self.cells or self.cells[c].get(
                             row.name) is None else self.cells[c][row.name].as_json())
                                     for c in COLUMNS},
                         "differs": self.differs(row.name)} for row in self.block.rows],
            "missing": dict(self.missing),
            "gl_400_core": dict(self.gl_400_core),
        }


def compare_layouts(name: str, block: Block, device: object | None = None) -> LayoutComparison:
    """Ask every source; `device` is the wgpu device for the naga probe (made if None)."""
    result = LayoutComparison(name, block)
    for column, (size, cells) in wgshlb_columns(block).items():
        _put(result, column, lambda size=size, cells=cells: (size, cells))
    if not block.rows:
        for column in COLUMNS:
            if column not in result.cells:
                _put(result, column, lambda: (None, NO_BLOCK))
        return result
    _put(result, "glslang-vulkan", lambda: oracles.glslang_vulkan(block))
    _put(result, "naga", lambda: oracles.naga(block, device))
    for rules in oracles.GL_RULES:
        column = f"gl-{rules}"
        _put(result, column, lambda rules=rules: oracles.gl_driver(block, rules, "450"))
        if column in result.missing:
            continue
        try:
            _, older = oracles.gl_driver(block, rules, "400")
        except oracles.OracleMissing as error:
            result.gl_400_core[column] = f"missing: {error}"
            continue
        changed = [row.name for row in block.rows
                   if older.get(row.name) != result.cells[column].get(row.name)]
        result.gl_400_core[column] = changed or "same"
    return result


def _put(result: LayoutComparison, column: str, ask) -> None:  # noqa: ANN001
    try:
        size, cells = ask()
    except oracles.OracleMissing as error:
        result.missing[column] = str(error)
        result.sizes[column] = None
        return
    if isinstance(cells, str):  # a source that says why it has no answer for this block
        result.missing[column] = cells
        result.sizes[column] = None
        return
    result.sizes[column] = size
    result.cells[column] = cells


def _cell_text(cell: Cell | None) -> str:
    if cell is None:
        return "dropped"
    text = str(cell.offset)
    if cell.array_stride is None:
        text += " a?"
    elif cell.array_stride:
        text += f" a{cell.array_stride}"
    if cell.matrix_stride:
        text += f" m{cell.matrix_stride}"
    return text


def comparison_text(result: LayoutComparison) -> str:
    """The table: `offset aARRAY_STRIDE mMATRIX_STRIDE`, `*` where a column differs from
    wgshlb-std140, `dropped` where the driver has no such uniform, `a?` where a source
    cannot see a stride (naga reading a one-element array)."""
    shown = [c for c in COLUMNS if c in result.cells]
    width = max([len(r.name) + len(r.type) + 1 for r in result.block.rows] + [12])
    widths = {c: max(len(c), 12) for c in shown}
    title = f"{result.block.kind} block ({result.block.name})" if result.block.rows \
        else f"no {result.block.kind} block"
    lines = [f"{result.name}: {title}",
             f"{'member':<{width}}  " + "  ".join(f"{c:>{widths[c]}}" for c in shown)]
    for row in result.block.rows:
        differs = set(result.differs(row.name))
        cells = [(_cell_text(result.cells[c].get(row.name)) + ("*" if c in differs else " "))
                 for c in shown]
        lines.append(f"{row.type + ' ' + row.name:<{width}}  " +
                     "  ".join(f"{text:>{widths[c]}}" for c, text in zip(shown, cells,
                                                                          strict=True)))
    lines.append(f"{'size':<{width}}  " + "  ".join(
        f"{'-' if result.sizes.get(c) is None else result.sizes[c]:>{widths[c]}} "
        for c in shown))
    by_reason: dict[str, list[str]] = {}  # one line for the columns missing for one reason
    for column, reason in result.missing.items():
        by_reason.setdefault(reason, []).append(column)
    for reason, columns in by_reason.items():
        lines.append(f"{', '.join(columns)}: missing: {reason}")
    for column, verdict in result.gl_400_core.items():
        said = verdict if isinstance(verdict, str) else "differs at " + ", ".join(verdict)
        lines.append(f"{column} under #version 400 core: {said}")
    lines.append("* differs from wgshlb-std140; aN array stride, mN matrix stride, a? not seen")
    return "\n".join(lines)
