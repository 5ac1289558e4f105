"""Printing Shader models back as .shlb text.

The output parses back to the same model (names, types, defaults, ranges and function
texts); only positions, comments outside method bodies and the split of properties and
functions over several blocks are not kept. Defaults and range bounds are printed from
their expression trees, so `{1.0 / 2}` stays `{1.0 / 2}` and a bound naming another
property stays symbolic. Function definitions are copied verbatim from the source.
"""

from __future__ import annotations

from collections.abc import Iterable

from wgshlb.language.model import Property, Range, Shader, TextureProperty, expr_source

_INDENT = "    "


def _range_source(prop_range: Range | None) -> str | None:
    """`(min, max)`, or None for no range or a color's implicit 0..1."""
    if prop_range is None or prop_range.implicit:
        return None
    return f"({expr_source(prop_range.min.expr)}, {expr_source(prop_range.max.expr)})"


def format_property(prop: Property | TextureProperty) -> str:
    """One declaration: `TYPE NAME[N] {default exprs} (min, max)`, omitted parts left out."""
    parts = [prop.type.shlb, prop.name]
    if isinstance(prop, Property) and prop.type.array_length:
        parts = [prop.type.element.name, f"{prop.name}[{prop.type.array_length}]"]
    if prop.default_exprs is not None:
        parts.append("{" + ", ".join(expr_source(e) for e in prop.default_exprs) + "}")
    if isinstance(prop, TextureProperty):
        return " ".join(parts)
    bounds = _range_source(prop.range)
    if bounds is not None:
        parts.append(bounds)
    return " ".join(parts)


def format_shader(shader: Shader) -> str:
    """The shader as .shlb text: one Property block, then one Method block per function."""
    lines = [f"Shader {shader.name}", "{"]
    declarations = shader.declarations()
    if declarations:
        lines += [f"{_INDENT}Property", f"{_INDENT}{{"]
        lines += [f"{_INDENT * 2}{format_property(p)}" for p in declarations]
        lines.append(f"{_INDENT}}}")
    for function in shader.functions:
        # Verbatim: the first line is re-indented, the rest keeps its original indentation.
        lines += [f"{_INDENT}Method", f"{_INDENT}{{"]
        lines.append(f"{_INDENT * 2}{function.source_text(shader.source)}")
        lines.append(f"{_INDENT}}}")
    lines.append("}")
    return "\n".join(lines) + "\n"


def format_library(shaders: Iterable[Shader]) -> str:
    """Several shaders as one .shlb file, separated by blank lines."""
    return "\n".join(format_shader(shader) for shader in shaders)
