"""wgshlb.texture.images against independent facts: files of every Pillow mode written
here (some byte by byte) with known pixels, refused files, the cache, solid colors and
arrays, mip chains against a float64 area average computed another way, the sRGB
formulas' known values; and the reference sampler of texture_reference.py by hand."""

from __future__ import annotations

import os
import struct
import warnings
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import texture_reference as ref
from conftest import hang_guard
from PIL import Image as PILImage

from wgshlb import files
from wgshlb.texture import images
from wgshlb.texture.images import (
    MAX_IMAGE_SIDE,
    Image,
    ImageError,
    array_image,
    clear_image_cache,
    linear_to_srgb,
    load_image,
    mip_chain,
    mip_level_count,
    solid_image,
    srgb_to_linear,
)


@pytest.fixture(autouse=True)
def fresh_cache() -> Iterator[None]:
    clear_image_cache()
    yield
    clear_image_cache()


@contextmanager
def no_warnings() -> Iterator[None]:
    """Any warning in the block fails the test (as `python -W error` would)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


def chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_bytes(width: int, height: int, depth: int, color: int, rows: list[bytes],
              extra: bytes = b"", idat: bytes | None = None) -> bytes:
    """A PNG written by hand (PNG spec: IHDR, optional chunks, IDAT of filter-0 rows)."""
    header = struct.pack(">IIBBBBB", width, height, depth, color, 0, 0, 0)
    data = idat if idat is not None else zlib.compress(b"".join(b"\0" + r for r in rows))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + extra + chunk(b"IDAT", data)
            + chunk(b"IEND", b""))


def pillow(path: Path) -> PILImage.Image:
    """The file as Pillow itself opens it (to check its mode), closed again."""
    with PILImage.open(path) as picture:
        picture.load()
        return picture


def pixels_of(path: Path) -> list[list[int]]:
    with no_warnings():
        return load_image(path).pixels.reshape(-1, 4).tolist()


def saved(tmp_path: Path, name: str, mode: str, size: tuple[int, int], data: list,
          **options: object) -> Path:
    picture = PILImage.new(mode, size)
    picture.putdata(data)
    path = tmp_path / name
    picture.save(path, **options)
    return path


# --------------------------------------------------------------------------- decoding


def test_8_bit_modes(tmp_path: Path) -> None:
    assert pixels_of(saved(tmp_path, "l.png", "L", (3, 1), [0, 100, 255])) == \
        [[0, 0, 0, 255], [100, 100, 100, 255], [255, 255, 255, 255]]
    assert pixels_of(saved(tmp_path, "la.png", "LA", (2, 1), [(10, 20), (200, 255)])) == \
        [[10, 10, 10, 20], [200, 200, 200, 255]]
    assert pixels_of(saved(tmp_path, "rgb.png", "RGB", (1, 1), [(1, 2, 3)])) == [[1, 2, 3, 255]]
    assert pixels_of(saved(tmp_path, "rgba.png", "RGBA", (1, 1), [(1, 2, 3, 4)])) == \
        [[1, 2, 3, 4]]
    assert pixels_of(saved(tmp_path, "one.png", "1", (2, 1), [0, 1])) == \
        [[0, 0, 0, 255], [255, 255, 255, 255]]


def test_rows_are_top_first(tmp_path: Path) -> None:
    path = saved(tmp_path, "rows.png", "RGB", (1, 2), [(255, 0, 0), (0, 0, 255)])
    with no_warnings():
        image = load_image(path)
    assert (image.width, image.height) == (1, 2)
    assert image.pixels[0, 0].tolist() == [255, 0, 0, 255]  # the top row, red


def test_palette_with_transparency(tmp_path: Path) -> None:
    picture = PILImage.new("P", (3, 1))
    picture.putpalette([255, 0, 0, 0, 255, 0, 0, 0, 255])
    picture.putdata([0, 1, 2])
    path = tmp_path / "palette.png"
    picture.save(path, transparency=1)  # a tRNS chunk: entry 1 fully transparent
    assert pixels_of(path) == [[255, 0, 0, 255], [0, 255, 0, 0], [0, 0, 255, 255]]


def test_16_bit_gray_png_is_scaled_not_clipped(tmp_path: Path) -> None:
    path = tmp_path / "gray16.png"
    path.write_bytes(png_bytes(4, 1, 16, 0, [struct.pack(">4H", 0, 257, 32768, 65535)]))
    assert pillow(path).mode == "I;16"
    assert pixels_of(path) == [[0, 0, 0, 255], [1, 1, 1, 255], [128, 128, 128, 255],
                               [255, 255, 255, 255]]


def test_16_bit_gray_png_transparency_key(tmp_path: Path) -> None:
    path = tmp_path / "key16.png"
    trns = chunk(b"tRNS", struct.pack(">H", 1000))
    path.write_bytes(png_bytes(2, 1, 16, 0, [struct.pack(">2H", 1000, 32768)], extra=trns))
    assert [p[3] for p in pixels_of(path)] == [0, 255]


@pytest.mark.parametrize("color, values, expected", [
    (2, (65535, 32768, 0), [255, 128, 0, 255]),  # RGB
    (6, (65535, 32768, 0, 32768), [255, 128, 0, 128]),  # RGBA
    (4, (32768, 65535), [128, 128, 128, 255]),  # gray + alpha
])
def test_16_bit_color_png(tmp_path: Path, color: int, values: tuple[int, ...],
                          expected: list[int]) -> None:
    path = tmp_path / "color16.png"
    path.write_bytes(png_bytes(1, 1, 16, color, [struct.pack(f">{len(values)}H", *values)]))
    assert pixels_of(path) == [expected]


def test_32_bit_int_and_16_bit_pgm(tmp_path: Path) -> None:
    # Mode I holds 16-bit data (what Pillow's PGM reader gives); outside 0..65535 clips.
    path = saved(tmp_path, "int.tif", "I", (5, 1), [0, 32768, 65535, 70000, -5])
    assert pillow(path).mode == "I"
    assert [p[0] for p in pixels_of(path)] == [0, 128, 255, 255, 0]
    pgm = tmp_path / "gray.pgm"
    pgm.write_bytes(b"P5 3 1 65535\n" + struct.pack(">3H", 0, 32768, 65535))
    assert pillow(pgm).mode == "I"
    assert pixels_of(pgm) == [[0, 0, 0, 255], [128, 128, 128, 255], [255, 255, 255, 255]]


def test_float_is_zero_to_one(tmp_path: Path) -> None:
    path = saved(tmp_path, "float.tif", "F", (5, 1), [0.0, 0.5, 1.0, 2.0, float("nan")])
    assert [p[0] for p in pixels_of(path)] == [0, 128, 255, 255, 0]


def test_cmyk(tmp_path: Path) -> None:
    # RGB = 255 * (1 - C) * (1 - K): white, cyan, black, and C = 0.2 -> R = 204.
    data = [(0, 0, 0, 0), (255, 0, 0, 0), (0, 0, 0, 255), (51, 0, 0, 0)]
    path = saved(tmp_path, "cmyk.tif", "CMYK", (4, 1), data)
    assert pixels_of(path) == [[255, 255, 255, 255], [0, 255, 255, 255], [0, 0, 0, 255],
                               [204, 255, 255, 255]]


def test_animated_gif_gives_its_first_frame(tmp_path: Path) -> None:
    frames = [PILImage.new("RGB", (2, 2), color) for color in ((255, 0, 0), (0, 255, 0))]
    path = tmp_path / "anim.gif"
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=100)
    with PILImage.open(path) as picture:
        assert picture.n_frames == 2
    assert pixels_of(path) == [[255, 0, 0, 255]] * 4


def test_pixels_are_read_only(tmp_path: Path) -> None:
    with no_warnings():
        image = load_image(saved(tmp_path, "a.png", "L", (2, 2), [1, 2, 3, 4]))
    assert image.pixels.flags.c_contiguous and not image.pixels.flags.writeable
    assert image.pixels.shape == (2, 2, 4) and image.pixels.dtype == np.uint8


# --------------------------------------------------------------------------- refused files


def refused(path: Path, shown: str | None = None) -> str:
    with no_warnings(), pytest.raises(ImageError) as caught:
        load_image(path, shown)
    return str(caught.value)


def test_missing_file_names_the_path_as_shown(tmp_path: Path) -> None:
    message = refused(tmp_path / "brick.png", "textures/brick.png")
    resolved = os.path.realpath(tmp_path / "brick.png")
    assert message == f"cannot read image textures/brick.png ({resolved}): {os.strerror(2)}"
    assert refused(tmp_path / "brick.png").startswith(f"cannot read image {tmp_path}/brick.png")


def test_folder_text_empty_and_truncated(tmp_path: Path) -> None:
    assert refused(tmp_path, "tex") == "cannot read image tex: not a regular file (it is a folder)"
    (tmp_path / "note.png").write_text("not a picture\n")
    assert refused(tmp_path / "note.png", "note.png") == \
        "cannot read image note.png: not an image Pillow can read (cannot identify image file)"
    (tmp_path / "empty.png").write_bytes(b"")
    assert refused(tmp_path / "empty.png", "empty.png") == \
        "cannot read image empty.png: the file is empty"
    noise = np.random.default_rng(1).integers(0, 256, (64, 64, 3), np.uint8)
    whole = tmp_path / "whole.png"
    PILImage.fromarray(noise).save(whole)
    (tmp_path / "cut.png").write_bytes(whole.read_bytes()[:2000])
    message = refused(tmp_path / "cut.png", "cut.png")
    assert message.startswith("cannot read image cut.png: its PNG data cannot be decoded (")
    assert "truncated" in message


def test_too_wide_is_refused_before_decoding(tmp_path: Path) -> None:
    # The IDAT is not even zlib data: decoding it would fail with another message.
    path = tmp_path / "wide.png"
    path.write_bytes(png_bytes(9000, 1, 8, 0, [], idat=b"garbage"))
    with hang_guard(5):
        message = refused(path, "wide.png")
    assert message == ("cannot read image wide.png: 9000 x 1 pixels is larger than the device "
                       f"allows (at most {MAX_IMAGE_SIDE} a side)")


def test_decompression_bombs_give_no_warning_or_traceback(tmp_path: Path) -> None:
    # 10^8 pixels: past Pillow's warning limit; 4 * 10^8: past its error limit.
    warned = tmp_path / "warned.png"
    warned.write_bytes(png_bytes(10000, 10000, 8, 0, [], idat=b"garbage"))
    assert refused(warned, "warned.png").endswith(": 10000 x 10000 pixels is larger than the "
                                                  "device allows (at most 8192 a side)")
    bomb = tmp_path / "bomb.png"
    bomb.write_bytes(png_bytes(20000, 20000, 8, 0, [], idat=b"garbage"))
    assert refused(bomb, "bomb.png").startswith("cannot read image bomb.png: too large to decode")


def test_file_limit() -> None:
    assert files.IMAGE_LIMIT == 256 * files.MIB


# --------------------------------------------------------------------------- the cache


def test_cache_gives_the_same_image_without_reading_again(tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    path = saved(tmp_path, "c.png", "L", (2, 1), [5, 6])
    reads: list[Path] = []
    real_read = files.read_input

    def counting(where: Path, limit: int) -> bytes:
        reads.append(where)
        return real_read(where, limit)

    monkeypatch.setattr(files, "read_input", counting)
    first = load_image(path)
    assert load_image(path) is first
    assert load_image(tmp_path / "." / "c.png") is first  # the same real path
    assert len(reads) == 1
    assert first.key[0] == "file" and first.key[1] == os.path.realpath(path)

    saved(tmp_path, "c.png", "L", (2, 1), [7, 8])
    os.utime(path, ns=(10**18, 10**18))  # a new mtime even on a coarse-clock file system
    second = load_image(path)
    assert second is not first and second.key != first.key
    assert second.pixels[0, :, 0].tolist() == [7, 8]
    assert len(reads) == 2


def test_cache_is_bounded_by_pixel_bytes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(images, "_CACHE_BYTES", 2 * 4 * 4 * 4)  # two 4x4 images
    paths = [saved(tmp_path, f"{n}.png", "L", (4, 4), [n] * 16) for n in range(3)]
    loaded = [load_image(p) for p in paths]
    assert load_image(paths[2]) is loaded[2]
    assert load_image(paths[1]) is loaded[1]
    assert load_image(paths[0]) is not loaded[0]  # the least recently used went first


# --------------------------------------------------------------------------- solid colors


def test_solid_image_rounds_to_nearest() -> None:
    image = solid_image((0.5, 0.25, 0.75, 1.0))  # 127.5, 63.75, 191.25 (round half even)
    assert image.pixels.tolist() == [[[128, 64, 191, 255]]]
    assert (image.width, image.height) == (1, 1)
    assert image.key == ("solid", 128, 64, 191, 255)
    assert solid_image([1, 0, 0, 1]).source == "rgba(1, 0, 0, 1)"
    assert solid_image((0.501, 0.25, 0.75, 1)) is image  # the same 8-bit value
    assert solid_image((0.002, 0, 0, 0)).pixels[0, 0, 0] == 1  # 0.51 rounds up
    assert not image.pixels.flags.writeable


@pytest.mark.parametrize("rgba", [(1, 0, 0), (1.5, 0, 0, 1), (float("nan"), 0, 0, 1),
                                  (-0.1, 0, 0, 1), ("1", 0, 0, 1)])
def test_solid_image_refuses(rgba: tuple) -> None:
    with pytest.raises(ImageError, match="solid color"):
        solid_image(rgba)


# --------------------------------------------------------------------------- arrays


def test_array_forms() -> None:
    rgba = np.arange(2 * 3 * 4, dtype=np.uint8).reshape(2, 3, 4)
    image = array_image(rgba)
    assert np.array_equal(image.pixels, rgba) and image.pixels is not rgba
    assert (image.width, image.height, image.source) == (3, 2, "array 3x2")
    rgba[0, 0, 0] = 99  # the image keeps its own copy
    assert image.pixels[0, 0, 0] == 0
    rgb = array_image(np.array([[[1, 2, 3]]], np.uint8))
    assert rgb.pixels.tolist() == [[[1, 2, 3, 255]]]
    gray = array_image(np.array([[7, 8]], np.uint8))
    assert gray.pixels.tolist() == [[[7, 7, 7, 255], [8, 8, 8, 255]]]
    floats = array_image([[[0.0, 0.5, 1.0], [0.2, 0.002, 1 / 255]]])
    assert floats.pixels.tolist() == [[[0, 128, 255, 255], [51, 1, 1, 255]]]
    assert array_image(np.float32([[0.5]])).pixels[0, 0].tolist() == [128, 128, 128, 255]


def test_array_keys_follow_content() -> None:
    a = array_image(np.full((2, 2, 3), 255, np.uint8))
    b = array_image(np.ones((2, 2, 4)))
    assert a.key == b.key and a.key[0] == "array"
    assert array_image(np.ones((4, 1, 4))).key != b.key  # same bytes, another shape
    assert array_image(np.zeros((2, 2, 4))).key != b.key


@pytest.mark.parametrize("value, words", [
    (np.zeros((2, 2, 2), np.uint8), "(H, W), (H, W, 3) or (H, W, 4)"),
    (np.zeros(4, np.uint8), "(H, W), (H, W, 3) or (H, W, 4)"),
    (np.zeros((0, 3, 4), np.uint8), "it is empty"),
    (np.array([[np.nan]]), "NaN or infinity"),
    (np.array([[np.inf]]), "NaN or infinity"),
    (np.array([[1.5]]), "0..1"),
    (np.array([[-0.5]]), "0..1"),
    (np.zeros((2, 2), bool), "bool"),
    (np.zeros((2, 2), object), "object"),
    (np.zeros((2, 2), np.int64), "must be uint8 (0..255) or float (0..1)"),
    (np.broadcast_to(np.uint8(0), (1, MAX_IMAGE_SIDE + 1)), "larger than the device allows"),
    ([[1, 2], [3]], "cannot use this array"),
])
def test_array_refusals(value: object, words: str) -> None:
    with pytest.raises(ImageError) as caught:
        array_image(value)
    assert words in str(caught.value)
    assert str(caught.value).startswith("cannot use ")


def test_image_copies_a_writable_array() -> None:
    source = np.zeros((1, 1, 4), np.uint8)
    image = Image(source, "test", ("test",))
    assert image.pixels is not source and not image.pixels.flags.writeable


# --------------------------------------------------------------------------- mip chains


def sizes(width: int, height: int) -> list[tuple[int, int]]:
    chain = mip_chain(np.zeros((height, width, 4), np.uint8), srgb=False)
    return [(level.shape[1], level.shape[0]) for level in chain]


def test_level_sizes() -> None:
    assert sizes(1, 1) == [(1, 1)]
    assert sizes(1, 5) == [(1, 5), (1, 2), (1, 1)]
    assert sizes(6, 1) == [(6, 1), (3, 1), (1, 1)]
    assert sizes(5, 3) == [(5, 3), (2, 1), (1, 1)]
    assert sizes(256, 256) == [(256 >> k, 256 >> k) for k in range(9)]
    assert sizes(257, 129) == [(257, 129), (128, 64), (64, 32), (32, 16), (16, 8), (8, 4),
                               (4, 2), (2, 1), (1, 1)]
    for w, h in ((1, 1), (1, 5), (5, 3), (256, 256), (257, 129), (8192, 3)):
        assert mip_level_count(w, h) == len(bin(max(w, h))) - 2  # binary digits


def test_level_0_is_the_pixels_themselves() -> None:
    pixels = np.zeros((4, 4, 4), np.uint8)
    chain = mip_chain(pixels, srgb=True)
    assert chain[0] is pixels
    assert all(level.dtype == np.uint8 and level.flags.c_contiguous for level in chain)


def test_2x2_linear_is_the_exact_mean() -> None:
    pixels = np.array([[[10, 0, 200, 0], [20, 4, 100, 100]],
                       [[30, 8, 0, 200], [40, 12, 100, 100]]], np.uint8)
    assert mip_chain(pixels, srgb=False)[1].tolist() == [[[25, 6, 100, 100]]]


def test_2x2_srgb_averages_in_linear_light() -> None:
    # Black and white: linear mean 0.5, sRGB-encoded 0.7354 -> 188 (not 128); alpha
    # 0 and 255 averages as stored: 127.5 -> 128.
    pixels = np.array([[[0, 0, 0, 0], [255, 255, 255, 255]],
                       [[255, 255, 255, 255], [0, 0, 0, 0]]], np.uint8)
    assert mip_chain(pixels, srgb=True)[1].tolist() == [[[188, 188, 188, 128]]]
    assert mip_chain(pixels, srgb=False)[1].tolist() == [[[128, 128, 128, 128]]]


def area_weights(n: int, size: int) -> np.ndarray:
    """(size, n): how much of destination texel i's footprint [i n/size, (i+1) n/size)
    each source texel [s, s+1) covers, normalized: an area average as a matrix."""
    edges = np.arange(size + 1) * (n / size)
    s = np.arange(n)
    overlap = np.minimum(s + 1, edges[1:, None]) - np.maximum(s, edges[:-1, None])
    weights = np.clip(overlap, 0, None)
    return weights / weights.sum(axis=1, keepdims=True)


def area_average(values: np.ndarray, width: int, height: int) -> np.ndarray:
    """values (H, W, C) float64 averaged over each texel of a width x height level."""
    rows = area_weights(values.shape[0], height)
    cols = area_weights(values.shape[1], width)
    return np.einsum("ih,hwc,jw->ijc", rows, values, cols)


@pytest.mark.parametrize("width, height", [(37, 23), (257, 129), (5, 3), (1, 9)])
def test_odd_sizes_constant_stays_exact(width: int, height: int) -> None:
    pixels = np.empty((height, width, 4), np.uint8)
    pixels[:] = (10, 128, 201, 77)
    for srgb in (False, True):
        for level in mip_chain(pixels, srgb)[1:]:
            assert (level == (10, 128, 201, 77)).all()


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """The standard's inverse EOTF, written out here: linear 0..1 to encoded 0..1."""
    return np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)


