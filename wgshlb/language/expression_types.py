"""The GLSL type of a method-code expression, where the checker can tell it without a
compiler: literals, constructors, locals and parameters of a declared type, `material.NAME`,
swizzles, indexing, arithmetic and the common built-in functions. Anything else (a template
global, a struct member, a mixed int/float operation GLSL converts implicitly) is unknown:
None, never a guess, so that only a sure mismatch is reported."""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from wgshlb.language.types import SAMPLING_FUNCTIONS

_SCALARS = {"float": "float", "int": "int", "uint": "uint", "bool": "bool", "double": "double"}
_VECTOR_PREFIX = {"float": "", "int": "i", "uint": "u", "bool": "b", "double": "d"}
_VECTOR = re.compile(r"(?P<prefix>[iubd]?)vec(?P<size>[234])")
_MATRIX = re.compile(r"mat(?P<columns>[234])(?:x(?P<rows>[234]))?")
_ARRAY = re.compile(r"(?P<element>\w+)\[\d+\]")
_SWIZZLE = re.compile(r"[xyzw]{1,4}|[rgba]{1,4}|[stpq]{1,4}")

# Built-ins whose result has the type of one argument (by index), or a type of their own.
_LIKE_ARGUMENT = {
    **dict.fromkeys((
        "radians", "degrees", "sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh",
        "tanh", "asinh", "acosh", "atanh", "pow", "exp", "log", "exp2", "log2", "sqrt",
        "inversesqrt", "abs", "sign", "floor", "trunc", "round", "roundEven", "ceil", "fract",
        "mod", "min", "max", "clamp", "mix", "normalize", "faceforward", "reflect", "refract",
        "cross", "dFdx", "dFdy", "fwidth", "dFdxFine", "dFdyFine", "dFdxCoarse", "dFdyCoarse",
        "fwidthFine", "fwidthCoarse", "transpose", "inverse"), 0),
    "step": 1,
    "smoothstep": 2,
}
_FLOAT_RESULT = frozenset({"length", "distance", "dot", "determinant"})
_OWN_RESULT = {**dict.fromkeys(SAMPLING_FUNCTIONS, "vec4"), "textureSize": "ivec2",
               "textureQueryLevels": "int", "textureQueryLod": "vec2"}

# Binary operators by precedence, loosest first (GLSL 4.50, 5.1); `?:` is looser still.
_LEVELS: tuple[frozenset[str], ...] = tuple(frozenset(level.split()) for level in (
    "||", "^^", "&&", "|", "^", "&", "== !=", "< > <= >=", "<< >>", "+ -", "* / %"))
_BOOLEAN = frozenset({"||", "^^", "&&", "==", "!=", "<", ">", "<=", ">="})


def is_type_name(word: str) -> bool:
    """A GLSL scalar, vector or matrix type (also a constructor's name)."""
    return word in _SCALARS or bool(_VECTOR.fullmatch(word) or _MATRIX.fullmatch(word))


def _shape(glsl_type: str) -> tuple[str, int] | None:
    """(scalar, components) of a scalar or vector type; None for anything else."""
    if glsl_type in _SCALARS:
        return glsl_type, 1
    vector = _VECTOR.fullmatch(glsl_type)
    if vector:
        scalar = next(s for s, p in _VECTOR_PREFIX.items() if p == vector["prefix"])
        return scalar, int(vector["size"])
    return None


def _vector(scalar: str, size: int) -> str:
    return scalar if size == 1 else f"{_VECTOR_PREFIX[scalar]}vec{size}"


def _square(glsl_type: str) -> int:
    """The size of a square float matrix type (mat3, mat3x3), else 0."""
    matrix = _MATRIX.fullmatch(glsl_type)
    if matrix and matrix["rows"] in (None, matrix["columns"]):
        return int(matrix["columns"])
    return 0


def _scalar_of(glsl_type: str) -> str | None:
    shape = _shape(glsl_type)
    return "float" if _MATRIX.fullmatch(glsl_type) else shape[0] if shape else None


def _arithmetic(op: str, left: str, right: str) -> str | None:
    """The type of `left op right` for + - * / % and the bitwise operators."""
    if left == right and not (op == "*" and _MATRIX.fullmatch(left) and not _square(left)):
        return left
    if op == "*":
        size = _square(left) or _square(right)
        if _square(left) and _shape(right) == ("float", size):
            return right  # matrix * column vector
        if _square(right) and _shape(left) == ("float", size):
            return left  # row vector * matrix
    # A scalar with a vector or matrix of its own kind (no implicit conversion assumed).
    if left in _SCALARS and _scalar_of(right) == left:
        return right
    if right in _SCALARS and _scalar_of(left) == right:
        return left
    return None


class _Unknown(Exception):
    """The expression is not one the typer reads: its type is unknown."""


@dataclass(frozen=True)
class Token:
    kind: str  # name | number | op
    text: str
    offset: int  # in the source file


