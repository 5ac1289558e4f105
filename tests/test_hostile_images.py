"""Textures against hostile files and scenes: a PostScript file named .png must never
reach Ghostscript (a fake `gs` first on PATH proves it was not run), image files outside
--root are never opened (inotify watches the outside folder: not even an open), whatever
brings them (a shader's default, a Session edit), the reserve hook runs before any pixel
is decoded, and the peak memory of decoding and mipmapping a large PNG, measured in a
fresh process, stays under the multiple of its RGBA8 mip chain that README documents."""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import struct
import subprocess
import sys
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from PIL import Image as PILImage

from wgshlb.material import Material, MaterialValueError
from wgshlb.session import Session, SessionError
from wgshlb.texture.images import DECODED_FORMATS, ImageError, clear_image_cache, load_image

ROOT = Path(__file__).resolve().parent.parent
POSTSCRIPT = (b"%!PS-Adobe-3.0 EPSF-3.0\n%%BoundingBox: 0 0 8 8\n%%EndComments\n"
              b"newpath 0 0 moveto 8 8 lineto stroke showpage\n%%EOF\n")
# The multiple of an image's RGBA8 mip chain that decoding it and making the chain may
# take at their peak, over the process's baseline (README, "Files the commands read").
PEAK_PER_CHAIN = 2.0


@pytest.fixture(autouse=True)
def fresh_cache() -> Iterator[None]:
    clear_image_cache()  # a cached image would be given without opening its file
    yield
    clear_image_cache()


def wgshlb(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "wgshlb", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)


def assert_clean_failure(result: subprocess.CompletedProcess[str], code: int = 1) -> None:
    assert result.returncode == code, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr
    assert "wrote" not in result.stdout


def red_png(path: Path) -> Path:
    PILImage.new("RGBA", (2, 2), (255, 0, 0, 255)).save(path)
    return path


def chain_bytes(width: int, height: int) -> int:
    """The RGBA8 mip chain's bytes, level by level as OpenGL sizes them."""
    total, level = 0, 0
    while True:
        w, h = max(1, width >> level), max(1, height >> level)
        total += 4 * w * h
        if w == h == 1:
            return total
        level += 1


SHADER = 'Shader T\n{\n    Property\n    {\n        sampler2D map {DEFAULT}\n    }\n' \
         '    Method { color MainShader() { return texture(material.map, gTexCoord); } }\n}\n'


def scene_folder(folder: Path, default: str = "rgb(1, 1, 1)", value: str = "") -> Path:
    """folder/scene.toml drawing shader T (folder/shaders/t.shlb, its texture `map`
    declared on line 5, col 9) with `value` for map on line 6; returns the scene."""
    (folder / "shaders").mkdir(parents=True)
    (folder / "shaders" / "t.shlb").write_text(SHADER.replace("DEFAULT", default))
    path = folder / "scene.toml"
    path.write_text(f'shaders = ["shaders"]\nsize = [8, 8]\n\n[materials.m]\nshader = "T"\n'
                    f'{value}\n\n[[actors]]\nmesh = "box"\nmaterial = "m"\n')
    return path


# --------------------------------------------------------------------------- inotify

_IN_ACCESS, _IN_OPEN = 0x1, 0x20
_IN_NONBLOCK, _IN_CLOEXEC = os.O_NONBLOCK, 0o2000000


class OpenWatch:
    """Every open or read of a file in (or of) a folder, by any process, as inotify
    reports them (Linux): a stat or a path resolved does not count, an open does."""

    def __init__(self, folder: Path) -> None:
        libc = ctypes.CDLL(None, use_errno=True)
        self.fd = libc.inotify_init1(_IN_NONBLOCK | _IN_CLOEXEC)
        if self.fd < 0:
            pytest.skip(f"no inotify: {os.strerror(ctypes.get_errno())}")
        if libc.inotify_add_watch(self.fd, os.fsencode(folder), _IN_OPEN | _IN_ACCESS) < 0:
            os.close(self.fd)
            pytest.skip(f"no inotify watch: {os.strerror(ctypes.get_errno())}")

    def events(self) -> list[tuple[int, str]]:
        """(mask, name) of each event since the last call."""
        found: list[tuple[int, str]] = []
        while True:
            try:
                data = os.read(self.fd, 65536)
            except BlockingIOError:
                return found
            offset = 0
            while offset < len(data):
                _, mask, _, size = struct.unpack_from("iIII", data, offset)
                name = data[offset + 16:offset + 16 + size].rstrip(b"\0").decode()
                found.append((mask, name))
                offset += 16 + size

    def close(self) -> None:
        os.close(self.fd)


