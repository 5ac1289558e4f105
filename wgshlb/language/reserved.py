"""Names a .shlb author may not give to a property or function."""

from __future__ import annotations

import re
from functools import cache
from pathlib import Path

from wgshlb.glsl.templates import TEMPLATE_NAMES, template_text

_KEYWORDS_FILE = Path(__file__).with_name("glsl_keywords.txt")
GLSL_KEYWORDS = frozenset(
    word
    for line in _KEYWORDS_FILE.read_text().splitlines()
    if not line.startswith("#")
    for word in line.split()
)

_IDENTIFIER = re.compile(r"[A-Za-z_]\w*|[{}()]")
# Comments, preprocessor lines and the $placeholders of string.Template declare nothing.
_NOT_DECLARATIONS = re.compile(r"//[^\n]*|/\*.*?\*/|^\s*#[^\n]*|\$\w+", re.S | re.M)


def _declared_names(glsl: str) -> set[str]:
    """Global names a template declares: functions, globals, blocks and block members.

    naga puts the members of a uniform block in global scope even when the block has an
    instance name, so those are taken too; struct members and locals are not.
    """
    names: set[str] = set()
    braces = parens = 0
    in_uniform_block = False
    recent: list[str] = []  # the identifiers since the last brace or parenthesis
    for token in _IDENTIFIER.findall(_NOT_DECLARATIONS.sub(" ", glsl)):
        if token in "{}()":
            if token == "{" and braces == 0 and "uniform" in recent:
                in_uniform_block = True
            braces += {"{": 1, "}": -1}.get(token, 0)
            parens += {"(": 1, ")": -1}.get(token, 0)
            if braces == 0:
                in_uniform_block = False
            recent = []
        else:
            recent.append(token)
            if parens == 0 and (braces == 0 or (braces == 1 and in_uniform_block)):
                names.add(token)
    return names - GLSL_KEYWORDS


@cache
def template_declared_names() -> frozenset[str]:
    names: set[str] = set()
    for name in TEMPLATE_NAMES:
        names |= _declared_names(template_text(name))
    return frozenset(names - {"MainShader"})


def reserved_reason(name: str) -> str | None:
    """Why `name` cannot be a property or function name, or None when it can."""
    if name in GLSL_KEYWORDS:
        return f"'{name}' is a GLSL keyword"
    if name.startswith("gl_"):
        return f"'{name}' starts with 'gl_', reserved by GLSL"
    if "__" in name:
        return f"'{name}' contains '__', reserved by GLSL"
    if name.startswith("wgshlb_"):
        return f"'{name}' starts with 'wgshlb_', reserved for the generated code"
    if name in template_declared_names():
        return f"'{name}' is declared by the shader template"
    return None
