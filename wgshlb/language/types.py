"""The property types a .shlb file may declare. How a target stores each in a uniform
block is its storage policy's business (layout/storage.py)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ValueType:
    """A scalar, vector or column-major matrix type of the .shlb language."""

    name: str  # as written in .shlb: float, vec3, color, mat3, bool...
    scalar: str  # float | int | uint | bool
    columns: int  # 1 for scalars and vectors
    rows: int  # vector size, or rows of a matrix

    @property
    def components(self) -> int:
        return self.columns * self.rows

    @property
    def is_matrix(self) -> bool:
        return self.columns > 1

    @property
    def glsl(self) -> str:
        """The type the method code sees (`color` is a vec4)."""
        return "vec4" if self.name == "color" else self.name


def _vector_name(scalar: str, n: int) -> str:
    prefix = {"float": "", "int": "i", "uint": "u"}[scalar]
    return f"{prefix}vec{n}"


def _build_types() -> dict[str, ValueType]:
    types: dict[str, ValueType] = {}
    for scalar in ("float", "int", "uint", "bool"):
        types[scalar] = ValueType(scalar, scalar, 1, 1)
    for scalar in ("float", "int", "uint"):
        for n in (2, 3, 4):
            name = _vector_name(scalar, n)
            types[name] = ValueType(name, scalar, 1, n)
    types["color"] = ValueType("color", "float", 1, 4)
    for n in (2, 3, 4):
        types[f"mat{n}"] = ValueType(f"mat{n}", "float", n, n)
    return types


TYPES: dict[str, ValueType] = _build_types()


@dataclass(frozen=True)
class PropertyType:
    """A property's type: a value type, or a fixed-size 1-D array of one."""

    element: ValueType
    array_length: int = 0  # 0: not an array

    @property
    def components(self) -> int:
        return self.element.components * max(self.array_length, 1)

    @property
    def shape(self) -> tuple[int, ...]:
        """A value's natural shape: (array length?, columns?, rows?), size-1 axes dropped."""
        element = self.element
        return tuple(n for n, kept in ((self.array_length, self.array_length > 0),
                                       (element.columns, element.is_matrix),
                                       (element.rows, element.rows > 1)) if kept)

    @property
    def shlb(self) -> str:
        suffix = f"[{self.array_length}]" if self.array_length else ""
        return self.element.name + suffix

    @property
    def glsl(self) -> str:
        suffix = f"[{self.array_length}]" if self.array_length else ""
        return self.element.glsl + suffix


@dataclass(frozen=True)
class TextureType:
    """A texture property's type: an image sampled by the method code, bound beside the
    material block rather than stored in it."""

    name: str  # as written in .shlb: sampler2D
    dimension: str  # "2D"

    @property
    def shlb(self) -> str:
        return self.name


TEXTURE_TYPES: dict[str, TextureType] = {"sampler2D": TextureType("sampler2D", "2D")}

# The GLSL functions that take a 2D sampler as their first argument: the only places
# method code may name a texture property (`texture(material.albedoMap, gTexCoord)`).
SAMPLING_FUNCTIONS = frozenset({
    "texture", "textureLod", "textureSize", "texelFetch", "textureGrad", "textureOffset",
    "textureLodOffset", "textureGradOffset", "texelFetchOffset", "textureProj",
    "textureProjLod", "textureProjGrad", "textureProjOffset", "textureProjLodOffset",
    "textureProjGradOffset", "textureQueryLevels", "textureQueryLod", "textureGather",
    "textureGatherOffset",
})
