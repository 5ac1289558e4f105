"""Evaluation of .shlb constant expressions (defaults and range bounds).

Arithmetic follows GLSL: int op int stays int (`/` truncates, `%` is integer-only),
a float operand makes the result float, and a scalar combines with every component
of a vector.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from wgshlb.language.model import Binary, Call, Expr, Negate, Number, Reference, Text
from wgshlb.language.types import TYPES
from wgshlb.language.values import ValueRuleError, component


@dataclass(frozen=True)
class Value:
    components: tuple[float | int, ...]
    kind: str  # int | float | bool

    @property
    def is_scalar(self) -> bool:
        return len(self.components) == 1


class EvaluationError(Exception):
    def __init__(self, offset: int, message: str) -> None:
        super().__init__(message)
        self.offset = offset
        self.message = message


def _flatten(args: list[Value]) -> Value:
    components = tuple(c for a in args for c in a.components)
    kinds = {a.kind for a in args}
    kind = "float" if "float" in kinds else ("int" if "int" in kinds else "bool")
    return Value(components, kind)


def _construct(call: Call, args: list[Value]) -> Value:
    flat = _flatten(args)
    count = len(flat.components)
    floats = tuple(float(c) for c in flat.components)
    if call.name == "rgb" or call.name == "rgba":
        needed = 3 if call.name == "rgb" else 4
        if count != needed:
            raise EvaluationError(
                call.offset, f"{call.name}() takes {needed} components, got {count}"
            )
        return Value(floats + ((1.0,) if needed == 3 else ()), "float")
    if call.name == "vec":
        if not 1 <= count <= 16:
            raise EvaluationError(call.offset, f"vec() takes 1 to 16 components, got {count}")
        return Value(floats, "float")
    value_type = TYPES.get(call.name)
    if value_type is None or call.name in ("bool", "color"):
        raise EvaluationError(
            call.offset,
            f"unknown function '{call.name}' (constants may use rgb, rgba, vec and the "
            "vector and matrix type names)",
        )
    kind = "float" if value_type.scalar == "float" else "int"
    if kind == "int":  # the components must be values of the integer type
        try:
            flat = Value(tuple(component(value_type.scalar, c) for c in flat.components), "int")
        except ValueRuleError as error:
            raise EvaluationError(call.offset, f"{call.name}(): {error}") from None
    if count == 1 and value_type.components > 1:  # GLSL: fill a vector, or a diagonal
        if value_type.is_matrix:
            n = value_type.rows
            diagonal = tuple(floats[0] if c == r else 0.0 for c in range(n) for r in range(n))
            return Value(diagonal, "float")
        fill = floats if kind == "float" else flat.components
        return Value(fill * value_type.components, kind)
    if count != value_type.components:
        raise EvaluationError(
            call.offset,
            f"{call.name}() takes {value_type.components} components, got {count}",
        )
    return Value(floats if kind == "float" else flat.components, kind)


def _arithmetic(op: str, a: float | int, b: float | int, ints: bool, offset: int) -> float | int:
    if op == "+":
        return a + b
    if op == "-":
        return a - b
    if op == "*":
        return a * b
    if b == 0:
        raise EvaluationError(offset, "division by zero")
    if not ints:
        if op == "/":
            return a / b
        raise EvaluationError(offset, "'%' takes integer operands, as in GLSL")
    # GLSL integer division truncates toward zero; exact for any size of integer.
    quotient = abs(a) // abs(b) * (1 if (a < 0) == (b < 0) else -1)
    return quotient if op == "/" else a - b * quotient


def _binary(expr: Binary, left: Value, right: Value) -> Value:
    if "bool" in (left.kind, right.kind):
        raise EvaluationError(expr.offset, f"'{expr.op}' does not apply to true/false")
    n, m = len(left.components), len(right.components)
    if n != m and 1 not in (n, m):
        raise EvaluationError(
            expr.offset, f"'{expr.op}' between values of {n} and {m} components"
        )
    size = max(n, m)
    ints = left.kind == right.kind == "int"
    a = left.components * size if n == 1 else left.components
    b = right.components * size if m == 1 else right.components
    result = tuple(_arithmetic(expr.op, x, y, ints, expr.offset) for x, y in zip(a, b, strict=True))
    return Value(result, "int" if ints else "float")


def evaluate(expr: Expr, resolve: Callable[[Reference], Value]) -> Value:
    """Evaluate `expr`; `resolve` gives the value of a named property."""
    try:
        return _evaluate(expr, resolve)
    except OverflowError:  # an integer beyond any float met a float
        raise EvaluationError(expr.offset, "a number too large for a float") from None


def _evaluate(expr: Expr, resolve: Callable[[Reference], Value]) -> Value:
    match expr:
        case Number(value=value):
            return Value((value,), "int" if isinstance(value, int) else "float")
        case Reference(name="true"):
            return Value((1,), "bool")
        case Reference(name="false"):
            return Value((0,), "bool")
        case Reference():
            return resolve(expr)
        case Text():
            raise EvaluationError(expr.offset, "a string can only be the image file of a "
                                               "texture property (sampler2D)")
        case Call(args=args):
            return _construct(expr, [_evaluate(a, resolve) for a in args])
        case Negate(operand=operand, sign=sign):
            value = _evaluate(operand, resolve)
            if value.kind == "bool":
                raise EvaluationError(expr.offset, f"'{sign}' does not apply to true/false")
            return value if sign == "+" else Value(tuple(-c for c in value.components), value.kind)
        case Binary(left=left, right=right):
            return _binary(expr, _evaluate(left, resolve), _evaluate(right, resolve))
    raise TypeError(expr)
