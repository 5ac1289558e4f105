"""The GLSL template files in wgshlb/shaders/, their two directives and their values.

`//@include FILE` pastes another template; `//@insert NAME` marks where generated code
(the material block's members, the user's methods...) goes. `$name` is a value the target
fills in (a binding, the light count, the vertex inputs: `Target.template_values`), so no
template writes a number of the binding contract itself.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path

SHADERS_DIR = Path(__file__).resolve().parent.parent / "shaders"

FRAGMENT_TEMPLATE = "fragment.glsl"
MATERIAL_TEMPLATE = "material_block.glsl"  # inserted into the fragment stage per shader
MATERIAL_ARRAY_TEMPLATE = "material_array.glsl"  # the same, for batched materials
VERTEX_TEMPLATE = "vertex.glsl"
TRACE_RAYS_TEMPLATE = "trace_rays.glsl"  # the ray tracer's kernel: rays to hits
TRACE_SHADE_TEMPLATE = "trace_shade.glsl"  # its per-material kernel: hits to colors

_DIRECTIVE = re.compile(r"^//@(include|insert) (\w[\w.]*)\n", re.M)
_PLACEHOLDER = re.compile(r"\$(\w+)")


class TemplateError(KeyError):
    """A template names a value the target does not define."""


@cache
def template_text(name: str) -> str:
    return (SHADERS_DIR / name).read_text(encoding="utf-8")


@dataclass(frozen=True)
class TemplatePart:
    text: str  # the template's text, a value filled in, or the insert's name
    template: str
    line: int  # line of `text`'s first character in `template`
    kind: str = "text"  # "text" | "value" (a $name filled in) | "insert"


def _filled(chunk: str, name: str, line: int, values: Mapping[str, str],
            ) -> Iterator[TemplatePart]:
    """A run of template text with its `$name`s filled in, each value its own part."""
    position = 0
    for match in _PLACEHOLDER.finditer(chunk):
        if match.start() > position:
            yield TemplatePart(chunk[position : match.start()], name, line)
        line += chunk.count("\n", position, match.start())
        if match[1] not in values:
            raise TemplateError(f"{name}:{line} names ${match[1]}, which has no value")
        yield TemplatePart(values[match[1]], name, line, "value")
        position = match.end()
    if chunk[position:]:
        yield TemplatePart(chunk[position:], name, line)


def template_parts(name: str, values: Mapping[str, str]) -> Iterator[TemplatePart]:
    """The template's text runs, values and insert points, with includes expanded."""
    text = template_text(name)
    position, line = 0, 1
    for match in _DIRECTIVE.finditer(text):
        chunk = text[position : match.start()]
        yield from _filled(chunk, name, line, values)
        line += chunk.count("\n") + 1
        kind, argument = match.groups()
        if kind == "include":
            yield from template_parts(argument, values)
        else:
            yield TemplatePart(argument, name, line - 1, "insert")
        position = match.end()
    yield from _filled(text[position:], name, line, values)


def expand(name: str, values: Mapping[str, str]) -> str:
    """A template with its includes pasted in and its values filled, inserts left out."""
    return "".join(part.text for part in template_parts(name, values) if part.kind != "insert")
