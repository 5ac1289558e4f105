"""wgshlb.files in-process: the safe reader, the path policy and atomic writes, and the
loaders (library, scene, OBJ) that use them."""

from __future__ import annotations

import os
import stat
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from wgshlb import files
from wgshlb.diagnostics import DiagnosticError
from wgshlb.language.library import load_library, read_source, shlb_files
from wgshlb.render.output import write_float
from wgshlb.scene.meshes import MeshError, load_obj
from wgshlb.scene.scene_file import load_scene

ROOT = Path(__file__).resolve().parent.parent
SHADERS = ROOT / "assets/shaders"
MAIN = "Method { color MainShader() { return vec4(1.0); } }"


def finishes(call: Callable[[], Any], timeout: float = 20.0) -> Any:
    """call(), run in a thread so that a read that blocks fails the test, not hangs it."""
    outcome: dict[str, Any] = {}

    def target() -> None:
        try:
            outcome["value"] = call()
        except BaseException as error:  # handed to the test below
            outcome["error"] = error

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(timeout)
    assert not thread.is_alive(), "the call blocked"
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]


# --------------------------------------------------------------------------- reading


def test_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.shlb"
    os.mkfifo(fifo)
    with pytest.raises(files.ReadError) as caught:
        finishes(lambda: files.read_input(fifo, files.SHLB_LIMIT))
    assert caught.value.path == str(fifo)
    assert caught.value.reason == "not a regular file (it is a FIFO)"
    diagnostic = finishes(lambda: read_source(fifo))
    assert diagnostic.format() == f"{fifo}:1:1: error: cannot read file: not a regular file " \
                                  "(it is a FIFO)"


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/null"])
def test_devices_are_refused(device: str) -> None:
    with pytest.raises(files.ReadError, match="not a regular file \\(it is a character device"):
        finishes(lambda: files.read_input(device, files.SCENE_LIMIT))


def test_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(files.ReadError, match="it is a folder"):
        files.read_input(tmp_path, files.SHLB_LIMIT)


def test_limit_is_inclusive(tmp_path: Path) -> None:
    path = tmp_path / "eleven.shlb"
    path.write_bytes(b"x" * 11)
    assert files.read_input(path, 11) == b"x" * 11
    with pytest.raises(files.ReadError, match="larger than the 10 bytes limit"):
        files.read_input(path, 10)


def test_sparse_file_over_the_shlb_limit_is_not_read(tmp_path: Path) -> None:
    path = tmp_path / "huge.shlb"
    with path.open("wb") as out:
        out.truncate(files.SHLB_LIMIT + 1)  # sparse: no disk space, no reading needed
    (diagnostic,) = load_library([path]).diagnostics
    assert (diagnostic.path, diagnostic.line, diagnostic.col) == (str(path), 1, 1)
    assert diagnostic.message == "cannot read file: larger than the 64 MiB limit for this " \
                                 "kind of file"


def test_each_loader_uses_its_limit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    shader = tmp_path / "a.shlb"
    shader.write_text("Shader A { " + MAIN + " }\n")
    scene = tmp_path / "scene.toml"
    scene.write_text('size = [4, 4]\nshaders = ["."]\n')
    mesh = tmp_path / "quad.obj"
    mesh.write_bytes((ROOT / "tests/data/quad.obj").read_bytes())
    monkeypatch.setattr(files, "SHLB_LIMIT", 10)
    monkeypatch.setattr(files, "SCENE_LIMIT", 10)
    monkeypatch.setattr(files, "OBJ_LIMIT", 10)
    (diagnostic,) = load_library([shader]).diagnostics
    assert "larger than the 10 bytes limit" in diagnostic.message
    with pytest.raises(DiagnosticError) as caught:
        load_scene(scene)
    assert caught.value.diagnostics[0].format() == (
        f"{scene}:1:1: error: cannot read scene: larger than the 10 bytes limit for this kind "
        "of file")
    with pytest.raises(MeshError, match=f"cannot read OBJ file {mesh}: larger than the 10"):
        load_obj(mesh)


def test_obj_fifo_is_refused(tmp_path: Path) -> None:
    fifo = tmp_path / "mesh.obj"
    os.mkfifo(fifo)
    with pytest.raises(MeshError, match="not a regular file \\(it is a FIFO\\)"):
        finishes(lambda: load_obj(fifo))


# --------------------------------------------------------------------------- duplicates


def test_a_file_reached_twice_is_loaded_once(tmp_path: Path) -> None:
    alias = tmp_path / "alias.shlb"
    alias.symlink_to(SHADERS / "phong.shlb")
    every = ["LayoutProbe", "OrenNayar", "Phong", "TexturedPhong", "Toon"]
    for paths, names in (
        ([SHADERS, SHADERS / "phong.shlb"], every),  # through its folder and by name
        ([SHADERS / "toon.shlb", SHADERS / "toon.shlb"], ["Toon"]),  # named twice
        ([SHADERS, alias], every),  # through a symlink alias
    ):
        library = load_library(paths)
        assert library.diagnostics == []  # no "duplicate shader name" of itself
        assert sorted(library.shaders) == names
        assert len(library.files) == len(names)  # each file once
    found, problems = shlb_files([SHADERS / "phong.shlb", alias, SHADERS])
    assert problems == []
    assert found[0] == SHADERS / "phong.shlb"  # the first path that reached it is kept
    assert [p.name for p in found] == ["phong.shlb", "layout_probe.shlb", "orennayar.shlb",
                                       "textured_phong.shlb", "toon.shlb"]


# --------------------------------------------------------------------------- path policy