@pytest.mark.parametrize("width, height", [(37, 23), (257, 129), (5, 3), (7, 1), (1, 9)])
def test_odd_sizes_gradient_is_the_area_average(width: int, height: int) -> None:
    """Level 1 is the area average of level 0; each next level the area average of the
    unrounded level above (a float64 chain computed here by matrices), so rounding never
    accumulates; and every level keeps the image's mean."""
    x = np.arange(width) / max(1, width - 1)
    y = np.arange(height) / max(1, height - 1)
    pixels = np.empty((height, width, 4), np.uint8)
    pixels[..., 0] = np.rint(255 * x)[None, :]
    pixels[..., 1] = np.rint(255 * y)[:, None]
    pixels[..., 2] = np.rint(255 * (x[None, :] + y[:, None]) / 2)
    pixels[..., 3] = np.rint(255 * (1 - y))[:, None]
    linear = ref.srgb_decode(pixels)  # RGB in linear light, alpha as stored
    linear[..., 3] = pixels[..., 3] / 255
    for srgb, values in ((False, pixels / 255), (True, linear)):
        mean = values.mean(axis=(0, 1))
        expected = values
        for level in mip_chain(pixels, srgb)[1:]:
            expected = area_average(expected, level.shape[1], level.shape[0])
            assert np.allclose(expected.mean(axis=(0, 1)), mean, rtol=0, atol=1e-12)
            stored = expected.copy()
            if srgb:
                stored[..., :3] = srgb_encode(expected[..., :3])
            assert np.abs(level / 255 - stored).max() <= 0.5 / 255 + 1e-9  # rounding only
            got = level / 255
            if srgb:
                got[..., :3] = ref.srgb_decode(level[..., :3])
            assert np.abs(got.mean(axis=(0, 1)) - mean).max() <= 1 / 255


