"""Lark parse of .shlb text into declarations, with every syntax error as a Diagnostic."""

from __future__ import annotations

import re
import string
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from lark import Lark, Token, Tree
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from wgshlb.diagnostics import Diagnostic, SourceFile, at
from wgshlb.language.model import (
    Binary,
    Call,
    Expr,
    Function,
    Negate,
    Number,
    Parameter,
    Reference,
    Text,
)


@dataclass
class PropertyDecl:
    type_name: str
    type_offset: int
    name: str
    name_offset: int
    array_length: int | None  # None: not an array; the literal as written otherwise
    array_offset: int
    initializer: list[Expr] | None
    initializer_offset: int
    range: list[Expr] | None
    range_offset: int


@dataclass
class ShaderDecl:
    name: str
    offset: int
    name_offset: int
    properties: list[PropertyDecl]
    functions: list[Function]


# What a user reads in "expected ..." instead of lark's terminal names.
_TERMINAL_WORDS = {
    "NAME": "a name",
    "INT": "a number",
    "FLOAT": "a number",
    "SHADER": "'Shader'",
    "PROPERTY": "'Property'",
    "METHOD": "'Method'",
    "SUM_OP": "'+' or '-'",
    "MUL_OP": "an operator",
    "STRING": "a string",
    "_BODY_TEXT": "GLSL code",
    "$END": "end of file",
}


_MAX_SYNTAX_ERRORS = 20
_OUTSIDE_SHADERS = {"SHADER", "$END"}
_SHADER_LINE = re.compile(r"^[ \t]*Shader\b", re.M)
# Characters a token outside method bodies can begin with.
_TOKEN_STARTS = frozenset('{}()[],+-*/%._"' + string.ascii_letters + string.digits)
# As the grammar's COMMENT: a lazy single-character repeat, constant memory in re.
_COMMENT = re.compile(r"//[^\n]*|/\*[\s\S]*?\*/")


class _Blanks(dict):
    """A str.translate table: newlines stay, every other character becomes a space."""

    def __missing__(self, key: int) -> str:
        return " "


_BLANKS = _Blanks({ord("\n"): "\n"})
_BLANK_CHUNK = 1 << 16


def _blank(text: str, start: int, end: int) -> str:
    """text[start:end] with every character but newlines a space, so offsets and lines
    stay valid. In chunks: re.sub kept a list entry a character (some 50 MB for a 5 MB
    comment), and translate widens non-ASCII text to 4 bytes a character."""
    return "".join(text[i:min(i + _BLANK_CHUNK, end)].translate(_BLANKS)
                   for i in range(start, end, _BLANK_CHUNK))


@cache
def _lark() -> Lark:
    grammar = (Path(__file__).with_name("shlb.lark")).read_text()
    return Lark(grammar, parser="lalr", propagate_positions=True, maybe_placeholders=False)


def _describe_terminal(name: str) -> str:
    if name in _TERMINAL_WORDS:
        return _TERMINAL_WORDS[name]
    pattern = _lark().get_terminal(name).pattern
    return f"'{pattern.value}'" if pattern.type == "str" else name.lower()


def _expected(names: set[str]) -> str:
    words = sorted({_describe_terminal(n) for n in names})
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " or " + words[-1]


def _found(token: Token) -> str:
    if token.type == "$END":
        return "end of file"
    return f"'{token.value}'"


def _syntax_diagnostic(source: SourceFile, error: UnexpectedInput) -> Diagnostic:
    token = getattr(error, "token", None)
    if isinstance(error, UnexpectedEOF) or (token is not None and token.type == "$END"):
        return _end_of_file_diagnostic(source)
    offset = error.pos_in_stream if token is None else token.start_pos
    if source.text.startswith("/*", offset):
        return at(source, offset, "unterminated comment: '/*' has no matching '*/'")
    char = source.text[offset]
    if isinstance(error, UnexpectedCharacters) or char not in _TOKEN_STARTS:
        return at(source, offset, f"unexpected character '{char}'")
    assert isinstance(error, UnexpectedToken)
    return at(source, offset, f"expected {_expected(error.expected)}, found {_found(token)}")


def _end_of_file_diagnostic(source: SourceFile) -> Diagnostic:
    """Point at the end of the text, naming the innermost '{' left open if there is one."""
    stripped = _COMMENT.sub(lambda m: " " * len(m.group()), source.text)
    open_braces: list[int] = []
    for i, char in enumerate(stripped):
        if char == "{":
            open_braces.append(i)
        elif char == "}" and open_braces:
            open_braces.pop()
    end = len(source.text.rstrip())
    last = max(end - 1, 0)
    if open_braces:
        line, col = source.position(open_braces[-1])
        return at(source, last, f"unexpected end of file: the '{{' at {line}:{col} is never closed")
    return at(source, last, "unexpected end of file")