def test_scan_is_bounded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for i in range(6):
        (tmp_path / f"s{i}.shlb").write_text("")
    monkeypatch.setattr(files, "SCAN_LIMIT", 5)
    with pytest.raises(files.PathRefused, match="too large to scan \\(more than 5 entries\\)"):
        files.scan_shlb(tmp_path)
    (diagnostic,) = load_library([tmp_path]).diagnostics
    assert diagnostic.path == str(tmp_path) and "too large to scan" in diagnostic.message


def test_scan_skips_symlinked_and_hidden_folders(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub/a.shlb").write_text("")
    (tmp_path / ".hidden").mkdir()
    (tmp_path / ".hidden/b.shlb").write_text("")
    (tmp_path / "linked").symlink_to(SHADERS)
    (tmp_path / "notes.txt").write_text("")
    assert files.scan_shlb(tmp_path) == [tmp_path / "sub/a.shlb"]


def test_confine(tmp_path: Path) -> None:
    root = tmp_path / "root"
    (root / "inner").mkdir(parents=True)
    (tmp_path / "outside").mkdir()
    (root / "link").symlink_to(tmp_path / "outside")
    assert files.confine(root / "inner/../inner", root) == root / "inner"
    assert files.confine(tmp_path / "outside", None) == tmp_path / "outside"
    with pytest.raises(files.PathRefused) as caught:
        files.confine(root / "../outside", root, shown="../outside")
    assert str(caught.value) == f"../outside is outside the --root folder {root}"
    with pytest.raises(files.PathRefused, match=f"resolves to {tmp_path / 'outside'}"):
        files.confine(root / "link", root)


def test_shader_entries_must_be_shlb_files_or_folders(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    def no_reading(*args: object) -> bytes:
        raise AssertionError("the policy read a file")

    monkeypatch.setattr(files, "read_input", no_reading)
    with pytest.raises(files.PathRefused, match="/etc/passwd is not a .shlb file"):
        files.shader_files(Path("/etc/passwd"))
    with pytest.raises(files.PathRefused, match="gone.shlb: no such file or folder"):
        files.shader_files(tmp_path / "gone.shlb", shown="gone.shlb")
    assert files.shader_files(SHADERS / "toon.shlb") == [SHADERS / "toon.shlb"]
    with pytest.raises(files.PathRefused, match="quad.stl is not an .obj file"):
        files.mesh_file(tmp_path / "quad.stl", shown="quad.stl")
    assert files.mesh_file(tmp_path / "a" / ".." / "Quad.OBJ") == tmp_path / "Quad.OBJ"


def test_a_folders_files_are_confined_too(tmp_path: Path) -> None:
    root = tmp_path / "root"
    (root / "shaders").mkdir(parents=True)
    (root / "shaders/alias.shlb").symlink_to(SHADERS / "toon.shlb")
    with pytest.raises(files.PathRefused, match="alias.shlb is outside the --root folder"):
        files.shader_files(root / "shaders", root)


# --------------------------------------------------------------------------- writing


def test_output_checks(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    (tmp_path / "file").write_text("")
    cases = {
        tmp_path / "missing/x.png": f"no such folder {tmp_path / 'missing'}",
        tmp_path / "file/x.png": f"{tmp_path / 'file'} is not a folder",
        Path("/dev/full"): "not a regular file (it is a character device)",
        fifo: "not a regular file (it is a FIFO)",
        tmp_path: "not a regular file (it is a folder)",
    }
    for path, reason in cases.items():
        with pytest.raises(files.WriteError) as caught:
            files.check_output(path)
        assert str(caught.value) == f"cannot write {path}: {reason}"
    files.check_output(tmp_path / "file")  # an existing regular file may be replaced
    files.check_output(tmp_path / "new.png")
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)


def test_write_atomic_replaces_exactly_the_path(tmp_path: Path) -> None:
    path = tmp_path / "out"
    path.write_bytes(b"old")
    files.write_atomic(path, b"new")
    assert path.read_bytes() == b"new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_new_file_gets_the_usual_permissions(tmp_path: Path) -> None:
    umask = os.umask(0o022)
    try:
        files.write_atomic(tmp_path / "new", b"x")
    finally:
        os.umask(umask)
    assert stat.S_IMODE((tmp_path / "new").stat().st_mode) == 0o644


@pytest.mark.parametrize("failure", [OSError(28, "No space left on device"), KeyboardInterrupt()],
                         ids=["disk-full", "ctrl-c"])
def test_a_failed_write_leaves_the_previous_file(tmp_path: Path, failure: BaseException,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "out.png"
    path.write_bytes(b"previous image")

    def fsync(fd: int) -> None:  # the data is written; it fails on its way to the disk
        raise failure

    monkeypatch.setattr(os, "fsync", fsync)
    expected = files.WriteError if isinstance(failure, OSError) else KeyboardInterrupt
    with pytest.raises(expected) as caught:
        files.write_atomic(path, b"new image")
    if expected is files.WriteError:
        assert str(caught.value) == f"cannot write {path}: No space left on device"
    assert path.read_bytes() == b"previous image"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.png"]  # no temporary file


def test_os_reason_is_never_none() -> None:
    assert files.os_reason(OSError()) == "OSError"
    assert files.os_reason(BrokenPipeError(32, "Broken pipe")) == "Broken pipe"
    assert files.os_reason(OSError("no errno")) == "no errno"


def test_write_float_writes_the_name_given(tmp_path: Path) -> None:
    image = np.arange(24, dtype=np.float64).reshape(2, 3, 4) / 7
    write_float(tmp_path / "y", image)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["y"]
    assert np.array_equal(np.load(tmp_path / "y"), image.astype(np.float32))
