"""A Material: one shader's property values, kept in the std140 bytes the GPU reads."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wgshlb.language.expressions import Value, evaluate
from wgshlb.language.model import Bound, Property, Reference, Shader
from wgshlb.layout.block import BlockLayout, fill_defaults, layout_block, member_view


class MaterialValueError(ValueError):
    """A value that does not fit its property (shape, type, range or not finite)."""


class Material:
    """Values of a shader's properties; `version` grows with every change, so a renderer
    uploads the buffer only when it differs from what the GPU has."""

    def __init__(self, shader: Shader) -> None:
        self.version = 0
        self._use(shader)
        fill_defaults(self.buffer, self.layout)

    def _use(self, shader: Shader) -> None:
        self.shader = shader
        self.layout: BlockLayout = layout_block(shader.properties)
        self.buffer = np.zeros((), self.layout.dtype())

    def _view(self, name: str) -> np.ndarray:
        try:
            return member_view(self.buffer, self.layout.member(name))
        except KeyError:
            names = ", ".join(p.name for p in self.shader.properties) or "none"
            raise KeyError(f"shader '{self.shader.name}' has no property '{name}' "
                           f"(it has: {names})") from None

    def __getitem__(self, name: str) -> np.ndarray:
        """A copy of the value: (array length?, columns?, rows?), bool as 0/1."""
        return self._view(name).copy()

    def __setitem__(self, name: str, value: float | Sequence | np.ndarray) -> None:
        view = self._view(name)
        prop = self.shader.property(name)
        array = np.asarray(value, dtype=np.float64)
        if array.shape != view.shape and not (array.size == 1 and view.size == 1):
            raise MaterialValueError(
                f"'{name}' is {prop.type.shlb}, shape {view.shape}; got shape {array.shape}")
        array = array.reshape(view.shape)
        if not np.isfinite(array).all():
            raise MaterialValueError(f"'{name}' must be finite, got {value!r}")
        scalar = prop.type.element.scalar
        if scalar != "float" and not (array == np.round(array)).all():
            raise MaterialValueError(f"'{name}' is {prop.type.shlb}: whole numbers only")
        if scalar == "bool" and not np.isin(array, (0, 1)).all():
            raise MaterialValueError(f"'{name}' is bool: true/false or 0/1 only")
        if scalar == "uint" and (array < 0).any():
            raise MaterialValueError(f"'{name}' is {prop.type.shlb}: cannot be negative")
        self._check_range(prop, array)
        view[...] = array
        self.version += 1

    def bound_value(self, bound: Bound) -> float:
        """A range bound now: one naming a property follows that property's value."""
        def current(ref: Reference) -> Value:
            return Value((float(self._view(ref.name).reshape(-1)[0]),), "float")
        return float(evaluate(bound.expr, current).components[0])

    def _check_range(self, prop: Property, array: np.ndarray) -> None:
        if prop.range is None:
            return
        low, high = self.bound_value(prop.range.min), self.bound_value(prop.range.max)
        if (array < low).any() or (array > high).any():
            raise MaterialValueError(
                f"'{prop.name}' must be within {low:g}..{high:g}, got {array.tolist()}")

    def set_shader(self, shader: Shader) -> None:
        """Switch shaders, keeping the values of properties with the same name and type
        (and within the new range); the others start at the new shader's defaults."""
        kept = {p.name: (p.type, self[p.name]) for p in self.shader.properties}
        self._use(shader)
        fill_defaults(self.buffer, self.layout)
        for prop in shader.properties:
            old = kept.get(prop.name)
            if old is not None and old[0] == prop.type:
                self._view(prop.name)[...] = old[1]
        # A kept value outside the new shader's range goes back to the new default.
        for prop in shader.properties:
            try:
                self._check_range(prop, self[prop.name])
            except MaterialValueError:
                self._view(prop.name)[...] = np.asarray(prop.default).reshape(
                    self._view(prop.name).shape)
        self.version += 1

    def tobytes(self) -> bytes:
        return self.buffer.tobytes()
