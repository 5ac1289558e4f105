"""The Shader model: what a parsed, checked .shlb shader is, independent of any GPU.

Every class is frozen, with tuples for its sequences: a Shader is a cache key (pipelines,
parse cache) and is shared between Materials, so nothing may change it after the check.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType

from wgshlb.diagnostics import SourceFile
from wgshlb.language.types import PropertyType, TextureType

_CALL = re.compile(r"\b(\w+)\s*\(")

# --- constant expressions (kept as trees so symbolic bounds and printing back work) ---


@dataclass(frozen=True)
class Number:
    value: int | float
    text: str
    offset: int


@dataclass(frozen=True)
class Reference:
    """A bare name: another property of the same shader, or `true`/`false`."""

    name: str
    offset: int


@dataclass(frozen=True)
class Call:
    name: str  # rgb, rgba, vec, or a type name used as constructor
    args: tuple[Expr, ...]
    offset: int


@dataclass(frozen=True)
class Negate:
    operand: Expr
    sign: str
    offset: int


@dataclass(frozen=True)
class Binary:
    op: str
    left: Expr
    right: Expr
    offset: int


@dataclass(frozen=True)
class Text:
    """A string literal: only a texture property's image file (`{"textures/brick.png"}`)."""

    value: str
    offset: int


Expr = Number | Reference | Call | Negate | Binary | Text


def expr_source(expr: Expr) -> str:
    """The expression printed back as .shlb text (fully parenthesised where needed)."""
    match expr:
        case Number(text=text):
            return text
        case Reference(name=name):
            return name
        case Text(value=value):
            return f'"{value}"'
        case Call(name=name, args=args):
            return f"{name}({', '.join(expr_source(a) for a in args)})"
        case Negate(operand=operand, sign=sign):
            return f"{sign}{_operand_source(operand)}"
        case Binary(op=op, left=left, right=right):
            return f"{_operand_source(left)} {op} {_operand_source(right)}"
    raise TypeError(expr)


def _operand_source(expr: Expr) -> str:
    text = expr_source(expr)
    return f"({text})" if isinstance(expr, Binary | Negate) else text


def references(expr: Expr) -> list[Reference]:
    match expr:
        case Reference():
            return [expr]
        case Call(args=args):
            return [r for a in args for r in references(a)]
        case Negate(operand=operand):
            return references(operand)
        case Binary(left=left, right=right):
            return references(left) + references(right)
    return []


# --- the shader model ---


@dataclass(frozen=True)
class Bound:
    """One end of a range: its value now, and its expression when it names a property."""

    value: float
    expr: Expr

    @property
    def symbolic(self) -> bool:
        return bool(references(self.expr))

    def as_json(self) -> float | str:
        return expr_source(self.expr) if self.symbolic else self.value


@dataclass(frozen=True)
class Range:
    min: Bound
    max: Bound
    implicit: bool = False  # the 0..1 a color gets when its range is omitted


@dataclass(frozen=True)
class Property:
    name: str
    type: PropertyType
    default: tuple[float, ...]  # flattened, column-major, as stored (bool as 0/1)
    default_exprs: tuple[Expr, ...] | None  # None when the default was omitted
    range: Range | None
    offset: int  # of the declaration in the source
    name_offset: int  # of its name, where a problem with the name is reported


@dataclass(frozen=True)
class TextureProperty:
    """A texture property: not part of the material block, bound beside it. Its default
    is an image file or, without one, a solid color (opaque white when omitted)."""

    name: str
    type: TextureType
    file: str | None  # as written: relative to the .shlb file's folder, or absolute
    color: tuple[float, ...]  # RGBA in 0..1: the 1x1 image used when there is no file
    default_exprs: tuple[Expr, ...] | None
    offset: int
    name_offset: int


@dataclass(frozen=True)
class Parameter:
    qualifiers: tuple[str, ...]
    type_name: str
    type_offset: int
    name: str
    array_length: int = 0


@dataclass(frozen=True)
class Function:
    """A GLSL function of a Method block, kept verbatim with its position."""

    name: str
    return_type: str
    return_type_offset: int
    parameters: tuple[Parameter, ...]
    start: int  # character span of the whole definition in the source
    end: int
    name_offset: int
    body_offset: int  # of the body's opening brace

    def source_text(self, source: SourceFile) -> str:
        return source.text[self.start : self.end]

    def calls(self, source: SourceFile) -> Iterator[re.Match[str]]:
        """Each `name(` in the body; group 1 is the name, end() the opening parenthesis."""
        return _CALL.finditer(source.text, self.body_offset, self.end)


@dataclass(frozen=True)
class Shader:
    name: str
    # Compared but not hashed (a SourceFile is mutable, so unhashable): the hash stands on
    # the model, which equal shaders share anyway.
    source: SourceFile = field(hash=False)
    offset: int  # of the `Shader` keyword
    name_offset: int  # of the shader's name
    properties: tuple[Property, ...] = ()
    functions: tuple[Function, ...] = ()
    # The checker's dependency graph as (property, the properties its default and range
    # name) pairs, in dependency order: each after everything it names.
    dependency_graph: tuple[tuple[str, tuple[str, ...]], ...] = ()
    textures: tuple[TextureProperty, ...] = ()  # the texture properties, in order

    @cached_property
    def dependencies(self) -> Mapping[str, tuple[str, ...]]:
        """The dependency graph as a read-only mapping; iterating it gives the property
        names in dependency order."""
        return MappingProxyType(dict(self.dependency_graph))

    def property(self, name: str) -> Property:
        for prop in self.properties:
            if prop.name == name:
                return prop
        raise KeyError(name)

    def texture(self, name: str) -> TextureProperty:
        for prop in self.textures:
            if prop.name == name:
                return prop
        raise KeyError(name)

    def declarations(self) -> list[Property | TextureProperty]:
        """Value and texture properties together, in declaration order (an inspector's)."""
        return sorted((*self.properties, *self.textures), key=lambda p: p.offset)

    def bound_names(self, name: str) -> tuple[str, ...]:
        """The properties that the range of property `name` names."""
        prop_range = self.property(name).range
        if prop_range is None:
            return ()
        return tuple(dict.fromkeys(r.name for b in (prop_range.min, prop_range.max)
                                   for r in references(b.expr)))