def test_large_chain_is_vectorized() -> None:
    pixels = np.random.default_rng(2).integers(0, 256, (4096, 4096, 4), np.uint8)
    with hang_guard(10):  # about half a second here; a per-texel loop takes minutes
        chain = mip_chain(pixels, srgb=True)
    assert len(chain) == 13 and chain[-1].shape == (1, 1, 4)
    # The mean of uniform noise, decoded to linear light and encoded back.
    expected_rgb = 255 * linear_to_srgb(ref.srgb_decode(np.arange(256)).mean())
    assert abs(float(chain[-1][0, 0, 0]) - expected_rgb) <= 1.0
    assert abs(float(chain[-1][0, 0, 3]) - 127.5) <= 1.0


def test_mip_chain_refuses_other_pixels() -> None:
    with pytest.raises(ValueError, match="uint8"):
        mip_chain(np.zeros((2, 2, 3), np.uint8), srgb=False)
    with pytest.raises(ValueError, match="1x1"):
        mip_level_count(0, 4)


# --------------------------------------------------------------------------- sRGB


def test_srgb_known_values() -> None:
    assert srgb_to_linear(np.array(0.5)) == pytest.approx(0.214041, abs=1e-6)
    assert linear_to_srgb(np.array(0.5)) == pytest.approx(0.735357, abs=1e-6)
    assert srgb_to_linear(np.array([0.0, 1.0])).tolist() == [0.0, 1.0]
    assert linear_to_srgb(np.array([0.0, 1.0])).tolist() == pytest.approx([0.0, 1.0])
    assert srgb_to_linear(np.array(0.04)) == pytest.approx(0.04 / 12.92)  # the linear toe
    assert linear_to_srgb(np.array(0.003)) == pytest.approx(0.003 * 12.92)
    codes = np.arange(256)
    assert np.allclose(srgb_to_linear(codes / 255), ref.srgb_decode(codes), rtol=0, atol=1e-15)