def parse(source: SourceFile) -> tuple[list[ShaderDecl], list[Diagnostic]]:
    """Parse a whole file, reporting every syntax error.

    After an error the offending line is blanked (positions stay valid) and the text is
    parsed again: one message a line, and the lines after a mistake still get checked.
    Outside any shader, everything up to the next `Shader` line is blanked at once.
    """
    diagnostics: list[Diagnostic] = []
    text = source.text
    previous_outside = False
    while True:
        try:
            tree = _lark().parse(text)
        except UnexpectedInput as error:
            diagnostic = _syntax_diagnostic(source, error)
            # Outside any shader, the lines after a bad one (`hader X {`) all fail alike:
            # one message says it.
            outside = set(getattr(error, "expected", ())) <= _OUTSIDE_SHADERS
            if not (outside and previous_outside):
                diagnostics.append(diagnostic)
            previous_outside = outside
            line_start = source.offset_of(diagnostic.line, 1)
            line_end = text.find("\n", line_start)
            line_end = len(text) if line_end < 0 else line_end
            if outside:  # skip to the next line that starts a shader
                next_shader = _SHADER_LINE.search(text, line_end)
                line_end = next_shader.start() if next_shader else len(text)
            at_end = "end of file" in diagnostic.message
            if at_end or len(diagnostics) >= _MAX_SYNTAX_ERRORS:
                return [], diagnostics
            text = "".join((text[:line_start], _blank(text, line_start, line_end),
                            text[line_end:]))
            continue
        if diagnostics:
            return [], diagnostics
        try:
            return [_shader(node) for node in tree.children], diagnostics
        except _ExpressionError as error:
            return [], [at(source, error.offset, error.message)]


def _shader(node: Tree) -> ShaderDecl:
    keyword, name, *members = node.children
    properties: list[PropertyDecl] = []
    functions: list[Function] = []
    for member in members:
        if member.data == "property_block":
            properties += [_property(p) for p in member.children[1:]]
        else:
            functions += [_function(f) for f in member.children[1:]]
    return ShaderDecl(str(name), keyword.start_pos, name.start_pos, properties, functions)


def _property(node: Tree) -> PropertyDecl:
    type_token, name_token, *rest = node.children
    decl = PropertyDecl(
        str(type_token), type_token.start_pos, str(name_token), name_token.start_pos,
        None, 0, None, 0, None, 0,
    )
    for part in rest:
        if part.data == "array_size":
            decl.array_length, decl.array_offset = _integer(part.children[0]), part.meta.start_pos
        elif part.data == "initializer":
            exprs = part.children[0].children if part.children else []
            decl.initializer = [_expr(e) for e in exprs]
            decl.initializer_offset = part.meta.start_pos
        else:
            decl.range = [_expr(e) for e in part.children]
            decl.range_offset = part.meta.start_pos
    return decl


def _function(node: Tree) -> Function:
    return_type, name, *rest = node.children
    parameters: list[Parameter] = []
    # `f(void)` is GLSL for no parameters.
    only_void = rest[0].data == "params" and [
        [str(c) for c in p.children] for p in rest[0].children] == [["void"]]
    if rest[0].data == "params" and not only_void:
        for param in rest[0].children:
            names = [c for c in param.children if isinstance(c, Token)]
            arrays = [c for c in param.children if isinstance(c, Tree)]
            type_token = names[-2] if len(names) >= 2 else names[0]
            parameters.append(
                Parameter(
                    qualifiers=tuple(str(n) for n in names[:-2]),
                    type_name=str(type_token),
                    type_offset=type_token.start_pos,
                    name=str(names[-1]) if len(names) >= 2 else "",
                    array_length=_integer(arrays[0].children[0]) if arrays else 0,
                )
            )
    return Function(
        name=str(name),
        return_type=str(return_type),
        return_type_offset=return_type.start_pos,
        parameters=tuple(parameters),
        start=node.meta.start_pos,
        end=node.meta.end_pos,
        name_offset=name.start_pos,
        body_offset=rest[-1].meta.start_pos,
    )


MAX_EXPRESSION_DEPTH = 100
MAX_INTEGER_DIGITS = 100  # far beyond 64 bits; Python refuses to convert past 4300


class _ExpressionError(Exception):
    """An expression the tree is not built for: too deep, or a literal too long."""

    def __init__(self, offset: int, message: str) -> None:
        super().__init__(message)
        self.offset = offset
        self.message = message


def _integer(token: Token) -> int:
    """An INT token's value (`8u` is 8), for literals and array sizes alike."""
    digits = str(token).rstrip("uU")
    if len(digits) > MAX_INTEGER_DIGITS:
        raise _ExpressionError(token.start_pos, f"integer literal of {len(digits)} digits "
                                                f"(at most {MAX_INTEGER_DIGITS})")
    return int(digits)


def _number(token: Token) -> Number:
    text = str(token)
    if token.type == "INT":
        return Number(_integer(token), text, token.start_pos)
    return Number(float(text.rstrip("fF")), text, token.start_pos)


def _expr(node: Tree | Token, depth: int = 0) -> Expr:
    """The expression tree of a parse node. Its depth is bounded, since evaluating,
    printing and caching expressions all recurse through it."""
    if isinstance(node, Token):  # only reached through the `?expr` inlining of literals
        return _number(node)
    if depth > MAX_EXPRESSION_DEPTH:
        raise _ExpressionError(node.meta.start_pos, "expression nested too deeply (more "
                               f"than {MAX_EXPRESSION_DEPTH} levels)")
    match node.data:
        case "int_literal" | "float_literal":
            return _number(node.children[0])
        case "string_literal":
            token = node.children[0]
            return Text(str(token)[1:-1], token.start_pos)
        case "reference":
            token = node.children[0]
            return Reference(str(token), token.start_pos)
        case "call":
            name, args = node.children
            return Call(str(name), tuple(_expr(a, depth + 1) for a in args.children),
                        name.start_pos)
        case "negate":
            sign, operand = node.children
            return Negate(_expr(operand, depth + 1), str(sign), sign.start_pos)
        case "binary":
            left, op, right = node.children
            return Binary(str(op), _expr(left, depth + 1), _expr(right, depth + 1),
                          node.meta.start_pos)
    raise ValueError(f"unknown expression node {node.data}")