@contextmanager
def watched(folder: Path) -> Iterator[OpenWatch]:
    watch = OpenWatch(folder)
    try:
        yield watch
    finally:
        watch.close()


def outside_secret(tmp_path: Path) -> Path:
    """tmp_path/outside/secret.png, a valid image that nothing should open."""
    (tmp_path / "outside").mkdir()
    return red_png(tmp_path / "outside" / "secret.png")


def assert_watch_works(watch: OpenWatch, secret: Path) -> None:
    """The watch sees an open of the secret: an empty list before meant none happened."""
    secret.read_bytes()
    assert any(mask & _IN_OPEN and name == secret.name for mask, name in watch.events())


# --------------------------------------------------------------------------- formats


def fake_ghostscript(tmp_path: Path) -> tuple[dict[str, str], Path]:
    """An environment whose PATH finds a `gs` that leaves a marker file when run."""
    folder = tmp_path / "bin"
    folder.mkdir()
    marker = tmp_path / "gs-was-run"
    gs = folder / "gs"
    gs.write_text(f"#!/bin/sh\ntouch '{marker}'\nexit 1\n")
    gs.chmod(0o755)
    return {**os.environ, "PATH": f"{folder}{os.pathsep}{os.environ['PATH']}"}, marker


@pytest.mark.parametrize("under_root", [False, True])
def test_a_postscript_texture_never_runs_ghostscript(tmp_path: Path, under_root: bool) -> None:
    jail = tmp_path / "jail"
    path = scene_folder(jail, value='map = "eps.png"')
    (jail / "eps.png").write_bytes(POSTSCRIPT)
    env, marker = fake_ghostscript(tmp_path)
    root = ["--root", str(jail)] if under_root else []
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"), *root, env=env)
    assert_clean_failure(result)
    assert not marker.exists()
    assert result.stderr.startswith(
        f"{path}:6:1: error: materials.m.map: cannot read image eps.png: its format (EPS) "
        f"is not one wgshlb decodes ({', '.join(DECODED_FORMATS)})"), result.stderr
    # The fake gs is the one Pillow would run: it leaves the marker when run.
    subprocess.run(["gs"], env=env, check=False)
    assert marker.exists()


def test_a_postscript_default_image_is_refused_at_its_shlb_line(tmp_path: Path) -> None:
    path = scene_folder(tmp_path, default='"eps.png"')
    (tmp_path / "shaders" / "eps.png").write_bytes(POSTSCRIPT)
    env, marker = fake_ghostscript(tmp_path)
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"), env=env)
    assert_clean_failure(result)
    assert not marker.exists()
    shlb = tmp_path / "shaders" / "t.shlb"
    assert result.stderr.startswith(f"{shlb}:5:9: error: texture 'map': cannot read image "
                                    f"eps.png: its format (EPS) is not one wgshlb decodes")


@pytest.mark.parametrize("saved_as", ["ICO", "PCX", "SGI", "WEBP", "QOI"])
def test_other_formats_are_refused_by_name(tmp_path: Path, saved_as: str) -> None:
    path = tmp_path / "map.png"  # the name says PNG; the content decides
    PILImage.new("RGB", (4, 4), (1, 2, 3)).save(path, format=saved_as)
    with pytest.raises(ImageError) as caught:
        load_image(path, "map.png")
    assert str(caught.value) == (f"cannot read image map.png: its format ({saved_as}) is not "
                                 f"one wgshlb decodes ({', '.join(DECODED_FORMATS)})")


def test_a_format_without_magic_bytes_is_not_decoded(tmp_path: Path) -> None:
    # TGA has no magic bytes: Pillow would try it on any file. This one's first bytes
    # happen to be CUR's magic, so that is the name the refusal gives.
    path = tmp_path / "map.tga"
    PILImage.new("RGB", (4, 4), (1, 2, 3)).save(path)
    with pytest.raises(ImageError) as caught:
        load_image(path, "map.tga")
    assert str(caught.value).startswith("cannot read image map.tga: its format (CUR) is not "
                                        "one wgshlb decodes")


