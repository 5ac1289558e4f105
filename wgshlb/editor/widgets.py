"""Which inspector widget each property gets, decided from the Shader model alone (no
imgui here), so the choice is one table that tests read and the inspector draws.

The choices, as Unity's material inspector and Godot's shader parameters make them:
- int, uint, float with a range: a slider over the range as it is now (a bound naming
  another property follows that property's live value); without one: a drag;
- vectors: one drag per component (bounded by the range when there is one);
- color: a color picker with alpha;
- matrices: one row of drags per matrix row (the stored value is column-major);
- bool: a checkbox;
- arrays: one widget of the element's kind per element;
- sampler2D: the texture's file and its sampling settings.
"""

from __future__ import annotations

from dataclasses import dataclass

from wgshlb.language.model import Property, TextureProperty
from wgshlb.language.values import INTEGER_RANGES
from wgshlb.material import Material

# A drag's speed: the value change per pixel of mouse movement.
DRAG_SPEED = {"float": 0.01, "int": 0.2, "uint": 0.2}


@dataclass(frozen=True)
class Widget:
    """The widget of one property (or of one element of an array property)."""

    kind: str  # slider | drag | vector | color | matrix | checkbox | texture
    scalar: str  # float | int | uint | bool | texture
    components: int  # per widget row: 1, or a vector's or a matrix row's size
    rows: int = 1  # a matrix's rows
    low: float | None = None  # the range now, or the type's own limits for uint
    high: float | None = None
    elements: int = 0  # an array's length: this widget once per element


def widget_for(prop: Property | TextureProperty, material: Material) -> Widget:
    """The widget of `prop`, its bounds read from `material`'s current values."""
    if isinstance(prop, TextureProperty):
        return Widget("texture", "texture", 1)
    element = prop.type.element
    scalar = element.scalar
    bounds = material.current_range(prop.name)
    low, high = bounds if bounds is not None else (None, None)
    if scalar == "uint" and low is None:  # a drag cannot go below 0
        low, high = INTEGER_RANGES["uint"]
    length = prop.type.array_length
    if scalar == "bool":
        return Widget("checkbox", scalar, element.rows, elements=length)
    if element.name == "color":
        return Widget("color", scalar, 4, low=low, high=high, elements=length)
    if element.is_matrix:
        return Widget("matrix", scalar, element.columns, element.rows, low, high, length)
    if element.rows > 1:
        return Widget("vector", scalar, element.rows, low=low, high=high, elements=length)
    kind = "slider" if bounds is not None else "drag"
    return Widget(kind, scalar, 1, low=low, high=high, elements=length)
