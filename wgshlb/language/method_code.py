"""A function body read as GLSL tokens, with its scopes: which property names it reads bare
(without `material.`), and what each `return` returns. Comments, strings and preprocessor
lines are skipped; offsets are the source file's."""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

from wgshlb.diagnostics import SourceFile
from wgshlb.language.expression_types import Token, expression_type, is_type_name
from wgshlb.language.model import Function, Parameter, Shader

_TOKEN = re.compile(r"""
    (?P<skip>//[^\n]*|/\*.*?(?:\*/|\Z)|"[^"\n]*"?|^[ \t]*\#[^\n]*)
  | (?P<number>(?:\d+\.\d*|\.\d+)(?:[eE][+-]?\d+)?[fFlL]?|\d+[eE][+-]?\d+[fFlL]?
               |0[xX][0-9a-fA-F]+[uU]?|\d+[uU]?)
  | (?P<name>[A-Za-z_]\w*)
  | (?P<op><<=|>>=|\+\+|--|<<|>>|<=|>=|==|!=|&&|\|\||\^\^|[-+*/%&|^]=|\S)
""", re.X | re.S | re.M)
# Words after which a name is an expression, not a declared variable (`return Diffuse`).
_STATEMENT_WORDS = frozenset({"return", "else", "do", "case", "default", "if", "while", "for",
                              "switch", "break", "continue", "discard"})


def signature_type(type_name: str, array_length: int = 0) -> str:
    """The GLSL type of a signature's `type_name` (`color` is rewritten to vec4 there)."""
    base = "vec4" if type_name == "color" else type_name
    return f"{base}[{array_length}]" if array_length else base


@dataclass(frozen=True)
class Return:
    offset: int  # of the `return` keyword
    type: str | None  # of its value; "void" for `return;`, None where it cannot be told


@dataclass
class MethodCode:
    """What the checker reads from one function's body."""

    bare_uses: list[Token] = field(default_factory=list)  # property names read bare
    returns: list[Return] = field(default_factory=list)


def _parameter_scope(parameters: tuple[Parameter, ...]) -> dict[str, str | None]:
    return {p.name: signature_type(p.type_name, p.array_length) for p in parameters if p.name}


@dataclass
class _Walk:
    """The scopes met so far: one dict (name -> type, None when not one the typer knows)
    per open brace, the parameters' outermost."""

    scopes: list[dict[str, str | None]]
    declaring: tuple[int, str | None] | None = None  # (bracket depth, type) of `T a, b;`
    depth: int = 0  # of ( and [

    def lookup(self, name: str) -> str | None:
        return next((scope[name] for scope in reversed(self.scopes) if name in scope), None)

    def declared(self, name: str) -> bool:
        return any(name in scope for scope in self.scopes)


class _Tokens:
    """A body's tokens read once, front to back, by index: only those from two before the
    current one to the furthest looked at are kept (a 1 MB body is some 250,000 tokens)."""

    def __init__(self, text: str, start: int, end: int) -> None:
        self._source = (Token(m.lastgroup or "op", m[0], m.start())
                        for m in _TOKEN.finditer(text, start, end) if m.lastgroup != "skip")
        self._kept: list[Token] = []
        self._first = 0  # the index of _kept[0]

    def get(self, index: int) -> Token | None:
        """Token `index`, or None past the end (or before what is kept)."""
        while index - self._first >= len(self._kept):
            token = next(self._source, None)
            if token is None:
                return None
            self._kept.append(token)
        return self._kept[index - self._first] if index >= self._first else None

    def text(self, index: int) -> str:
        token = self.get(index)
        return token.text if token is not None else ""

    def forget_before(self, index: int) -> None:
        drop = max(index - self._first, 0)
        if drop > 64:  # in batches: deleting a list's head moves the rest
            del self._kept[:drop]
            self._first += drop


