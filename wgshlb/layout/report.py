"""What `wgshlb layout` prints of a material block's layout: the JSON shape and the table
(README, "Command line"). The texture bindings beside the block are the target's: it
passes where each texture is bound, as `slots`, since the layout knows no target."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from wgshlb.language.model import Shader, TextureProperty
from wgshlb.layout.block import BlockLayout, MemberLayout


class TextureSlots(Protocol):
    """Where a texture property is bound (glsl/targets.py's TextureSlots)."""

    @property
    def group(self) -> int | None: ...
    @property
    def binding(self) -> int: ...
    @property
    def sampler_binding(self) -> int | None: ...


# A texture property's declaration index -> where the target binds it.
SlotsOf = Callable[[int], TextureSlots]


def _default_json(member: MemberLayout) -> list[float | int]:
    return list(member.prop.default)


def _range_json(member: MemberLayout) -> list[float | str] | None:
    prop_range = member.prop.range
    return None if prop_range is None else [prop_range.min.as_json(), prop_range.max.as_json()]


def _texture_default(prop: TextureProperty) -> str | list[float]:
    return prop.file if prop.file is not None else list(prop.color)


def _textures_json(shader: Shader, slots: SlotsOf) -> list[dict]:
    """The texture bindings, beside the block: no offsets, they are not in it."""
    rows = []
    for index, prop in enumerate(shader.textures):
        bound = slots(index)
        rows.append({"name": prop.name, "type": prop.type.shlb, "group": bound.group,
                     "binding": bound.binding, "sampler_binding": bound.sampler_binding,
                     "default": _texture_default(prop)})
    return rows


def layout_json(shader: Shader, layout: BlockLayout, slots: SlotsOf) -> dict:
    """The block's members; a shader with texture properties also lists them, as
    bindings (they are not in the block), under "textures"."""
    shown = {
        "name": shader.name,
        "rules": layout.rules,
        "size": layout.size,
        "members": [
            {
                "name": m.name, "type": m.type.shlb, "glsl_type": m.glsl_type,
                "offset": m.offset, "size": m.size, "align": m.align,
                "array_stride": m.array_stride, "matrix_stride": m.matrix_stride,
                "default": _default_json(m), "range": _range_json(m),
            }
            for m in layout.members
        ],
    }
    if shader.textures:
        shown["textures"] = _textures_json(shader, slots)
    return shown


def _format_number(value: float | int | str) -> str:
    return value if isinstance(value, str) else f"{value:g}"


def _or_dash(value: int | None) -> int | str:
    return "-" if value is None else value


def _table(rows: list[tuple[str, ...]]) -> list[str]:
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    return ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
            for row in rows]


def layout_table(shader: Shader, layout: BlockLayout, slots: SlotsOf, target_name: str) -> str:
    """The block as a table, one row per member, then its texture bindings (as bound by
    the target named `target_name`) if it has any."""
    header = ("name", "type", "glsl type", "offset", "size", "align", "array stride",
              "matrix stride", "default", "range")
    rows = [header]
    for m in layout.members:
        prop_range = _range_json(m)
        rows.append((
            m.name, m.type.shlb, m.glsl_type, str(m.offset), str(m.size), str(m.align),
            str(m.array_stride or "-"), str(m.matrix_stride or "-"),
            " ".join(_format_number(v) for v in _default_json(m)),
            "-" if prop_range is None else " .. ".join(_format_number(v) for v in prop_range),
        ))
    lines = [f"Shader {shader.name} ({layout.rules}): material block of {layout.size} bytes",
             *_table(rows)]
    textures = _textures_json(shader, slots)
    if textures:
        lines.append(f"textures (bound beside the block, target {target_name}):")
        texture_rows = [("name", "type", "group", "binding", "sampler binding", "default")]
        texture_rows += [(t["name"], t["type"], str(_or_dash(t["group"])), str(t["binding"]),
                          str(_or_dash(t["sampler_binding"])),
                          " ".join(_format_number(v) for v in t["default"])
                          if isinstance(t["default"], list) else t["default"])
                         for t in textures]
        lines += _table(texture_rows)
    return "\n".join(lines)
