"""Printing Shader models back as .shlb text: print -> parse gives the same model, and
printing is idempotent, for the corpus, the shipped shaders and generated shaders.

The generated shaders cover every property type, arrays, defaults written as
expressions (+ - * / %, unary signs, parentheses, rgb/rgba/vec and type constructors,
names of earlier properties) and ranges, numeric and symbolic, that hold the defaults.
The generator computes each default itself (GLSL arithmetic, as the README states), so
the parse of the generated text is checked against it before the round trip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wgshlb.diagnostics import SourceFile
from wgshlb.language.library import parse_source
from wgshlb.language.model import (
    Binary,
    Call,
    Expr,
    Function,
    Negate,
    Number,
    Property,
    Reference,
    Shader,
    expr_source,
)
from wgshlb.language.printer import format_library, format_property, format_shader
from wgshlb.language.reserved import reserved_reason
from wgshlb.language.types import TYPES, PropertyType, ValueType

ROOT = Path(__file__).resolve().parent.parent
FILES = sorted((ROOT / "tests/corpus").glob("*.shlb")) + sorted(
    (ROOT / "assets/shaders").glob("*.shlb"))

Num = int | float
MAIN = "Method { color MainShader() { return vec4(1.0); } }"


def parse_ok(text: str, path: str = "printed.shlb") -> list[Shader]:
    shaders, diagnostics = parse_source(SourceFile(path, text))
    assert not diagnostics, "\n".join(d.format() for d in diagnostics) + "\n" + text
    return shaders


# --- what "the same model" means: everything but source offsets ---


def expr_shape(expr: Expr) -> tuple:
    match expr:
        case Number(value=value, text=text):
            return ("number", type(value).__name__, value, text)
        case Reference(name=name):
            return ("ref", name)
        case Call(name=name, args=args):
            return ("call", name, tuple(expr_shape(a) for a in args))
        case Negate(operand=operand, sign=sign):
            return ("negate", sign, expr_shape(operand))
        case Binary(op=op, left=left, right=right):
            return ("binary", op, expr_shape(left), expr_shape(right))
    raise TypeError(expr)


def property_key(prop: Property) -> tuple:
    exprs = None if prop.default_exprs is None else tuple(map(expr_shape, prop.default_exprs))
    bounds = None
    if prop.range is not None:
        bounds = (prop.range.implicit,) + tuple(
            (b.value, expr_source(b.expr), expr_shape(b.expr))
            for b in (prop.range.min, prop.range.max))
    return (prop.name, prop.type, prop.default, exprs, bounds)


def function_key(function: Function, shader: Shader) -> tuple:
    params = tuple((p.qualifiers, p.type_name, p.name, p.array_length)
                   for p in function.parameters)
    return (function.name, function.return_type, params, function.source_text(shader.source))


def model_key(shader: Shader) -> tuple:
    return (shader.name, [property_key(p) for p in shader.properties],
            [function_key(f, shader) for f in shader.functions])


def assert_round_trip(shaders: list[Shader]) -> str:
    """print -> parse is the same model, and print(parse(print(x))) == print(x)."""
    printed = format_library(shaders)
    again = parse_ok(printed)
    assert [model_key(s) for s in again] == [model_key(s) for s in shaders], printed
    assert format_library(again) == printed
    return printed


# --- the corpus and the shipped shaders ---


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_files_round_trip(path: Path) -> None:
    shaders = parse_ok(path.read_text(), str(path))
    assert shaders
    printed = assert_round_trip(shaders)
    for shader in shaders:  # each shader alone too
        assert format_shader(parse_ok(format_shader(shader))[0]) == format_shader(shader)
    assert printed.count("Shader ") >= len(shaders)


def test_printed_form() -> None:
    text = """Shader Form {
        Property { color c  color d {rgb(1, .5, 0)} (0, 2) float f {1 + 2 * 3} (8)
                   float g {(-f)} (-f, f / 2) mat2 m[2] bool b {true} }
        Method { float h(in float x) { /* } */ return x; } }
        Method { color MainShader() { return vec4(h(1.0)); } }
    }"""
    (shader,) = parse_ok(text)
    assert format_shader(shader) == (
        "Shader Form\n{\n    Property\n    {\n"
        "        color c\n"  # the implicit 0..1 of a color is not printed
        "        color d {rgb(1, .5, 0)} (0, 2)\n"
        "        float f {1 + (2 * 3)} (0, 8)\n"  # `(max)` is `(0, max)`
        "        float g {-f} (-f, f / 2)\n"
        "        mat2 m[2]\n"
        "        bool b {true}\n"
        "    }\n"
        "    Method\n    {\n        float h(in float x) { /* } */ return x; }\n    }\n"
        "    Method\n    {\n        color MainShader() { return vec4(h(1.0)); }\n    }\n"
        "}\n"
    )
    assert format_property(shader.property("g")) == "float g {-f} (-f, f / 2)"
    assert_round_trip([shader])


def test_library_of_no_shaders_is_empty() -> None:
    assert format_library([]) == ""


def test_typed_float_constructor_fill_is_float() -> None:
    text = f"Shader S {{ Property {{ vec3 v {{vec3(2) / 4}} }} {MAIN} }}"
    (shader,) = parse_ok(text)
    assert shader.property("v").default == (0.5, 0.5, 0.5)
    shaders, diagnostics = parse_source(SourceFile("x.shlb", text.replace(
        "vec3 v {vec3(2) / 4}", "ivec3 v {vec3(1.5)}")))
    assert diagnostics and not shaders
    # Whole floats fit an integer type, stored as integers (the rule of values.py).
    (shader,) = parse_ok(text.replace("vec3 v {vec3(2) / 4}", "ivec3 v {vec3(1)}"))
    default = shader.property("v").default
    assert default == (1, 1, 1) and all(isinstance(c, int) for c in default)


def test_reference_to_uint_with_omitted_default_is_an_integer() -> None:
    (shader,) = parse_ok(f"Shader S {{ Property {{ uint a  int b {{a + 1}} }} {MAIN} }}")
    assert shader.property("b").default == (1,)


# --- generated shaders ---


@dataclass(frozen=True)
class Gen:
    """Generated expression text with the value and kind wgshlb must evaluate it to."""

    text: str
    values: tuple[Num, ...]
    kind: str  # int | float | bool
    level: int = 2  # 0 a sum, 1 a product, 2 unary or primary: where it needs no parentheses


@dataclass(frozen=True)
class Ref:
    """An earlier scalar property that expressions and bounds may name."""

    name: str
    value: Num
    kind: str  # int | float


def operand(gen: Gen, level: int) -> str:
    return gen.text if gen.level >= level else f"({gen.text})"


def literal(value: int) -> str:
    return str(value) if value >= 0 else f"-{-value}"


def arithmetic(op: str, a: Num, b: Num, ints: bool) -> Num:
    """GLSL arithmetic as the README states: int / int truncates, % only on integers."""
    if op == "+":
        return a + b
    if op == "-":
        return a - b
    if op == "*":
        return a * b
    if op == "/":
        return int(a / b) if ints else a / b
    return int(math.fmod(a, b))


def combine(op: str, left: Gen, right: Gen) -> Gen:
    """`left op right`, a scalar spreading over a vector; `/` and `%` by 0 become `*`."""
    size = max(len(left.values), len(right.values))
    a = left.values * size if len(left.values) == 1 else left.values
    b = right.values * size if len(right.values) == 1 else right.values
    if op in "/%" and 0 in b:
        op = "*"
    ints = left.kind == right.kind == "int"
    level = 0 if op in "+-" else 1
    text = f"{operand(left, level)} {op} {operand(right, level + 1)}"
    values = tuple(arithmetic(op, x, y, ints) for x, y in zip(a, b, strict=True))
    return Gen(text, values, "int" if ints else "float", level)


@st.composite
def int_literals(draw: st.DrawFn) -> Gen:
    value = draw(st.integers(0, 99))
    return Gen(f"{value}{draw(st.sampled_from(['', '', 'u', 'U']))}", (value,), "int")


@st.composite
def float_literals(draw: st.DrawFn) -> Gen:
    whole = draw(st.integers(0, 99))
    digits = draw(st.text("0123456789", max_size=3))
    exponent = draw(st.integers(-3, 3))
    form = draw(st.sampled_from(["{w}.{d}", ".{d}5", "{w}.{d}e{e}", "{w}e{e}", "{w}.{d}E+1"]))
    text = form.format(w=whole, d=digits, e=exponent)
    return Gen(text + draw(st.sampled_from(["", "", "f", "F"])), (float(text),), "float")


@st.composite
def scalars(draw: st.DrawFn, ints: bool, nonneg: bool, refs: tuple[Ref, ...],
            depth: int = 2) -> Gen:
    """A scalar expression: int-valued only when `ints`, never negative when `nonneg`."""
    usable = [r for r in refs if (r.kind == "int" or not ints) and (r.value >= 0 or not nonneg)
              and abs(r.value) <= 1000]
    kinds = ["int", "int"] + ["float"] * (not ints) + ["ref"] * bool(usable)
    if depth > 0:
        kinds += ["binary", "binary", "paren"] + ["negate"] * (not nonneg) + ["plus"]
    match draw(st.sampled_from(kinds)):
        case "int":
            return draw(int_literals())
        case "float":
            return draw(float_literals())
        case "ref":
            ref = draw(st.sampled_from(usable))
            return Gen(ref.name, (ref.value,), ref.kind)
        case "paren":
            inner = draw(scalars(ints, nonneg, refs, depth - 1))
            return Gen(f"({inner.text})", inner.values, inner.kind)
        case "negate" | "plus" as which:
            inner = draw(scalars(ints, nonneg, refs, depth - 1))
            sign = "-" if which == "negate" else "+"
            values = tuple(-v for v in inner.values) if sign == "-" else inner.values
            return Gen(sign + operand(inner, 2), values, inner.kind)
    ops = "+*/%" if nonneg else "+-*/%"
    left = draw(scalars(ints, nonneg, refs, depth - 1))
    right = draw(scalars(ints, nonneg, refs, depth - 1))
    op = draw(st.sampled_from(ops if left.kind == right.kind == "int" else ops[:-1]))
    return combine(op, left, right)


def constructor_names(element: ValueType) -> list[str]:
    """Constructors giving `element`'s components with its scalar kind."""
    if element.scalar in ("int", "uint"):
        return [element.name]
    if element.name == "color":
        return ["rgb", "rgba", "vec4", "vec"]
    return [element.name, "vec"]


