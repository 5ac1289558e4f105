"""One rule for every property value: which values a property of each type takes, and the
components it stores. `.shlb` defaults and range bounds, scene files, the Material API
and the inspector all go through `coerce` and `float_number`, so they accept and refuse
exactly the same values.

The rule, per scalar kind of the property's type:
- float: a number (not true/false), finite, within float32's range (the GPU's type);
- int, uint: a whole number (3 or 3.0) within 32 bits, signed or unsigned;
- bool: true, false, 0 or 1.
The shape: the type's own shape (array length, columns, rows; see `PropertyType.shape`),
or all its components in a flat list (column-major for matrices); a single number fills a
vector or a matrix's diagonal, as GLSL constructors do; a color (or each color of an
array) given 3 components gets alpha 1. Nested lists, tuples, numpy arrays (read as the
nested lists they print as: a matrix's first index is its column, as `Material[NAME]`
returns it) and pyglm vectors, matrices and arrays (read by their columns, glm being
column-major like GLSL) are all shapes of the same components.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from wgshlb.language.types import PropertyType

FLOAT32_MAX = float(np.finfo(np.float32).max)
INTEGER_RANGES = {"int": (-(2**31), 2**31 - 1), "uint": (0, 2**32 - 1)}
_MAX_NESTING = 3  # array, matrix column, vector component

Component = int | float


class ValueRuleError(ValueError):
    """A value that a property's type does not take; the message says why."""


def _describe(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _glm_lists(value: object) -> list | None:
    """A pyglm vector, matrix or array as nested lists (a matrix as its columns, glm's own
    order: `np.asarray` of it is the transpose, row first); None for anything else. Told
    by the type's module, so that pyglm is not imported for values that are not its."""
    kind = type(value)
    if kind.__module__ != "glm":
        return None
    if kind.__name__ in ("quat", "dquat"):
        raise ValueRuleError(f"a quaternion is not a vector or matrix, got {_describe(value)}")
    return value.to_list()  # type: ignore[attr-defined]


def _leaves(value: object, depth: int = 0) -> tuple[tuple[int, ...], list[object]]:
    """(shape, scalars in row-major order) of a number, nested list, numpy array or pyglm
    value."""
    glm_lists = _glm_lists(value)
    if glm_lists is not None:
        return _leaves(glm_lists, depth)
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biuf":
            raise ValueRuleError(f"expected numbers, got an array of {value.dtype}")
        if value.ndim > _MAX_NESTING:
            raise ValueRuleError(f"expected at most {_MAX_NESTING} levels of lists, got "
                                 f"an array of shape {value.shape}")
        return value.shape, value.ravel().tolist()
    if isinstance(value, np.generic):
        return (), [value.item()]
    if isinstance(value, list | tuple):
        if depth == _MAX_NESTING:
            raise ValueRuleError(f"expected at most {_MAX_NESTING} levels of lists")
        parts = [_leaves(v, depth + 1) for v in value]
        shapes = {shape for shape, _ in parts}
        if len(shapes) > 1:
            raise ValueRuleError(f"lists of different lengths: {_describe(value)}")
        inner = shapes.pop() if shapes else ()
        return (len(value), *inner), [leaf for _, leaves in parts for leaf in leaves]
    return (), [value]


def component(scalar: str, value: object) -> Component:
    """One scalar of kind `scalar` (float | int | uint | bool), or ValueRuleError."""
    if scalar == "bool":
        if isinstance(value, bool):
            return int(value)
        if isinstance(value, int | float) and value in (0, 1):
            return int(value)
        raise ValueRuleError(f"bool takes true, false, 0 or 1, got {_describe(value)}")
    if isinstance(value, bool):
        raise ValueRuleError(f"{scalar} takes numbers, not {str(value).lower()}")
    if not isinstance(value, int | float):
        raise ValueRuleError(f"expected a number, got {_describe(value)}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueRuleError(f"{value} is not finite")
    if scalar == "float":
        if abs(value) > FLOAT32_MAX:  # also ints too large for a float64
            raise ValueRuleError(f"{_describe(value)} is beyond float32's range "
                                 f"(±{FLOAT32_MAX:g})")
        return float(value)
    if isinstance(value, float):
        if not value.is_integer():
            raise ValueRuleError(f"{scalar} takes whole numbers, got {value!r}")
        value = int(value)
    low, high = INTEGER_RANGES[scalar]
    if scalar == "uint" and value < 0:
        raise ValueRuleError(f"uint cannot be negative, got {value}")
    if not low <= value <= high:
        raise ValueRuleError(f"{value} does not fit in 32 bits ({scalar}: {low}..{high})")
    return value


def coerce(prop_type: PropertyType, value: object) -> tuple[Component, ...]:
    """The value's components as stored (flat, column-major; bool as 0/1)."""
    shape, leaves = _leaves(value)
    element = prop_type.element
    components = [component(element.scalar, leaf) for leaf in leaves]
    count, needed = len(components), prop_type.components
    natural = prop_type.shape
    if shape == natural or (len(shape) == 1 and count == needed):
        return tuple(components)
    if count == 1 and not prop_type.array_length and element.components > 1:
        if element.is_matrix:  # a single number fills the diagonal
            n = element.rows
            return tuple(components[0] if c == r else 0.0 for c in range(n) for r in range(n))
        return tuple(components) * element.components
    if element.name == "color" and shape == (*natural[:-1], 3):  # colors without alpha
        return tuple(c for i in range(0, count, 3) for c in (*components[i:i + 3], 1.0))
    wanted = f"{needed} value{'s' * (needed != 1)}"
    if len(natural) > 1:
        wanted += f" (shape {list(natural)}, or flat)"
    if element.components > 1 and not prop_type.array_length:
        wanted += ", or 1 to fill all"
    if element.name == "color":
        wanted += ", or 3 with alpha 1"
    got = f"shape {list(shape)}" if len(shape) > 1 else f"{count} value{'s' * (count != 1)}"
    raise ValueRuleError(f"{prop_type.shlb} takes {wanted}; got {got}")


def float_number(value: object) -> float:
    """One number, finite within float32's range: a range bound, a scene setting."""
    return float(component("float", value))


def outside(values: Iterable[Component], low: float, high: float) -> list[Component]:
    """The components outside low..high (both ends included): the range half of the rule."""
    return [c for c in values if not low <= c <= high]
