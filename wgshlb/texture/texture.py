"""One rule for texture values: what a texture property takes, from a `.shlb` default, a
scene file or the Material API, and the Texture it becomes.

A texture property takes
- a path (str or PathLike): an image file, relative to the folder the value comes from
  (the .shlb file's for defaults, the scene file's for scenes, the working folder for
  the API); sRGB (a color map), default sampling;
- a table `{file, filter, wrap, srgb, mipmaps}` (a scene file's inline table, or a dict):
  the keys given replace those of the texture it starts from (the property's default);
- an array (H, W[, 3|4]) of uint8 or of floats in 0..1: an image made in code, linear;
- a Texture, as it is.
Defaults: linear filtering with mipmaps, repeat, sRGB for files; solid colors and arrays
are linear (their numbers are what the shader reads back).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from wgshlb import budget, files
from wgshlb.diagnostics import Diagnostic, at
from wgshlb.language.library import is_shipped
from wgshlb.language.model import Shader, TextureProperty
from wgshlb.texture.images import (
    Image,
    ImageError,
    array_image,
    load_image,
    mip_chain_bytes,
    solid_image,
)

FILTERS = ("linear", "nearest")
WRAPS = ("repeat", "clamp", "mirror")
SETTINGS = ("file", "filter", "wrap", "srgb", "mipmaps")  # the keys of a texture table


class TextureValueError(ValueError):
    """A value a texture property does not take; the message says why."""


@dataclass(frozen=True)
class Sampling:
    """How a texture is sampled: its sampler's filters and address mode."""

    filter: str = "linear"  # of magnification, minification and between mip levels
    wrap: str = "repeat"
    mipmaps: bool = True  # False: level 0 only


@dataclass(frozen=True, eq=False)
class Texture:
    """A texture property's value: an image, how its texels are read, and the file it came
    from (None for solid colors and arrays): as written, and resolved, which a saved scene
    names relative to itself."""

    image: Image
    srgb: bool = False
    sampling: Sampling = Sampling()
    file: str | None = None
    path: Path | None = None

    @property
    def key(self) -> tuple:
        """Equal for textures that sample the same: the same image and settings."""
        return self.image.key, self.srgb, self.sampling

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Texture) and self.key == other.key

    def __hash__(self) -> int:
        return hash(self.key)


# What a loaded image keeps, per byte of its RGBA8 mip chain: level 0 in the image cache
# (3/4 of the chain) and the chain on the GPU; and what decoding it and making the chain
# pass through on top (rendering one peaks at 2.1x its chain: README, "Memory budget").
_IMAGE_KEPT = 1.75
_IMAGE_BUILDING = 0.5


def texture_bytes(texture: Texture) -> int:
    """What a loaded texture keeps (see _IMAGE_KEPT)."""
    return int(_IMAGE_KEPT * mip_chain_bytes(texture.image.width, texture.image.height))


def budget_key(texture: Texture) -> Hashable:
    """What the memory budget counts a texture's image under: its file (as load_image's
    reservation does), else the image itself."""
    return ("image", str(texture.path)) if texture.path is not None else texture.image


def _reserve_image(resolved: Path) -> Callable[[str, int], None]:
    """load_image's reservation of an image file on the active budget (wgshlb.budget)."""
    def reserve(shown: str, chain: int) -> None:
        budget.reserve(("image", str(resolved)), f"image {shown}", int(_IMAGE_KEPT * chain),
                       int(_IMAGE_BUILDING * chain))
    return reserve


def file_texture(path: str | os.PathLike[str], base: Path, root: Path | None = None,
                 sampling: Sampling = Sampling()) -> Texture:
    """An image file's texture (sRGB: a color map), the path relative to `base`."""
    shown = os.fspath(path)
    try:
        resolved = files.confine(base / shown, root, shown=shown)
        image = load_image(resolved, shown=shown, reserve=_reserve_image(resolved))
        return Texture(image, True, sampling, shown, resolved)
    except (files.PathRefused, ImageError, budget.BudgetError) as error:
        raise TextureValueError(str(error)) from None


def _choice(table: Mapping, key: str, choices: tuple[str, ...], default: str) -> str:
    value = table.get(key, default)
    if value not in choices:
        raise TextureValueError(f"{key}: expected one of {', '.join(choices)}, got {value!r}")
    return value


def _flag(table: Mapping, key: str, default: bool) -> bool:
    value = table.get(key, default)
    if not isinstance(value, bool):
        raise TextureValueError(f"{key}: expected true or false, got {value!r}")
    return value


def _from_table(table: Mapping, start: Texture, base: Path, root: Path | None) -> Texture:
    unknown = [k for k in table if k not in SETTINGS]
    if unknown:
        raise TextureValueError(f"unknown key '{unknown[0]}' (known: {', '.join(SETTINGS)})")
    texture = start
    if "file" in table:
        file = table["file"]
        if not isinstance(file, str) or not file.strip():
            raise TextureValueError(f"file: expected an image path, got {file!r}")
        texture = file_texture(file, base, root, start.sampling)
    sampling = Sampling(_choice(table, "filter", FILTERS, texture.sampling.filter),
                        _choice(table, "wrap", WRAPS, texture.sampling.wrap),
                        _flag(table, "mipmaps", texture.sampling.mipmaps))
    return replace(texture, srgb=_flag(table, "srgb", texture.srgb), sampling=sampling)


def texture_value(value: object, start: Texture, base: Path, root: Path | None = None,
                  ) -> Texture:
    """The Texture `value` stands for (see the module's docstring). `start` is what a
    table's missing keys come from; relative paths are taken from `base`, and with a
    `root` must lie inside it. Raises TextureValueError."""
    if isinstance(value, Texture):
        return value
    if isinstance(value, str | os.PathLike):
        if not os.fspath(value).strip():
            raise TextureValueError("expected an image path, got an empty string")
        return file_texture(value, base, root)
    if isinstance(value, Mapping):
        return _from_table(value, start, base, root)
    if isinstance(value, np.ndarray | list | tuple):
        try:
            return Texture(array_image(value), False, start.sampling)
        except ImageError as error:
            raise TextureValueError(str(error)) from None
    raise TextureValueError(f"a texture takes an image path, a table of {', '.join(SETTINGS)} "
                            f"or an array of pixels, not {type(value).__name__}")


def shader_folder(shader: Shader) -> Path:
    """The folder a shader's default image files are relative to."""
    return Path(shader.source.path).parent


def default_texture(shader: Shader, prop: TextureProperty, root: Path | None = None,
                    ) -> Texture:
    """A texture property's default: its image file (sRGB), else its solid color.
    Raises TextureValueError when the file cannot be used."""
    if prop.file is None:
        return Texture(solid_image(prop.color))
    # A shipped shader's image is the package's own, not a path a scene names: --root
    # does not confine it.
    confined = None if is_shipped(shader.source.path) else root
    return file_texture(prop.file, shader_folder(shader), confined)


def default_problems(shader: Shader, root: Path | None = None) -> list[Diagnostic]:
    """Each default image file of `shader` that cannot be used, at its declaration."""
    problems = []
    for prop in shader.textures:
        try:
            default_texture(shader, prop, root)
        except TextureValueError as error:
            problems.append(at(shader.source, prop.offset, f"texture '{prop.name}': {error}"))
    return problems