@st.composite
def constructed(draw: st.DrawFn, element: ValueType, refs: tuple[Ref, ...]) -> Gen:
    """A constructor call for a whole vector, color or matrix, perhaps with arithmetic."""
    ints, nonneg = element.scalar != "float", element.scalar == "uint"
    name = draw(st.sampled_from(constructor_names(element)))
    count = 3 if name == "rgb" else element.components
    fill = name not in ("rgb", "rgba", "vec") and draw(st.booleans())
    args = [draw(scalars(ints, nonneg, refs, 1)) for _ in range(1 if fill else count)]
    text = f"{name}({', '.join(a.text for a in args)})"
    values: tuple[Num, ...] = tuple(v for a in args for v in a.values)
    if fill and element.is_matrix:
        n = element.rows
        values = tuple(float(values[0]) if c == r else 0.0 for c in range(n) for r in range(n))
    elif fill:
        values = values * element.components
    if not ints:
        values = tuple(float(v) for v in values) + ((1.0,) if name == "rgb" else ())
    gen = Gen(text, values, "int" if ints else "float")
    if draw(st.integers(0, 3)) == 0:  # vector arithmetic: `vec(1, 2, 3) * 2`
        other = draw(st.one_of(scalars(ints, nonneg, refs, 1), constructed(element, ())))
        op = draw(st.sampled_from("+*/" if nonneg else "+-*/"))
        gen = combine(op, gen, other) if draw(st.booleans()) else combine(op, other, gen)
    return gen


