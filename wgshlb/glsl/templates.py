"""The GLSL template files in wgshlb/shaders/ and their two directives.

`//@include FILE` pastes another template; `//@insert NAME` marks where generated code
(the material block, the user's methods...) goes.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path

SHADERS_DIR = Path(__file__).resolve().parent.parent / "shaders"

# Every template whose global names a user's code shares a scope with.
TEMPLATE_NAMES = (
    "frame_blocks.glsl",
    "material_block.glsl",
    "fragment_inputs.glsl",
    "lighting.glsl",
    "fragment.glsl",
)

_DIRECTIVE = re.compile(r"^//@(include|insert) (\w[\w.]*)\n", re.M)


@cache
def template_text(name: str) -> str:
    return (SHADERS_DIR / name).read_text(encoding="utf-8")


@dataclass(frozen=True)
class TemplatePart:
    text: str  # the template's text, or the insert's name
    template: str
    line: int  # first line of `text` in `template`
    is_insert: bool = False


def template_parts(name: str) -> Iterator[TemplatePart]:
    """The template's text runs and insert points, with includes expanded."""
    text = template_text(name)
    position, line = 0, 1
    for match in _DIRECTIVE.finditer(text):
        chunk = text[position : match.start()]
        if chunk:
            yield TemplatePart(chunk, name, line)
        line += chunk.count("\n") + 1
        kind, argument = match.groups()
        if kind == "include":
            yield from template_parts(argument)
        else:
            yield TemplatePart(argument, name, line - 1, is_insert=True)
        position = match.end()
    if text[position:]:
        yield TemplatePart(text[position:], name, line)


def expand(name: str) -> str:
    """A template with its includes pasted in (for stages without inserts)."""
    return "".join(part.text for part in template_parts(name) if not part.is_insert)