def test_srgb_round_trip() -> None:
    values = np.linspace(0, 1, 10001)
    assert np.allclose(linear_to_srgb(srgb_to_linear(values)), values, rtol=0, atol=1e-12)
    assert np.allclose(srgb_to_linear(linear_to_srgb(values)), values, rtol=0, atol=1e-12)
    assert srgb_to_linear(values).dtype == np.float64


# --------------------------------------------------------------------------- reference sampler


def test_wrap_modes_by_hand() -> None:
    i = np.arange(-8, 9)
    assert ref.wrap(i, 4, "repeat").tolist() == [0, 1, 2, 3] * 4 + [0]
    assert ref.wrap(i, 4, "clamp").tolist() == [0] * 8 + [0, 1, 2, 3] + [3] * 5
    assert ref.wrap(i, 4, "mirror").tolist() == [0, 1, 2, 3, 3, 2, 1, 0, 0, 1, 2, 3, 3, 2, 1,
                                                 0, 0]


ROW = np.array([[[0.0] * 4, [10.0] * 4, [20.0] * 4, [30.0] * 4]])  # a 4x1 texture


@pytest.mark.parametrize("mode, nearest, linear", [
    # u = -0.25 is texel coordinate -1 (nearest); linear reads texels -2, -1 half each.
    # u = 1.25 is texel coordinate 5 (nearest); linear reads texels 4, 5 half each.
    ("repeat", (30, 10), (25, 5)),  # -1 -> 3, 5 -> 1; (-2, -1) -> (2, 3), (4, 5) -> (0, 1)
    ("clamp", (0, 30), (0, 30)),  # -1 -> 0, 5 -> 3; both pairs clamp to an edge texel
    ("mirror", (0, 20), (5, 25)),  # -1 -> 0, 5 -> 2; (-2, -1) -> (1, 0), (4, 5) -> (3, 2)
])
def test_reference_wraps_outside_0_1(mode: str, nearest: tuple, linear: tuple) -> None:
    uv = np.array([[-0.25, 0.5], [1.25, 0.5]])
    assert ref.sample_level(ROW, uv, "nearest", mode)[:, 0].tolist() == list(nearest)
    assert ref.sample_level(ROW, uv, "linear", mode)[:, 0].tolist() == list(linear)


