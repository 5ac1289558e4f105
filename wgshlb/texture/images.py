"""Images for texture properties: files decoded by Pillow, solid colors and arrays, each an
RGBA8 picture whose row 0 is its top row, plus the mip chain the renderer uploads.

Files: only the formats of DECODED_FORMATS are decoded, told by the file's content (Pillow's
`formats=`), never by its name: Pillow's EPS reader runs Ghostscript, and other readers
parse rare formats. Any mode those give becomes RGBA8 (the first frame of an animation;
EXIF orientation is not applied, the rows are as stored). Gray wider than 8 bit (I;16, and
I as 16-bit data, as Pillow's PPM/PGM reader gives it) is scaled by 255/65535 and rounded;
16-bit RGB(A)/LA PNGs come from Pillow already reduced to their high byte (within 1 of
that); F (float) is taken as 0..1, like float arrays. Sizes are checked before the pixels
are decoded, and every failure is one ImageError sentence that names the path.

Memory: the decoded picture is converted to RGBA8 in bands of rows, straight into the
Image's array, and the file's bytes are let go once decoded; mip levels are made in bands
too (see mip_chain). So one image costs its Pillow picture and its RGBA8 array at the peak
of a load, and its RGBA8 chain and a few MiB of float64 bands while the chain is made.

Loaded files are cached by what identifies their content on disk (real path, mtime, size,
inode), in an LRU bounded by pixel bytes, so a scene that names one image many times, or
a re-render, decodes it once.
"""

from __future__ import annotations

import functools
import hashlib
import io
import numbers
import os
import threading
import warnings
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import PIL.Image

from wgshlb import files

__all__ = [
    "DECODED_FORMATS",
    "MAX_IMAGE_SIDE",
    "Image",
    "ImageError",
    "array_image",
    "clear_image_cache",
    "linear_to_srgb",
    "load_image",
    "mip_chain",
    "mip_chain_bytes",
    "mip_level_count",
    "solid_image",
    "srgb_to_linear",
]

# WebGPU's default maxTextureDimension2D: the limit of the device wgshlb creates (it asks
# for no higher limits), so a larger image could never be uploaded.
MAX_IMAGE_SIDE = 8192

# The formats decoded, by Pillow's names: raster formats it decodes itself, in process,
# with no other program (its EPS reader runs Ghostscript) and each told by magic bytes.
# PNG and JPEG are what textures usually are; BMP, GIF, TIFF (libtiff, linked into
# Pillow) and PPM (PBM/PGM/PPM) are kept for the modes they carry (16-bit gray PGM, float
# and CMYK TIFF). TGA is left out: it has no magic bytes, so any file could pass for one.
DECODED_FORMATS = ("PNG", "JPEG", "BMP", "GIF", "TIFF", "PPM")
_PREFIX = 16  # the bytes Pillow's format checks look at

_BAND_BYTES = 4 * files.MIB  # RGBA8 bytes converted at a time

_CACHE_BYTES = 1024 * files.MIB  # pixel bytes the file cache keeps at most
_SOLID_CACHE = 256  # solid colors kept (each is 4 bytes)


class ImageError(ValueError):
    """An image that cannot be used: one sentence that names it and says why."""


@dataclass(frozen=True, eq=False)
class Image:
    """An RGBA8 picture: `pixels` is (H, W, 4) uint8, C-contiguous and read-only, row 0 the
    top row. `source` names it in messages; equal `key`s mean the same content."""

    pixels: np.ndarray
    source: str
    key: tuple

    def __post_init__(self) -> None:
        shape = self.pixels.shape
        if self.pixels.dtype != np.uint8 or len(shape) != 3 or shape[2] != 4 or 0 in shape:
            raise ValueError(f"Image pixels must be (H, W, 4) uint8, not {shape} "
                             f"{self.pixels.dtype}")
        if self.pixels.flags.writeable or not self.pixels.flags.c_contiguous:
            # A private copy: no one else holds a reference that can change the content.
            object.__setattr__(self, "pixels", _frozen(np.array(self.pixels, order="C")))

    @property
    def width(self) -> int:
        return self.pixels.shape[1]

    @property
    def height(self) -> int:
        return self.pixels.shape[0]


def _frozen(pixels: np.ndarray) -> np.ndarray:
    pixels = np.ascontiguousarray(pixels)
    pixels.flags.writeable = False
    return pixels


def _size_problem(width: int, height: int) -> str | None:
    if width < 1 or height < 1:
        return f"{width} x {height} pixels has no pixels"
    if width > MAX_IMAGE_SIDE or height > MAX_IMAGE_SIDE:
        return (f"{width} x {height} pixels is larger than the device allows "
                f"(at most {MAX_IMAGE_SIDE} a side)")
    return None