@pytest.mark.parametrize("saved_as", DECODED_FORMATS)
def test_the_decoded_formats_decode_whatever_their_name(tmp_path: Path, saved_as: str) -> None:
    path = tmp_path / "map.eps"  # the name says EPS; the content decides
    pixels = np.array([[[0, 0, 0], [255, 255, 255]], [[255, 0, 0], [0, 0, 255]]], np.uint8)
    PILImage.fromarray(pixels).save(path, format=saved_as, **(
        {"quality": 100, "subsampling": 0} if saved_as == "JPEG" else {}))
    with PILImage.open(path) as picture:  # Pillow's own decoding is the reference
        expected = np.asarray(picture.convert("RGBA")).astype(int)
    assert np.array_equal(load_image(path).pixels.astype(int), expected)


# --------------------------------------------------------------------------- --root


def test_a_default_image_outside_the_root_is_never_opened(tmp_path: Path) -> None:
    secret = outside_secret(tmp_path)
    jail = tmp_path / "jail"
    path = scene_folder(jail, default='"../../outside/secret.png"')
    with watched(secret.parent) as watch:
        result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"), "--root",
                        str(jail))
        assert watch.events() == []
        assert_watch_works(watch, secret)
    assert_clean_failure(result)
    shlb = jail / "shaders" / "t.shlb"
    assert result.stderr.startswith(
        f"{shlb}:5:9: error: texture 'map': ../../outside/secret.png is outside the --root "
        f"folder {jail}"), result.stderr


def test_a_session_never_opens_an_outside_default_image(tmp_path: Path) -> None:
    secret = outside_secret(tmp_path)
    jail = tmp_path / "jail"
    path = scene_folder(jail)
    out_shlb = jail / "shaders" / "out.shlb"  # in the library, used by no material at open
    out_shlb.write_text(SHADER.replace("Shader T", "Shader Out")
                        .replace("DEFAULT", '"../../outside/secret.png"'))
    with watched(secret.parent) as watch:
        session = Session.open(path, root=jail)
        refused = [
            (SessionError, lambda: session.add_material("x", "Out")),
            (SessionError, lambda: session.set_shader("m", "Out")),
            (MaterialValueError, lambda: session.set_value("m", "map",
                                                           "../outside/secret.png")),
            (MaterialValueError, lambda: session.add_material("y", "T", {
                "map": {"file": "../outside/secret.png"}})),
        ]
        for kind, edit in refused:
            with pytest.raises(kind, match="outside the --root folder") as caught:
                edit()
            assert "Traceback" not in str(caught.value)
        assert f"{out_shlb}:5:9: texture 'map'" in str(
            pytest.raises(SessionError, session.add_material, "x", "Out").value)
        material = Material(session.library.shaders["T"], jail)
        with pytest.raises(MaterialValueError, match="outside the --root folder"):
            material["map"] = str(secret)
        assert watch.events() == []
        assert_watch_works(watch, secret)
    assert list(session.materials) == ["m"] and session.materials["m"].shader.name == "T"
    assert session.undo_labels == []


def test_a_reload_never_opens_an_outside_default_image(tmp_path: Path) -> None:
    secret = outside_secret(tmp_path)
    jail = tmp_path / "jail"
    path = scene_folder(jail)
    shlb = jail / "shaders" / "t.shlb"
    session = Session.open(path, root=jail)
    shlb.write_text(SHADER.replace("DEFAULT", '"../../outside/secret.png"'))
    with watched(secret.parent) as watch:
        result = session.reload(shlb)
        assert watch.events() == []
        assert_watch_works(watch, secret)
    assert not result.ok
    (problem,) = result.diagnostics
    assert (problem.path, problem.line, problem.col) == (str(shlb), 5, 9)
    assert "outside the --root folder" in problem.message


# --------------------------------------------------------------------------- reserve


