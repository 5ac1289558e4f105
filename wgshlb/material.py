"""A Material: one shader's property values, kept in the std140 bytes the GPU reads, every
value within its current range after every change (the rule of wgshlb.language.values).
Writes, clamping, whole updates, shader switches, parking, snapshots, textures and the
root: README, "The renderer" (the Material API).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wgshlb.changes import ChangeCounter
from wgshlb.language.expressions import Value, evaluate
from wgshlb.language.model import Bound, Property, Reference, Shader
from wgshlb.language.types import PropertyType, TextureType
from wgshlb.language.values import ValueRuleError, coerce, outside
from wgshlb.layout.block import BlockLayout, fill_defaults, layout_block, member_view
from wgshlb.texture.texture import Texture, TextureValueError, default_texture, texture_value


class MaterialValueError(ValueError):
    """A value that does not fit its property; `name` is the property to blame."""

    def __init__(self, name: str, message: str) -> None:
        super().__init__(f"'{name}': {message}")
        self.name = name
        self.reason = message


class MaterialValuesError(ValueError):
    """Every problem of an `update`, one MaterialValueError or KeyError per name."""

    def __init__(self, errors: dict[str, Exception]) -> None:
        super().__init__("; ".join(_message(e) for e in errors.values()))
        self.errors = errors


def _message(error: Exception) -> str:
    return error.args[0] if isinstance(error, KeyError) else str(error)


ParkKey = tuple[str, PropertyType | TextureType]


def _is_outside(array: np.ndarray, low: float, high: float) -> bool:
    """Whether any component is outside low..high, by the value rule's range test."""
    return bool(outside(array.reshape(-1).tolist(), low, high))


@dataclass(frozen=True)
class ShaderSwitch:
    """What `switch_shader` did with each value. Names are in the new shader's
    declaration order (dropped and unfit: in dependency order)."""

    kept: tuple[str, ...]  # same name and type in the shader left, and still in range
    restored: tuple[str, ...]  # taken back from the parked values
    dropped: tuple[str, ...]  # same name and type but outside the new range: the default
    unfit: tuple[str, ...]  # parked values outside the new range: still parked, the default
    parked: tuple[tuple[str, str], ...]  # (name, type) of the values this switch parked


@dataclass(frozen=True, eq=False)
class MaterialState:
    """Everything a Material holds, captured by `Material.snapshot`. Equal states have the
    same Shader object, the same bytes and the same parked values."""

    shader: Shader
    data: bytes  # the whole numpy record, padding included
    parked: frozenset[tuple[str, PropertyType, str, tuple[int, ...], bytes]]
    textures: tuple[tuple[str, Texture], ...] = ()
    parked_textures: frozenset[tuple[str, TextureType, Texture]] = frozenset()

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, MaterialState) and self.shader is other.shader
                and self.data == other.data and self.parked == other.parked
                and self.textures == other.textures
                and self.parked_textures == other.parked_textures)

    __hash__ = None  # type: ignore[assignment]  # equal states need not be one object


# Every change to any Material: its `stamp` is the count at its last change.
CHANGES = ChangeCounter()