Lookup = Callable[[str], str | None]  # a local or parameter name -> its type, or None


class _Typer:
    def __init__(self, tokens: Sequence[Token], lookup: Lookup, properties: Mapping[str, str],
                 functions: Mapping[str, str]) -> None:
        self.tokens, self.index = tokens, 0
        self.lookup, self.properties, self.functions = lookup, properties, functions

    def peek(self, ahead: int = 0) -> str:
        index = self.index + ahead
        return self.tokens[index].text if index < len(self.tokens) else ""

    def take(self, expected: str | None = None) -> Token:
        if self.index >= len(self.tokens) or expected not in (None, self.peek()):
            raise _Unknown
        self.index += 1
        return self.tokens[self.index - 1]

    def whole(self) -> str | None:
        result = self.conditional()
        if self.index != len(self.tokens):
            raise _Unknown
        return result

    def conditional(self) -> str | None:
        condition = self.binary(0)
        if self.peek() != "?":
            return condition
        self.take("?")
        chosen = self.conditional()
        self.take(":")
        other = self.conditional()
        return chosen if chosen == other else None

    def binary(self, level: int) -> str | None:
        if level == len(_LEVELS):
            return self.unary()
        left = self.binary(level + 1)
        while self.peek() in _LEVELS[level]:
            op = self.take().text
            right = self.binary(level + 1)
            if op in _BOOLEAN:
                left = "bool"
            else:
                left = None if left is None or right is None else _arithmetic(op, left, right)
        return left

    def unary(self) -> str | None:
        if self.peek() in ("-", "+", "~", "!", "++", "--"):
            op = self.take().text
            operand = self.unary()
            return "bool" if op == "!" else operand
        return self.postfix(self.primary())

    def postfix(self, value: str | None) -> str | None:
        while self.peek() in (".", "[", "++", "--"):
            op = self.take().text
            if op == ".":
                member = self.take().text
                if self.peek() == "(":  # .length()
                    self.take("(")
                    self.take(")")
                    value = "int"
                    continue
                shape = _shape(value) if value else None
                value = (_vector(shape[0], len(member))
                         if shape and _SWIZZLE.fullmatch(member) else None)
            elif op == "[":
                self.conditional()
                self.take("]")
                value = _element(value)
        return value

    def arguments(self) -> list[str | None]:
        self.take("(")
        found: list[str | None] = []
        while self.peek() != ")":
            found.append(self.conditional())
            if self.peek() != ")":
                self.take(",")
        self.take(")")
        return found

    def primary(self) -> str | None:
        token = self.take()
        if token.kind == "number":
            return _number_type(token.text)
        if token.text == "(":
            inner = self.conditional()
            self.take(")")
            return inner
        if token.kind != "name":
            raise _Unknown
        if token.text in ("true", "false"):
            return "bool"
        if token.text == "material" and self.peek() == ".":
            self.take(".")
            return self.properties.get(self.take().text)
        if self.peek() == "(":
            return self.call(token.text, self.arguments())
        return self.lookup(token.text)

    def call(self, name: str, arguments: list[str | None]) -> str | None:
        if is_type_name(name):
            return name
        if name in self.functions:
            return self.functions[name]
        if name in _OWN_RESULT:
            return _OWN_RESULT[name]
        index = _LIKE_ARGUMENT.get(name)
        if index is not None:
            return arguments[index] if index < len(arguments) else None
        if name in _FLOAT_RESULT and arguments and arguments[0]:
            return "float" if _scalar_of(arguments[0]) == "float" else None
        return None


def _element(value: str | None) -> str | None:
    """The type of `value[i]`: an array's element, a vector's scalar, a matrix's column."""
    if value is None:
        return None
    array = _ARRAY.fullmatch(value)
    if array:
        return array["element"]
    shape = _shape(value)
    if shape:
        return shape[0] if shape[1] > 1 else None
    matrix = _MATRIX.fullmatch(value)
    return f"vec{matrix['rows'] or matrix['columns']}" if matrix else None


def _number_type(text: str) -> str:
    if re.fullmatch(r"(?:0[xX][0-9a-fA-F]+|\d+)[uU]", text):
        return "uint"
    if re.fullmatch(r"0[xX][0-9a-fA-F]+|\d+", text):
        return "int"
    return "float"


def expression_type(tokens: Sequence[Token], lookup: Lookup, properties: Mapping[str, str],
                    functions: Mapping[str, str]) -> str | None:
    """The GLSL type of the expression `tokens`, or None where it cannot be told.

    `lookup` gives the type of a local or parameter in scope, `properties` that of
    `material.NAME` (as method code reads it), `functions` the shader's own functions'
    return types."""
    try:
        return _Typer(tokens, lookup, properties, functions).whole()
    except (_Unknown, RecursionError):  # deeply nested parentheses: the compiler's to judge
        return None