def flatten(element: ValueType, parts: list[Gen]) -> tuple[Num, ...]:
    values = tuple(v for p in parts for v in p.values)
    return tuple(float(v) for v in values) if element.scalar == "float" else values


@st.composite
def element_parts(draw: st.DrawFn, element: ValueType, refs: tuple[Ref, ...]) -> list[Gen]:
    """One array element: its components as scalars, or one constructor."""
    if element.scalar == "bool":
        return [draw(bools())]
    ints, nonneg = element.scalar != "float", element.scalar == "uint"
    if element.components > 1 and draw(st.booleans()):
        return [draw(constructed(element, refs))]
    return [draw(scalars(ints, nonneg, refs)) for _ in range(element.components)]


def bools() -> st.SearchStrategy[Gen]:
    return st.sampled_from([Gen("true", (1,), "bool"), Gen("false", (0,), "bool"),
                            Gen("1", (1,), "int"), Gen("0", (0,), "int")])


@st.composite
def defaults(draw: st.DrawFn, prop_type: PropertyType,
             refs: tuple[Ref, ...]) -> tuple[str | None, tuple[Num, ...]]:
    """The default's text (None: omitted) and the flattened value it must give."""
    element = prop_type.element
    length = prop_type.array_length
    if draw(st.integers(0, 5)) == 0:
        if element.name == "color":
            one: tuple[Num, ...] = (1.0,) * 4
        elif element.is_matrix:
            n = element.rows
            one = tuple(1.0 if c == r else 0.0 for c in range(n) for r in range(n))
        else:
            one = (0.0 if element.scalar == "float" else 0,) * element.components
        return None, one * max(length, 1)
    if length:
        parts = [p for _ in range(length) for p in draw(element_parts(element, refs))]
        values = flatten(element, parts)
    elif element.scalar == "bool":
        parts = [draw(bools())]
        values = parts[0].values
    else:
        ints, nonneg = element.scalar != "float", element.scalar == "uint"
        shape = draw(st.sampled_from(["fill", "flat", "constructor"]
                                     if element.components > 1 else ["flat"]))
        if shape == "fill":
            parts = [draw(scalars(ints, nonneg, refs))]
            values = flatten(element, parts)
            if element.is_matrix:
                n = element.rows
                values = tuple(values[0] if c == r else 0.0 for c in range(n) for r in range(n))
            else:
                values = values * element.components
        elif shape == "flat":
            count = element.components
            if element.name == "color" and draw(st.booleans()):
                count = 3  # alpha 1
            parts = [draw(scalars(ints, nonneg, refs)) for _ in range(count)]
            values = flatten(element, parts) + (1.0,) * (element.components - count)
        else:
            parts = [draw(constructed(element, refs))]
            values = flatten(element, parts)
    text = "{" + ", ".join(p.text for p in parts) + "}"
    return text, values