class Material:
    """Values of a shader's properties; `version` grows with every change, so a renderer
    uploads the buffer only when it differs from what the GPU has, and `stamp` says when
    (wgshlb.changes), so a frame that changed no material asks none of them."""

    def __init__(self, shader: Shader, root: Path | None = None) -> None:
        """Raises MaterialValueError when a default image of `shader` cannot be used (one
        outside `root`, when given, is not opened)."""
        self.root = root
        self.version = 0
        self.stamp = CHANGES.stamp()
        self._parked: dict[ParkKey, np.ndarray | Texture] = {}
        self._textures = self._default_textures(shader)
        self._use(shader)
        fill_defaults(self.buffer, self.layout)

    def _changed(self) -> None:
        self.version += 1
        self.stamp = CHANGES.stamp()

    def _default_textures(self, shader: Shader) -> dict[str, Texture]:
        textures = {}
        for prop in shader.textures:
            try:
                textures[prop.name] = default_texture(shader, prop, self.root)
            except TextureValueError as error:
                raise MaterialValueError(prop.name, str(error)) from None
        return textures

    def _use(self, shader: Shader) -> None:
        self.shader = shader
        self.layout: BlockLayout = layout_block(shader.properties)
        self.buffer = np.zeros((), self.layout.dtype())
        # The properties whose range names others, bounds first: what a write can move.
        self._dependent = [shader.property(n) for n in shader.dependencies
                           if shader.bound_names(n)]

    def _property(self, name: str) -> Property:
        try:
            return self.shader.property(name)
        except KeyError:
            names = ", ".join(p.name for p in self.shader.declarations()) or "none"
            raise KeyError(f"shader '{self.shader.name}' has no property '{name}' "
                           f"(it has: {names})") from None

    def _view(self, name: str, buffer: np.ndarray | None = None) -> np.ndarray:
        return member_view(self.buffer if buffer is None else buffer, self.layout.member(name))

    def __getitem__(self, name: str) -> np.ndarray | Texture:
        """A copy of the value: (array length?, columns?, rows?), bool as 0/1; a texture
        property's Texture."""
        if name in self._textures:
            return self._textures[name]
        self._property(name)
        return self._view(name).copy()

    @property
    def textures(self) -> dict[str, Texture]:
        """The texture properties' values, in declaration order."""
        return dict(self._textures)

    def _texture(self, name: str, value: object) -> Texture:
        try:
            return texture_value(value, self._textures[name], Path.cwd(), self.root)
        except TextureValueError as error:
            raise MaterialValueError(name, str(error)) from None

    def __setitem__(self, name: str, value: object) -> None:
        self.set(name, value)

    def _coerce(self, prop: Property, value: object) -> np.ndarray:
        try:
            components = coerce(prop.type, value)
        except ValueRuleError as error:
            raise MaterialValueError(prop.name, str(error)) from None
        return np.asarray(components).reshape(prop.type.shape)

    # --- ranges ---

    def bound_value(self, bound: Bound, buffer: np.ndarray | None = None) -> float:
        """A range bound now: one naming a property follows that property's value."""
        def current(ref: Reference) -> Value:
            prop = self.shader.property(ref.name)
            number = self._view(ref.name, buffer).reshape(-1)[0].item()
            # The same kinds as when the checker evaluated it: `n / 2` of an int truncates.
            return Value((number,), "float" if prop.type.element.scalar == "float" else "int")
        return float(evaluate(bound.expr, current).components[0])

    def current_range(self, name: str, buffer: np.ndarray | None = None) -> tuple[float, float] \
            | None:
        """(min, max) of property `name` given the values in `buffer` (default: this one);
        None where it has none (a texture's)."""
        if name in self._textures:
            return None
        prop_range = self._property(name).range
        if prop_range is None:
            return None
        return (self.bound_value(prop_range.min, buffer),
                self.bound_value(prop_range.max, buffer))

    @staticmethod
    def _fit(prop: Property, low: float, high: float) -> tuple[float, float] | None:
        """The range a value of `prop` can take: whole ends for integers; None if empty."""
        if prop.type.element.scalar != "float":
            low, high = math.ceil(low), math.floor(high)
        return None if low > high else (low, high)

    @staticmethod
    def _describe_range(low: float, high: float) -> str:
        return f"{low:g}..{high:g}"

    @staticmethod
    def _show(array: np.ndarray) -> str:
        """A stored value for a message: float32 components printed as written (0.3)."""
        texts = [f"{v:.7g}" if isinstance(v, float) else str(v)
                 for v in array.reshape(-1).tolist()]
        return texts[0] if len(texts) == 1 else f"[{', '.join(texts)}]"

    def _check_range(self, prop: Property, array: np.ndarray) -> None:
        prop_range = self.current_range(prop.name)
        if prop_range is None:
            return
        low, high = prop_range
        if _is_outside(array, low, high):
            raise MaterialValueError(prop.name, f"must be within "
                                     f"{self._describe_range(low, high)}, got {self._show(array)}")

    # --- writes ---

    def set(self, name: str, value: object) -> dict[str, np.ndarray]:
        """Write one value; returns the dependents clamped into their moved ranges."""
        if name in self._textures:
            self._textures[name] = self._texture(name, value)
            self._changed()
            return {}
        prop = self._property(name)
        array = self._coerce(prop, value)
        self._check_range(prop, array)
        before = self.buffer.copy()
        self._view(name)[...] = array
        try:
            clamped = self._clamp_dependents(name)
        except MaterialValueError:
            self.buffer[...] = before
            raise
        self._changed()
        return clamped

    def _clamp_dependents(self, written: str) -> dict[str, np.ndarray]:
        clamped: dict[str, np.ndarray] = {}
        for prop in self._dependent:
            low, high = self.current_range(prop.name)
            fitted = self._fit(prop, low, high)
            if fitted is None:
                raise MaterialValueError(written, f"this value would leave '{prop.name}' an "
                                         f"empty range {self._describe_range(low, high)}")
            view = self._view(prop.name)
            if _is_outside(view, *fitted):
                view[...] = np.clip(view, *fitted)
                clamped[prop.name] = view.copy()
        return clamped

    def update(self, values: Mapping[str, object]) -> None:
        """Write several values, checked as a whole; raises MaterialValuesError naming
        every problem (and writes nothing) if any value or range does not fit."""
        errors: dict[str, Exception] = {}
        arrays: dict[str, np.ndarray] = {}
        textures: dict[str, Texture] = {}
        for name, value in values.items():
            try:
                if name in self._textures:
                    textures[name] = self._texture(name, value)
                else:
                    arrays[name] = self._coerce(self._property(name), value)
            except (KeyError, MaterialValueError) as error:
                errors[name] = error
        buffer = self.buffer.copy()
        for name, array in arrays.items():
            self._view(name, buffer)[...] = array
        for prop in self.shader.properties:
            problem = self._range_problem(prop, buffer, arrays)
            if problem is not None and problem.name not in errors:
                errors[problem.name] = problem
        if errors:
            raise MaterialValuesError(errors)
        self.buffer[...] = buffer
        self._textures.update(textures)
        self._changed()

    def _range_problem(self, prop: Property, buffer: np.ndarray,
                       written: Mapping[str, np.ndarray]) -> MaterialValueError | None:
        """Why `prop` is outside its range in `buffer`, blamed on the written value that
        put it there: its own, or else a bound's. A written value is compared as given,
        before float32 rounding, as `set` compares it (-1e-139 is below 0, though it is
        stored as -0.0); bounds follow the stored values of what they name."""
        prop_range = self.current_range(prop.name, buffer)
        if prop_range is None:
            return None
        low, high = prop_range
        view = written.get(prop.name)
        if view is None:
            view = self._view(prop.name, buffer)
        if self._fit(prop, low, high) is not None and not (
                _is_outside(view, low, high)):
            return None
        where = f"{self._describe_range(low, high)}"
        if prop.name in written:
            return MaterialValueError(prop.name, f"must be within {where}, got {self._show(view)}")
        bounds = [n for n in self.shader.bound_names(prop.name) if n in written]
        blamed = bounds[0] if bounds else prop.name
        return MaterialValueError(blamed, f"puts '{prop.name}' ({self._show(view)}) outside its "
                                          f"range {where}")

    def set_shader(self, shader: Shader) -> list[str]:
        """Switch shaders, keeping the values of properties with the same name and type
        that fit; returns the names of those whose values were not kept."""
        return list(self.switch_shader(shader).dropped)

    def switch_shader(self, shader: Shader) -> ShaderSwitch:
        """Switch shaders as `set_shader` does, parking the values the new shader has no
        property for and taking back parked values it has one for; says what it did."""
        textures = self._default_textures(shader)  # may refuse: before anything changes
        old = {p.name: (p.type, self._view(p.name).copy()) for p in self.shader.properties}
        old_textures = {t.name: (t.type, self._textures[t.name]) for t in self.shader.textures}
        wanted = {(p.name, p.type) for p in shader.declarations()}
        parked = dict(self._parked)
        newly_parked: list[tuple[str, str]] = []
        for name, (prop_type, value) in (*old.items(), *old_textures.items()):
            if (name, prop_type) not in wanted:
                parked[(name, prop_type)] = value
                newly_parked.append((name, prop_type.shlb))
        # Textures have no range: one of the same name and type is kept, or comes back.
        kept_textures, restored_textures = [], []
        for prop in shader.textures:
            if prop.name in old_textures and old_textures[prop.name][0] == prop.type:
                kept_textures.append(prop.name)
                textures[prop.name] = old_textures[prop.name][1]
            elif (prop.name, prop.type) in parked:
                restored_textures.append(prop.name)
                textures[prop.name] = parked.pop((prop.name, prop.type))
        self._textures = textures
        self._use(shader)
        fill_defaults(self.buffer, self.layout)
        # In declaration order. The order of these writes does not matter: each is a
        # stored value, and _settle_switch then checks them in dependency order, so a
        # dependent's range is judged by its bound's kept value.
        carried: list[str] = []
        restored: list[str] = []
        for prop in shader.properties:
            if prop.name in old and old[prop.name][0] == prop.type:
                carried.append(prop.name)
                self._view(prop.name)[...] = old[prop.name][1]
            elif (prop.name, prop.type) in parked:
                restored.append(prop.name)
                self._view(prop.name)[...] = parked[(prop.name, prop.type)]
        reset = self._settle_switch(set(carried) | set(restored))
        if reset is None:  # kept bounds contradict each other: all start from defaults
            fill_defaults(self.buffer, self.layout)
            reset = carried + restored
        dropped = tuple(n for n in reset if n in carried)
        unfit = tuple(n for n in reset if n in restored)
        for name in restored:
            if name not in unfit:
                del parked[(name, shader.property(name).type)]
        self._parked = parked
        self._changed()
        order = {p.name: i for i, p in enumerate(shader.declarations())}
        kept = [n for n in carried if n not in dropped] + kept_textures
        restored = [n for n in restored if n not in unfit] + restored_textures
        return ShaderSwitch(tuple(sorted(kept, key=order.__getitem__)),
                            tuple(sorted(restored, key=order.__getitem__)), dropped, unfit,
                            tuple(newly_parked))

    @property
    def parked(self) -> dict[ParkKey, np.ndarray | Texture]:
        """Copies of the parked values by (name, type), shaped as the type's values (a
        Texture, which does not change, for a texture)."""
        return {key: value if isinstance(value, Texture) else value.copy()
                for key, value in self._parked.items()}

    def snapshot(self) -> MaterialState:
        """Everything this Material holds, for `restore`."""
        values = {k: v for k, v in self._parked.items() if not isinstance(v, Texture)}
        return MaterialState(self.shader, self.buffer.tobytes(), frozenset(
            (name, prop_type, value.dtype.str, value.shape, value.tobytes())
            for (name, prop_type), value in values.items()),
            tuple(self._textures.items()), frozenset(
            (name, texture_type, value) for (name, texture_type), value in self._parked.items()
            if isinstance(value, Texture)))

    def restore(self, state: MaterialState) -> None:
        """Put back exactly what `snapshot` captured (this Material stays the same object,
        so what keys GPU objects by it needs no change); `version` grows."""
        if state.shader is not self.shader:
            self._use(state.shader)
        # Byte for byte: numpy copies a record with padding field by field, leaving the
        # padding bytes uninitialised, and then tobytes() would differ.
        self.buffer.reshape(-1).view(np.uint8)[:] = np.frombuffer(state.data, np.uint8)
        self._parked = {(name, prop_type): np.frombuffer(data, dtype).reshape(shape).copy()
                        for name, prop_type, dtype, shape, data in state.parked}
        self._parked.update({(name, texture_type): texture
                             for name, texture_type, texture in state.parked_textures})
        self._textures = dict(state.textures)
        self._changed()

    def _settle_switch(self, carried: set[str]) -> list[str] | None:
        """Bounds first: a carried value outside its range takes the default, a default
        outside (moved by a carried bound) is clamped. None when a range is empty."""
        dropped: list[str] = []
        for name in self.shader.dependencies:
            prop = self.shader.property(name)
            prop_range = self.current_range(name)
            if prop_range is None:
                continue
            fitted = self._fit(prop, *prop_range)
            if fitted is None:
                return None
            view = self._view(name)
            if _is_outside(view, *fitted):
                if name in carried:
                    dropped.append(name)
                    view[...] = np.asarray(prop.default).reshape(view.shape)
                view[...] = np.clip(view, *fitted)
        return dropped

    def tobytes(self) -> bytes:
        """The block's bytes: `layout.size` of them, a multiple of 16 (none for a shader
        without properties, whose numpy record still has an itemsize of 1)."""
        return self.buffer.tobytes()[: self.layout.size]