def _declared_type(body: _Tokens, index: int, walk: _Walk) -> tuple[bool, str | None]:
    """Whether the name at `index` is being declared here, and its type if so: after a
    type (`vec3 N`, `Light l`: two names in a row are a declaration in GLSL), or after a
    comma of a declaration (`float a = 1.0, b`)."""
    previous = body.get(index - 1)
    if previous is not None and previous.kind == "name" and body.text(index - 2) != "." \
            and previous.text not in _STATEMENT_WORDS:
        if not is_type_name(previous.text):
            return True, None
        size = body.get(index + 2)
        if body.text(index + 1) == "[" and body.text(index + 3) == "]" \
                and size is not None and size.kind == "number":
            return True, f"{previous.text}[{size.text}]"
        return True, previous.text
    if previous is not None and previous.text == "," and walk.declaring is not None \
            and walk.declaring[0] == walk.depth:
        return True, walk.declaring[1]
    return False, None


def _statement(body: _Tokens, start: int) -> list[Token]:
    """The tokens from `start` to the `;` ending the statement (or its block's end)."""
    found: list[Token] = []
    depth = 0
    for index in itertools.count(start):
        token = body.get(index)
        if token is None:
            break
        if token.text in ("(", "[", "{"):
            depth += 1
        elif token.text in (")", "]", "}"):
            depth -= 1
        if (token.text == ";" and depth == 0) or depth < 0:
            break
        found.append(token)
    return found


def read_function(source: SourceFile, function: Function, properties: Mapping[str, str],
                  functions: Mapping[str, str]) -> MethodCode:
    """The bare reads of `properties` (name -> GLSL type as method code reads it) in the
    body of `function`, and its returns typed where possible (`functions`: the shader's
    functions' return types). A local or parameter of a property's name shadows it."""
    body = _Tokens(source.text, function.body_offset, function.end)
    walk = _Walk([_parameter_scope(function.parameters)])
    code = MethodCode()
    for index in itertools.count():
        token = body.get(index)
        if token is None:
            break
        body.forget_before(index - 2)
        text = token.text
        if text in ("{", "}"):
            if text == "{":
                walk.scopes.append({})
            elif len(walk.scopes) > 1:
                walk.scopes.pop()
            walk.declaring = None
        elif text in ("(", "["):
            walk.depth += 1
        elif text in (")", "]"):
            walk.depth -= 1
        elif text == ";" and walk.declaring is not None and walk.declaring[0] == walk.depth:
            walk.declaring = None
        elif text == "return":
            value = _statement(body, index + 1)
            code.returns.append(Return(token.offset, expression_type(
                value, walk.lookup, properties, functions) if value else "void"))
        elif token.kind == "name":
            _name(body, index, token, walk, code, properties)
    return code


def _name(body: _Tokens, index: int, token: Token, walk: _Walk, code: MethodCode,
          properties: Mapping[str, str]) -> None:
    """A name: a declaration (into the innermost scope), or maybe a bare property read."""
    declaring, declared_type = _declared_type(body, index, walk)
    if declaring:
        walk.scopes[-1][token.text] = declared_type
        walk.declaring = (walk.depth, declared_type)
        return
    if token.text in properties and body.text(index - 1) != "." \
            and body.text(index + 1) != "(" and not walk.declared(token.text):
        code.bare_uses.append(token)


def function_reads(source: SourceFile, functions: tuple[Function, ...],
                   properties: Mapping[str, str]) -> Iterator[tuple[Function, MethodCode]]:
    """`read_function` of each of a shader's functions."""
    returns = {f.name: signature_type(f.return_type) for f in functions}
    for function in functions:
        yield function, read_function(source, function, properties, returns)


def shader_reads(shader: Shader) -> Iterator[tuple[Function, MethodCode]]:
    """`function_reads` of a checked shader's functions, over all its properties."""
    properties = {p.name: p.type.glsl for p in shader.properties}
    properties.update((t.name, t.type.name) for t in shader.textures)
    return function_reads(shader.source, shader.functions, properties)