# --------------------------------------------------------------------------- files

_cache: OrderedDict[str, Image] = OrderedDict()  # real path -> its latest Image, LRU first
_cache_bytes = 0
_cache_lock = threading.Lock()
# warnings.catch_warnings swaps process-wide state: two threads inside it at once could
# leave Pillow's warnings ignored for good, so decodes take turns.
_decode_lock = threading.Lock()


def clear_image_cache() -> None:
    """Forget every cached image (files and solid colors)."""
    global _cache_bytes
    with _cache_lock:
        _cache.clear()
        _cache_bytes = 0
    _solid.cache_clear()


def _cached(real: str, key: tuple) -> Image | None:
    with _cache_lock:
        image = _cache.get(real)
        if image is None or image.key != key:
            return None
        _cache.move_to_end(real)
        return image


def _remember(real: str, image: Image) -> None:
    global _cache_bytes
    with _cache_lock:
        previous = _cache.pop(real, None)  # an older version of the file is never read again
        if previous is not None:
            _cache_bytes -= previous.pixels.nbytes
        _cache[real] = image
        _cache_bytes += image.pixels.nbytes
        while _cache_bytes > _CACHE_BYTES:
            _, oldest = _cache.popitem(last=False)
            _cache_bytes -= oldest.pixels.nbytes


def load_image(path: Path, shown: str | None = None,
               reserve: Callable[[str, int], None] | None = None) -> Image:
    """The image in the file at `path`; `shown` is how messages name it (default the path).
    A file already loaded, unchanged since, gives the same Image (with the `source` of its
    first load). `reserve(shown, bytes)` is called with the bytes of the image's RGBA8 mip
    chain once the header gives its size and before any pixel is decoded (for an image
    the cache gives, before it is given: a load that uses it holds it too); should it
    raise, nothing is decoded and its exception propagates. Raises ImageError."""
    name = shown if shown is not None else str(path)
    try:
        # The key comes from a stat before the read: should the file change meanwhile, the
        # next load sees a new key and reads it again, where a stat after the read could
        # pin old pixels to the new file's key.
        info = os.stat(path)
    except OSError as error:
        # Where it was looked for: `shown` is the path as its scene or shader wrote it.
        searched = os.path.realpath(path)
        where = f" ({searched})" if searched != name else ""
        raise ImageError(f"cannot read image {name}{where}: {files.os_reason(error)}"
                         ) from None
    real = os.path.realpath(path)
    key = ("file", real, info.st_mtime_ns, info.st_size, info.st_ino)
    image = _cached(real, key)
    if image is not None:
        if reserve is not None:
            reserve(name, mip_chain_bytes(image.width, image.height))
        return image
    try:
        data = files.read_input(path, files.IMAGE_LIMIT)
    except files.ReadError as error:
        raise ImageError(f"cannot read image {name}: {error.reason}") from None
    if not data:
        raise ImageError(f"cannot read image {name}: the file is empty")
    stream = io.BytesIO(data)  # shares the bytes; closing it after the decode frees them
    del data
    image = Image(_decode(stream, name, reserve), name, key)
    _remember(real, image)
    return image


def _decode(stream: io.BytesIO, name: str,
            reserve: Callable[[str, int], None] | None) -> np.ndarray:
    with _decode_lock, warnings.catch_warnings():
        # Pillow warns of what it decodes anyway (DecompressionBombWarning, odd metadata);
        # the image either decodes or fails with an ImageError, so its warnings are noise.
        warnings.simplefilter("ignore")
        try:
            picture = PIL.Image.open(stream, formats=DECODED_FORMATS)
        except PIL.UnidentifiedImageError:
            raise ImageError(f"cannot read image {name}: {_unidentified(stream)}") from None
        except PIL.Image.DecompressionBombError as error:
            # Raised past 2 * MAX_IMAGE_PIXELS pixels, far more than 8192 x 8192.
            raise ImageError(f"cannot read image {name}: too large to decode ({error})"
                             ) from None
        except Exception as error:  # a plugin's parser failing on a damaged header
            raise ImageError(f"cannot read image {name}: not an image Pillow can read "
                             f"({_text(error)})") from None
        with picture:
            problem = _size_problem(*picture.size)  # from the header: nothing decoded yet
            if problem is not None:
                raise ImageError(f"cannot read image {name}: {problem}")
            if reserve is not None:
                reserve(name, mip_chain_bytes(*picture.size))
            try:
                picture.load()
                stream.close()  # the file's bytes: Pillow has what it needs
                return _rgba(picture)
            except Exception as error:  # Pillow's decoders raise OSError, ValueError, ...
                raise ImageError(f"cannot read image {name}: its {picture.format} data "
                                 f"cannot be decoded ({_text(error)})") from None