@st.composite
def bounds(draw: st.DrawFn, limit: Num, low: bool,
           refs: tuple[Ref, ...]) -> tuple[str, float, str | None]:
    """A bound at or below `limit` (above it when not `low`): text, value, symbolic text."""
    symbolic = [r for r in refs if (r.value <= limit if low else r.value >= limit)]
    if symbolic and draw(st.booleans()):
        ref = draw(st.sampled_from(symbolic))
        step = draw(st.integers(0, 2))
        if step == 0:
            return ref.name, float(ref.value), ref.name
        text = f"{ref.name} {'-' if low else '+'} {step}"
        return text, float(ref.value - step if low else ref.value + step), text
    edge = math.floor(limit) if low else math.ceil(limit)
    value = edge - draw(st.integers(0, 3)) if low else edge + draw(st.integers(0, 3))
    match draw(st.sampled_from(["int", "float", "sum"])):
        case "int":
            return literal(value), float(value), None
        case "float":
            return f"{literal(value)}.0", float(value), None
    return f"{literal(value + 7)} - 7", float(value), None


@st.composite
def ranges(draw: st.DrawFn, element: ValueType, values: tuple[Num, ...],
           refs: tuple[Ref, ...]) -> tuple[str | None, tuple | None]:
    """A range holding every component (or None), and its expected (low, high, texts)."""
    if element.scalar == "bool":
        return None, None
    low_limit, high_limit = min(values), max(values)
    inside_unit = low_limit >= 0 and high_limit <= 1
    if element.name == "color" and not draw(st.booleans()) and inside_unit:
        return None, (True, 0.0, "0", 1.0, "1")  # the implicit 0..1
    if element.name != "color" and draw(st.booleans()):
        return None, None
    high_text, high, _ = draw(bounds(high_limit, False, refs))
    if low_limit >= 0 and draw(st.booleans()):
        return f"({high_text})", (False, 0.0, "0", high, high_text)
    low_text, low, _ = draw(bounds(low_limit, True, refs))
    return f"({low_text}, {high_text})", (False, low, low_text, high, high_text)


def fits(element: ValueType, values: tuple[Num, ...]) -> bool:
    """Whether the values are finite floats, or integers in the type's 32 bits."""
    if element.scalar == "float":
        return all(math.isfinite(v) for v in values)
    low, high = (0, 2**32) if element.scalar == "uint" else (-(2**31), 2**31)
    return all(low <= v < high for v in values)


