"""The global names a piece of GLSL declares: what a user's code, pasted after it, may not
declare again."""

from __future__ import annotations

import re

from wgshlb.language.reserved import GLSL_KEYWORDS

_IDENTIFIER = re.compile(r"[A-Za-z_]\w*|[{}()]")
# Comments and other preprocessor lines declare nothing; a macro takes its name.
_NOT_DECLARATIONS = re.compile(r"//[^\n]*|/\*.*?\*/|^\s*#[^\n]*", re.S | re.M)
_MACRO = re.compile(r"^\s*#\s*define\s+([A-Za-z_]\w*)", re.M)
_FUNCTION_MACRO = re.compile(r"^\s*#\s*define\s+([A-Za-z_]\w*)\(", re.M)


def declared_names(glsl: str) -> frozenset[str]:
    """Global names `glsl` declares: functions, globals, blocks and block members, and
    macros (the ray tracer defines gPosition as one).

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
    names.update(_MACRO.findall(glsl))
    return frozenset(names - GLSL_KEYWORDS)


def function_macros(glsl: str) -> frozenset[str]:
    """The function-like macros `glsl` defines (the ray tracer's `texture`): expanded only
    where the name is followed by '(', so they take a function's name, not a member's."""
    return frozenset(_FUNCTION_MACRO.findall(glsl))