def png_bytes(width: int, height: int, idat: bytes) -> bytes:
    """An 8-bit gray PNG written by hand (PNG spec) with the given IDAT payload."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data)))
    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", idat)
            + chunk(b"IEND", b""))


class Refused(Exception):
    pass


def test_reserve_runs_before_any_pixel_is_decoded(tmp_path: Path) -> None:
    # Not zlib data: decoding it would fail with an ImageError, so the reserve's own
    # exception coming out shows that nothing was decoded before it.
    broken = tmp_path / "broken.png"
    broken.write_bytes(png_bytes(300, 200, b"garbage"))
    calls: list[tuple[str, int]] = []

    def refuse(name: str, size: int) -> None:
        calls.append((name, size))
        raise Refused

    with pytest.raises(Refused):
        load_image(broken, "broken.png", reserve=refuse)
    assert calls == [("broken.png", chain_bytes(300, 200))]
    with pytest.raises(ImageError, match="its PNG data cannot be decoded"):
        load_image(broken, "broken.png")


def test_reserve_is_told_the_chain_of_every_load(tmp_path: Path) -> None:
    path = tmp_path / "wide.png"
    PILImage.new("RGB", (37, 5)).save(path)
    calls: list[tuple[str, int]] = []
    first = load_image(path, "wide.png", reserve=lambda *call: calls.append(call))
    again = load_image(path, "wide.png", reserve=lambda *call: calls.append(call))
    assert again is first  # from the cache: still reserved, as the load holds it
    assert calls == [("wide.png", chain_bytes(37, 5))] * 2


def test_a_refused_format_reserves_nothing(tmp_path: Path) -> None:
    path = tmp_path / "eps.png"
    path.write_bytes(POSTSCRIPT)
    calls: list[tuple[str, int]] = []
    with pytest.raises(ImageError, match=r"its format \(EPS\)"):
        load_image(path, reserve=lambda *call: calls.append(call))
    assert calls == []


# --------------------------------------------------------------------------- peak memory

# Loads argv[1] and makes its sRGB mip chain, after a warm-up on a tiny PNG (argv[2]) so
# that imports and Pillow's set-up are in the baseline; prints one JSON line.
PEAK_SCRIPT = """
import hashlib, json, sys
from pathlib import Path
from wgshlb.texture.images import load_image, mip_chain

def peak():
    status = Path("/proc/self/status").read_text()
    return int(status.split("VmHWM:")[1].split()[0]) * 1024

mip_chain(load_image(Path(sys.argv[2])).pixels, True)
base = peak()
image = load_image(Path(sys.argv[1]))
chain = mip_chain(image.pixels, True)
print(json.dumps({"peak": peak() - base, "chain": sum(level.nbytes for level in chain),
                  "sha": hashlib.sha256(image.pixels.tobytes()).hexdigest()}))
"""


def test_peak_memory_of_a_large_png_is_a_small_multiple_of_its_chain(tmp_path: Path) -> None:
    if not Path("/proc/self/status").exists():
        pytest.skip("VmHWM needs /proc")
    side = 4096
    rng = np.random.default_rng(7)
    # Smooth with noise on top: what a photograph's file size is like (a pure noise file
    # would be as large as its pixels).
    ramp = np.linspace(0, 200, side, dtype=np.float64)
    pixels = (ramp[:, None, None] + ramp[None, :, None] * 0.2
              + rng.integers(0, 40, (side, side, 3))).astype(np.uint8)
    big = tmp_path / "big.png"
    PILImage.fromarray(pixels).save(big)
    tiny = tmp_path / "tiny.png"
    PILImage.fromarray(pixels[:8, :8]).save(tiny)
    expected = np.concatenate((pixels, np.full((side, side, 1), 255, np.uint8)), axis=2)
    del pixels
    result = subprocess.run([sys.executable, "-c", PEAK_SCRIPT, str(big), str(tiny)],
                            cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    measured = json.loads(result.stdout)
    assert measured["sha"] == hashlib.sha256(expected.tobytes()).hexdigest()
    assert measured["chain"] == chain_bytes(side, side)
    ratio = measured["peak"] / measured["chain"]
    assert ratio <= PEAK_PER_CHAIN, f"peak {measured['peak'] / 1e6:.0f} MB is {ratio:.2f}x " \
                                    f"the chain's {measured['chain'] / 1e6:.0f} MB"