TYPE_NAMES = list(TYPES)
SEPARATORS = [" ", " ", "\n        ", "\t", " /* { } */ ", " // a } comment\n"]
BODIES = [
    "return x;",
    "if (x > 0.5) { x = 0.5; } else { x = -x; }\n return x;",
    "// a closing brace in a comment: }\n return x;",
    "/* an opening one: { */ for (int i = 0; i < 2; i++) { x *= 0.5; } return x;",
    "{ { x += 1.0; } }\n    return x / 2.0;",
]


@dataclass(frozen=True)
class Expected:
    name: str
    prop_type: PropertyType
    default: tuple[Num, ...]
    default_text: str | None
    bounds: tuple | None


@st.composite
def generated_shaders(draw: st.DrawFn) -> tuple[str, list[Expected]]:
    """The text of a random valid shader and the properties it must parse to."""
    count = draw(st.integers(0, 10))
    prefixes = st.from_regex(r"[a-zA-Z][a-zA-Z0-9]{0,5}", fullmatch=True)
    refs: list[Ref] = []
    expected: list[Expected] = []
    declarations: list[str] = []
    for i in range(count):
        name = f"{draw(prefixes)}_{i}"
        if reserved_reason(name):
            continue
        element = TYPES[draw(st.sampled_from(TYPE_NAMES))]
        length = draw(st.sampled_from([0, 0, 0, 1, 2, 3]))
        prop_type = PropertyType(element, length)
        default_text, values = draw(defaults(prop_type, tuple(refs)))
        if not fits(element, values):
            continue  # out of 32 bits: not what this test is about
        range_text, expected_bounds = draw(ranges(element, values, tuple(refs)))
        separator = draw(st.sampled_from(SEPARATORS))
        parts = [element.name, name + (f"[{length}]" if length else ""), default_text,
                 range_text]
        declarations.append(separator.join(p for p in parts if p is not None))
        expected.append(Expected(name, prop_type, values, default_text, expected_bounds))
        if not length and element.components == 1 and element.scalar != "bool":
            refs.append(Ref(name, values[0], "float" if element.scalar == "float" else "int"))
    functions = []
    for i in range(draw(st.integers(0, 2))):
        functions.append(f"float fn{i}(in float x{', vec3 v' * (i % 2)})\n    {{\n"
                         f"    {draw(st.sampled_from(BODIES))}\n    }}")
    functions.insert(draw(st.integers(0, len(functions))),
                     "color MainShader() { float x = 1.0; " + draw(st.sampled_from(BODIES))
                     .replace("return x", "return vec4(x)") + " }")
    # Properties over one or more Property blocks, functions one or more a Method block.
    blocks: list[str] = []
    cut = sorted(draw(st.lists(st.integers(0, len(declarations)), max_size=2)))
    for start, end in zip([0, *cut], [*cut, len(declarations)], strict=True):
        blocks.append("Property {\n        " + "\n        ".join(declarations[start:end])
                      + "\n    }")
    for function in functions:
        blocks.insert(draw(st.integers(0, len(blocks))), f"Method {{\n    {function}\n    }}")
    name = "S_" + draw(prefixes)
    separator = draw(st.sampled_from(SEPARATORS))
    return f"Shader {name}{separator}{{\n    " + "\n    ".join(blocks) + "\n}\n", expected


def bare(text: str) -> str:
    """Expression text without spaces and parentheses (the printer adds some)."""
    return text.translate(str.maketrans("", "", " ()"))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(generated_shaders())
def test_generated_shaders_round_trip(case: tuple[str, list[Expected]]) -> None:
    text, expected = case
    (shader,) = parse_ok(text, "generated.shlb")
    # The parse is what the generator meant: otherwise the round trip would prove little.
    assert [p.name for p in shader.properties] == [e.name for e in expected]
    for prop, want in zip(shader.properties, expected, strict=True):
        assert prop.type == want.prop_type
        assert prop.default == want.default, (prop.name, text)
        if want.default_text is None:
            assert prop.default_exprs is None
        if want.bounds is None:
            assert prop.range is None
        else:
            assert prop.range is not None
            implicit, low, low_text, high, high_text = want.bounds
            assert prop.range.implicit == implicit
            assert (prop.range.min.value, prop.range.max.value) == (low, high), prop.name
            assert bare(expr_source(prop.range.min.expr)) == bare(low_text)
            assert bare(expr_source(prop.range.max.expr)) == bare(high_text)
    assert_round_trip([shader])