def _unidentified(stream: io.BytesIO) -> str:
    """Why a file none of DECODED_FORMATS opens is refused: the format Pillow's checks of
    its first bytes name (only those checks run: no other reader parses it), if any."""
    stream.seek(0)
    prefix = stream.read(_PREFIX)
    PIL.Image.init()  # every plugin registered, so that any format can be named
    for format_id in PIL.Image.ID:
        accept = PIL.Image.OPEN[format_id][1]
        if format_id in DECODED_FORMATS or accept is None:
            continue
        try:
            named = accept(prefix)
        except Exception:  # a check that reads past a short file's end names nothing
            continue
        if named:
            return (f"its format ({format_id}) is not one wgshlb decodes "
                    f"({', '.join(DECODED_FORMATS)})")
    # Pillow's text names the BytesIO object, not the file.
    return "not an image Pillow can read (cannot identify image file)"


def _text(error: Exception) -> str:
    return str(error) or type(error).__name__


def _rgba(picture: PIL.Image.Image) -> np.ndarray:
    """The first frame (where Pillow's open leaves an animation) as RGBA8, converted a
    band of rows at a time into the one array kept: a whole-picture conversion would hold
    the converted picture, its bytes and their array at once."""
    width, height = picture.size
    pixels = np.empty((height, width, 4), np.uint8)
    rows = max(1, _BAND_BYTES // (4 * width))
    for top in range(0, height, rows):
        bottom = min(height, top + rows)
        # A crop keeps the mode, palette and info (a transparency key) of the picture.
        pixels[top:bottom] = _band_rgba(picture.crop((0, top, width, bottom)))
    return _frozen(pixels)


def _band_rgba(picture: PIL.Image.Image) -> np.ndarray:
    mode = picture.mode
    if not (mode.startswith("I;16") or mode in ("I", "F")):
        # Pillow's own conversion: palettes, transparency keys, CMYK, premultiplied, ...
        return np.asarray(picture.convert("RGBA"))
    # Gray wider than 8 bit: Pillow's convert would clip it to 0..255, so it is scaled here.
    values = np.asarray(picture)
    if mode == "F":
        level = np.clip(np.nan_to_num(values.astype(np.float64), nan=0.0), 0.0, 1.0) * 255
    else:
        level = np.clip(values.astype(np.float64), 0, 65535) * (255 / 65535)
    pixels = np.empty(values.shape + (4,), np.uint8)
    pixels[..., :3] = np.rint(level)[..., None]
    pixels[..., 3] = 255
    transparent = picture.info.get("transparency")  # a PNG tRNS gray key
    if mode != "F" and isinstance(transparent, int):
        pixels[values == transparent, 3] = 0
    return pixels


# --------------------------------------------------------------------------- solid colors


def solid_image(rgba: Sequence[float]) -> Image:
    """A 1x1 image of one color, each component in 0..1 (rounded to the nearest 8-bit
    value); the same Image for colors of the same 8-bit value. Raises ImageError."""
    components = tuple(rgba)
    if len(components) != 4:
        raise ImageError(f"a solid color has 4 components (r, g, b, a), not {len(components)}")
    for c in components:
        if not isinstance(c, numbers.Real) or not 0.0 <= float(c) <= 1.0:
            raise ImageError(f"a solid color's components are numbers in 0..1, not {c!r}")
    r, g, b, a = (round(float(c) * 255) for c in components)
    return _solid(r, g, b, a)


@functools.lru_cache(maxsize=_SOLID_CACHE)
def _solid(r: int, g: int, b: int, a: int) -> Image:
    pixels = _frozen(np.array([[[r, g, b, a]]], np.uint8))
    # Named by its stored value, so every color of this 8-bit value reads the same.
    shown = ", ".join(f"{v / 255:.3g}" for v in (r, g, b, a))
    return Image(pixels, f"rgba({shown})", ("solid", r, g, b, a))


# --------------------------------------------------------------------------- arrays


def array_image(array: object) -> Image:
    """An image made in code: (H, W, 4) RGBA, (H, W, 3) RGB or (H, W) gray (both opaque),
    of uint8 or of floats in 0..1 (rounded to the nearest 8-bit value); row 0 is the top
    row. Raises ImageError."""
    try:
        values = np.asarray(array)
    except (TypeError, ValueError) as error:  # ragged nested lists
        raise ImageError(f"cannot use this array as an image: {_text(error)}") from None
    shape = values.shape
    if not (values.ndim == 2 or (values.ndim == 3 and shape[2] in (3, 4))):
        raise ImageError(f"cannot use an array of shape {shape} as an image: it must be "
                         f"(H, W), (H, W, 3) or (H, W, 4)")
    if values.size == 0:
        raise ImageError(f"cannot use an array of shape {shape} as an image: it is empty")
    height, width = shape[:2]
    problem = _size_problem(width, height)
    if problem is not None:
        raise ImageError(f"cannot use an array as an image: {problem}")
    if values.dtype.kind == "f":
        if not np.isfinite(values).all():
            raise ImageError("cannot use an array as an image: it holds NaN or infinity")
        if values.min() < 0 or values.max() > 1:
            raise ImageError(f"cannot use an array as an image: float values must lie in "
                             f"0..1, these span {values.min():g}..{values.max():g}")
        values = np.rint(values.astype(np.float64) * 255).astype(np.uint8)
    elif values.dtype != np.uint8:
        raise ImageError(f"cannot use an array of {values.dtype} as an image: it must be "
                         f"uint8 (0..255) or float (0..1)")
    pixels = np.empty((height, width, 4), np.uint8)
    if values.ndim == 2:
        pixels[..., :3] = values[..., None]
    else:
        pixels[..., :shape[2]] = values
    if values.ndim == 2 or shape[2] == 3:
        pixels[..., 3] = 255
    pixels = _frozen(pixels)
    key = ("array", hashlib.sha256(pixels.data).hexdigest(), pixels.shape)
    return Image(pixels, f"array {width}x{height}", key)


# --------------------------------------------------------------------------- mipmaps


def mip_level_count(width: int, height: int) -> int:
    """The levels of a full mip chain down to 1x1: floor(log2(max(width, height))) + 1."""
    if width < 1 or height < 1:
        raise ValueError(f"an image has at least 1x1 pixels, not {width}x{height}")
    return max(width, height).bit_length()


def mip_chain_bytes(width: int, height: int) -> int:
    """The bytes of the RGBA8 mip chain of a width x height image (mip_chain's levels)."""
    total = 0
    for _ in range(mip_level_count(width, height)):
        total += width * height * 4
        width, height = max(1, width // 2), max(1, height // 2)
    return total


def srgb_to_linear(values: np.ndarray) -> np.ndarray:
    """The sRGB EOTF (IEC 61966-2-1), encoded 0..1 to linear 0..1, in float64."""
    v = np.asarray(values, np.float64)
    return np.where(v <= 0.04045, v / 12.92, ((np.maximum(v, 0.04045) + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(values: np.ndarray) -> np.ndarray:
    """The inverse of srgb_to_linear: linear 0..1 to sRGB-encoded 0..1, in float64."""
    v = np.asarray(values, np.float64)
    return np.where(v <= 0.0031308, v * 12.92,
                    1.055 * np.maximum(v, 0.0031308) ** (1 / 2.4) - 0.055)


# The 256 linear values of the 8-bit sRGB codes: decoding is a table lookup.
_SRGB_DECODE = srgb_to_linear(np.arange(256) / 255)


def mip_chain(pixels: np.ndarray, srgb: bool) -> list[np.ndarray]:
    """Every mip level of an (H, W, 4) uint8 image, level 0 being `pixels` itself; each
    next level is max(1, w // 2) x max(1, h // 2), down to 1x1.

    A box filter: each texel of a level is the area-weighted mean of the texels of the
    level above that its footprint covers. For an even side that is 2 texels with weight
    1/2; for an odd side 2m+1 halved to m, texel i covers source texels 2i, 2i+1, 2i+2
    with weights (m - i, m, i + 1) / (2m + 1), the polyphase filter of NVIDIA's
    "Non-Power-of-Two Mipmapping". The filter is separable, so rows and columns are
    halved in turn. Levels are computed from the unrounded float64 level above and each
    rounded to nearest; with `srgb` the RGB channels are averaged in linear light, alpha
    (and everything without `srgb`) as stored.

    The float64 levels are made in bands of rows and each band is dropped once the level
    below has used it: a whole float64 level 1 would be twice the size of level 0."""
    if pixels.dtype != np.uint8 or pixels.ndim != 3 or pixels.shape[2] != 4:
        raise ValueError(f"mip_chain takes (H, W, 4) uint8 pixels, not {pixels.shape} "
                         f"{pixels.dtype}")
    above: _Rows = _Level0(pixels, srgb)
    levels = [pixels]
    for _ in range(1, mip_level_count(pixels.shape[1], pixels.shape[0])):
        level = _Level(above, srgb)
        levels.append(level.stored)
        above = level
    above.rows(0, above.height)  # the last level pulls every band of those above it
    return levels


# Source values per band of rows: a band's float64 temporaries stay in the CPU's cache,
# which makes a large image's chain several times faster than whole-array passes.
_BAND_VALUES = 1 << 18


class _Rows(Protocol):
    """A mip level's texels as float64 (linear RGB with `srgb`), a range of rows at a
    time: what the level below it is made from."""

    height: int
    width: int

    def rows(self, first: int, last: int) -> np.ndarray: ...

    def release(self, first: int) -> None:
        """The rows before `first` are not asked for again."""


class _Level0(_Rows):
    """Level 0: its stored texels, converted a band at a time."""

    def __init__(self, pixels: np.ndarray, srgb: bool) -> None:
        self.pixels, self.srgb = pixels, srgb
        self.height, self.width = pixels.shape[:2]

    def rows(self, first: int, last: int) -> np.ndarray:
        return _to_float(self.pixels[first:last], self.srgb)

    def release(self, first: int) -> None:
        pass  # converted afresh each time: nothing is kept


class _Level(_Rows):
    """A level below 0, made band by band from the level above as the level below asks
    for its rows: `stored` is filled as bands are made, and the float64 rows are kept
    only until the level below has used them."""

    def __init__(self, above: _Rows, srgb: bool) -> None:
        self.above, self.srgb = above, srgb
        self.height, self.width = max(1, above.height // 2), max(1, above.width // 2)
        self.stored = np.empty((self.height, self.width, 4), np.uint8)
        self.kept = np.empty((0, self.width, 4))  # float64 rows self.start on
        self.start = 0
        self.made = 0  # rows made so far
        self.band = max(1, _BAND_VALUES // (8 * above.width))  # rows made at a time

    def rows(self, first: int, last: int) -> np.ndarray:
        while self.made < last:
            self._make(self.made, min(self.height, self.made + self.band))
        return self.kept[first - self.start:last - self.start]

    def release(self, first: int) -> None:
        if first > self.start:
            self.kept = self.kept[first - self.start:]
            self.start = first

    def _make(self, first: int, last: int) -> None:
        source = self.above
        if source.height == 1:  # a side of 1 stays as it is
            band = source.rows(first, last)
        else:  # the rows 2i, 2i+1 of each row i, and 2i+2 when the side is odd
            band = source.rows(2 * first, 2 * last + source.height % 2)
        values = _halve(_halve(band, 0, source.height, first), 1, source.width, 0)
        self.stored[first:last] = _to_uint8(values, self.srgb)
        self.kept = np.concatenate((self.kept, values))
        self.made = last
        source.release(2 * last)  # where the next band's rows begin


def _to_float(pixels: np.ndarray, srgb: bool) -> np.ndarray:
    if not srgb:
        return pixels.astype(np.float64)
    values = _SRGB_DECODE.take(pixels)  # all four channels (faster than RGB alone) ...
    values[..., 3] = pixels[..., 3]  # ... then alpha as stored
    return values


def _to_uint8(values: np.ndarray, srgb: bool) -> np.ndarray:
    stored = np.clip(values, 0, 255)
    if srgb:
        stored[..., :3] = linear_to_srgb(np.clip(values[..., :3], 0.0, 1.0)) * 255
    return np.rint(stored).astype(np.uint8)


def _halve(values: np.ndarray, axis: int, n: int, first: int) -> np.ndarray:
    """`values` box-filtered along `axis` (see mip_chain): source texels 2 * first on of
    a side of n texels, to destination texels first on (as many as `values` covers)."""
    if n == 1:
        return values
    source = np.moveaxis(values, axis, 0)
    count = source.shape[0] // 2
    if n % 2 == 0:
        halved = source[0:2 * count:2] + source[1:2 * count:2]
        halved *= 0.5
    else:
        m = n // 2
        i = np.arange(first, first + count, dtype=np.float64)
        i = i.reshape((count,) + (1,) * (source.ndim - 1))
        halved = source[0:2 * count:2] * ((m - i) / n)
        halved += source[1:2 * count:2] * (m / n)
        halved += source[2:2 * count + 1:2] * ((i + 1) / n)
    return np.moveaxis(halved, 0, axis)