def test_bilinear_at_texel_centers_and_halfway() -> None:
    texels = np.random.default_rng(3).random((3, 5, 4))
    j, i = np.mgrid[0:3, 0:5]
    centers = np.stack([(i + 0.5) / 5, (j + 0.5) / 3], axis=-1)
    for mode in ref.WRAP_MODES:
        assert np.array_equal(ref.sample_level(texels, centers, "linear", mode), texels)
        assert np.array_equal(ref.sample_level(texels, centers, "nearest", mode), texels)
    halfway = ref.sample_level(texels, np.array([2 / 5, 0.5 / 3]), "linear", "clamp")
    assert np.allclose(halfway, (texels[0, 1] + texels[0, 2]) / 2, rtol=0, atol=1e-15)
    corner = ref.sample_level(texels, np.array([1 / 5, 1 / 3]), "linear", "clamp")
    assert np.allclose(corner, texels[0:2, 0:2].mean(axis=(0, 1)), rtol=0, atol=1e-15)


def test_reference_lod_and_level_selection() -> None:
    assert ref.lod(1 / 64, 0, 0, 1 / 64, 64, 64) == 0  # one texel per pixel
    assert ref.lod(2 / 64, 0, 0, 1 / 64, 64, 64) == 1  # the larger scale factor wins
    assert ref.lod(0, 0, 0, 4 / 32, 64, 32) == 2
    assert ref.lod(3 / 64, 4 / 64, 0, 0, 64, 64) == pytest.approx(np.log2(5))  # |(3, 4)|
    assert ref.lod(0, 0, 0, 0, 64, 64) == -np.inf
    levels = [np.full((4 >> k, 4 >> k, 4), float(k)) for k in range(3)]  # level k holds k
    uv = np.array([0.3, 0.6])
    nearest = {d: ref.sample(levels, uv, d, "linear", "nearest", "repeat")[0]
               for d in (-np.inf, 0.49, 0.5, 0.51, 1.5, 1.51, 7.0)}
    assert nearest == {-np.inf: 0, 0.49: 0, 0.5: 0, 0.51: 1, 1.5: 1, 1.51: 2, 7.0: 2}
    linear = ref.sample(levels, np.array([uv, uv]), np.array([0.25, 1.75]), "nearest",
                        "linear", "repeat")
    assert linear[:, 0].tolist() == [0.25, 1.75]
    assert ref.sample(levels, uv, 9.0, "linear", "linear", "repeat")[0] == 2  # clamped
