"""The CLI against hostile or broken surroundings: FIFOs and devices as inputs, scene
paths that leave their folder, outputs that cannot be written, a closed stdout, Ctrl-C.
Every case: a clear message (with file:line where a file is at fault), a non-zero exit,
never a traceback."""

from __future__ import annotations

import os
import resource
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import SHIPPED_SHADERS, require_adapter
from PIL import Image

from wgshlb import __version__

ROOT = Path(__file__).resolve().parent.parent
SHADERS = ROOT / "assets/shaders"
DEMO = ROOT / "assets/scenes/demo.toml"
QUAD = ROOT / "tests/data/quad.obj"


def wgshlb(*args: str, timeout: float = 120, **kwargs: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "wgshlb", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout, **kwargs)


def scene(folder: Path, shaders: str = '["shaders"]', mesh: str = "sphere",
          name: str = "scene.toml") -> Path:
    """A small scene: `shaders` on line 2, the actor's `mesh` on line 9."""
    path = folder / name
    path.write_text(f'size = [32, 16]\nshaders = {shaders}\n\n[materials.m]\nshader = "Phong"'
                    f'\n\n[[actors]]\nmaterial = "m"\nmesh = "{mesh}"\n')
    return path


def assert_clean_failure(result: subprocess.CompletedProcess[str], code: int = 1) -> None:
    assert result.returncode == code, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr
    assert "None" not in result.stderr
    assert "wrote" not in result.stdout


# --------------------------------------------------------------------------- inputs


@pytest.fixture
def fifo(tmp_path: Path) -> Path:
    path = tmp_path / "input.shlb"
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("command", ["layout", "glsl", "render", "check"])
@pytest.mark.parametrize("kind", ["fifo", "/dev/zero"])
def test_fifo_and_device_inputs_are_refused(command: str, kind: str, fifo: Path,
                                            tmp_path: Path) -> None:
    path = str(fifo) if kind == "fifo" else kind
    extra = ["-o", str(tmp_path / "out.png")] if command == "render" else []
    result = wgshlb(command, path, *extra, timeout=60)  # a blocking read fails on the timeout
    assert_clean_failure(result)
    what = "scene" if command == "render" else "file"
    device = "a FIFO" if kind == "fifo" else "a character device"
    assert f"{path}:1:1: error: cannot read {what}: not a regular file (it is {device})" \
        in result.stderr.splitlines()


def test_input_over_the_size_limit_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "huge.shlb"
    with path.open("wb") as out:
        out.truncate(64 * 1024 * 1024 + 1)  # sparse
    result = wgshlb("layout", str(path), timeout=60)
    assert_clean_failure(result)
    assert result.stderr.startswith(f"{path}:1:1: error: cannot read file: larger than the "
                                    "64 MiB limit")


def test_a_file_reached_twice_is_not_a_duplicate_of_itself(tmp_path: Path) -> None:
    alias = tmp_path / "alias.shlb"
    alias.symlink_to(SHADERS / "phong.shlb")
    for paths in ([str(SHADERS), str(SHADERS / "phong.shlb")], [str(SHADERS), str(alias)]):
        result = wgshlb("check", *paths)
        assert result.returncode == 0, result.stderr
        assert f"checked {SHIPPED_SHADERS} file(s), {SHIPPED_SHADERS} shader(s): 0 error(s)" \
            in result.stdout
        assert "duplicate" not in result.stderr


# --------------------------------------------------------------------------- scene paths


def test_scene_naming_a_system_file_is_refused_unread(tmp_path: Path) -> None:
    path = scene(tmp_path, '["/etc/passwd"]')
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"))
    assert_clean_failure(result)
    assert result.stderr.startswith(f"{path}:2:1: error: shaders: /etc/passwd is not a .shlb "
                                    "file or a folder of them")
    first_line = Path("/etc/passwd").read_text().splitlines()[0]
    assert first_line not in result.stderr and "root:" not in result.stderr


def test_scene_naming_the_filesystem_root_is_refused_quickly(tmp_path: Path) -> None:
    path = scene(tmp_path, '["/"]')
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"), timeout=60)
    assert_clean_failure(result)
    assert result.stderr.startswith(f"{path}:2:1: error: shaders: / is too large to scan")


def test_mesh_that_is_not_a_regular_file(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "mesh.obj")
    (tmp_path / "shaders").symlink_to(SHADERS)
    path = scene(tmp_path, mesh="mesh.obj")
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"), timeout=60)
    assert_clean_failure(result)
    assert result.stderr.startswith(f"{path}:9:1: error: actors[0].mesh: cannot read OBJ file "
                                    f"{tmp_path / 'mesh.obj'}: not a regular file (it is a FIFO)")


@pytest.fixture
def root(tmp_path: Path) -> Path:
    """root/ with its own copy of the shaders and the quad; outside/ next to it."""
    inside = tmp_path / "root"
    (inside / "shaders").mkdir(parents=True)
    for shader in SHADERS.glob("*.shlb"):
        (inside / "shaders" / shader.name).write_bytes(shader.read_bytes())
    (inside / "quad.obj").write_bytes(QUAD.read_bytes())
    outside = tmp_path / "outside"
    (outside / "shaders").mkdir(parents=True)
    (outside / "shaders/phong.shlb").write_bytes((SHADERS / "phong.shlb").read_bytes())
    (outside / "quad.obj").write_bytes(QUAD.read_bytes())
    (inside / "escape").symlink_to(outside / "shaders")
    return inside


@pytest.mark.parametrize(("shaders", "mesh", "line", "named"), [
    ('["../outside/shaders"]', "sphere", 2, "shaders: ../outside/shaders"),
    ('["/etc"]', "sphere", 2, "shaders: /etc"),
    ('["escape"]', "sphere", 2, "shaders: escape"),
    ('["shaders"]', "../outside/quad.obj", 9, "actors[0].mesh: ../outside/quad.obj"),
], ids=["dotdot-folder", "absolute", "symlink", "obj"])
def test_root_confines_every_path_the_scene_names(root: Path, shaders: str, mesh: str,
                                                  line: int, named: str) -> None:
    path = scene(root, shaders, mesh)
    result = wgshlb("render", str(path), "-o", str(root.parent / "out.png"), "--root",
                    str(root))
    assert_clean_failure(result)
    assert result.stderr.startswith(f"{path}:{line}:1: error: {named} is outside the --root "
                                    f"folder {root}")


def test_root_confines_a_folders_files_and_the_scene_itself(root: Path) -> None:
    (root / "shaders/alias.shlb").symlink_to(root.parent / "outside/shaders/phong.shlb")
    path = scene(root)
    result = wgshlb("render", str(path), "-o", str(root.parent / "out.png"), "--root",
                    str(root))
    assert_clean_failure(result)
    assert result.stderr.startswith(f"{path}:2:1: error: shaders: {root / 'shaders/alias.shlb'}"
                                    f" is outside the --root folder {root}")
    outside = scene(root.parent, '["root/shaders"]')
    result = wgshlb("render", str(outside), "-o", str(root.parent / "out.png"), "--root",
                    str(root))
    assert_clean_failure(result)
    assert result.stderr == f"{outside}:1:1: error: {outside} is outside the --root folder " \
                            f"{root}\n"


def test_a_scene_inside_its_root_renders(root: Path) -> None:
    require_adapter()
    path = scene(root, '["shaders"]', "quad.obj")
    out = root.parent / "out.png"
    result = wgshlb("render", str(path), "-o", str(out), "--root", str(root))
    assert result.returncode == 0, result.stderr
    assert np.asarray(Image.open(out)).shape == (16, 32, 4)


def test_root_is_only_an_option_of_render(root: Path) -> None:
    result = wgshlb("check", "--root", str(root), str(SHADERS))
    assert result.returncode == 2 and "unrecognized arguments: --root" in result.stderr
    result = wgshlb("render", str(DEMO), "-o", str(root / "x.png"), "--root", str(root / "no"))
    assert result.returncode == 2 and "--root" in result.stderr


def test_scene_size_over_the_adapters_maximum_is_at_the_size_key(tmp_path: Path) -> None:
    require_adapter()
    (tmp_path / "shaders").symlink_to(SHADERS)
    path = scene(tmp_path)
    path.write_text(path.read_text().replace("size = [32, 16]", "size = [100000, 16]"))
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"))
    assert_clean_failure(result)
    assert result.stderr.startswith(f"{path}:1:1: error: size: 100000 x 16 is too large: this "
                                    "adapter's images are at most ")
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"), "--size", "100000",
                    "16")
    assert_clean_failure(result, 2)
    assert "--size 100000 16: this adapter's images are at most " in result.stderr


# --------------------------------------------------------------------------- outputs


def test_float_writes_exactly_the_path_given(tmp_path: Path) -> None:
    require_adapter()
    png, values = tmp_path / "x.png", tmp_path / "y"
    result = wgshlb("render", str(DEMO), "-o", str(png), "--size", "40", "20", "--float",
                    str(values))
    assert result.returncode == 0, result.stderr
    assert f"wrote {values} (float32 shader outputs)" in result.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.png", "y"]
    floats = np.load(values)
    expected = np.round(np.clip(floats, 0, 1) * 255).astype(np.uint8)
    assert np.array_equal(np.asarray(Image.open(png)), expected)


@pytest.mark.parametrize("option", ["-o", "--float"])
def test_a_device_is_never_replaced(option: str, tmp_path: Path) -> None:
    args = ["-o", "/dev/full"] if option == "-o" else ["-o", str(tmp_path / "x.png"),
                                                       "--float", "/dev/full"]
    result = wgshlb("render", str(DEMO), *args)
    assert_clean_failure(result)
    assert result.stderr == "wgshlb: cannot write /dev/full: not a regular file (it is a " \
                            "character device)\n"
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)
    assert not Path("/dev/full.npy").exists() and list(tmp_path.iterdir()) == []


def test_output_must_be_png(tmp_path: Path) -> None:
    result = wgshlb("render", str(DEMO), "-o", str(tmp_path / "x.jpg"))
    assert_clean_failure(result, 2)
    assert "the image is written as PNG" in result.stderr
    assert list(tmp_path.iterdir()) == []
    assert wgshlb("render", str(DEMO), "-o", str(tmp_path / "x.PNG"), "--float",
                  str(tmp_path / "x.PNG")).returncode == 2  # one file for both


def test_output_into_a_missing_folder_fails_before_rendering(tmp_path: Path) -> None:
    out = tmp_path / "missing/x.png"
    result = wgshlb("render", str(DEMO), "-o", str(out), "--stats")
    assert_clean_failure(result)
    assert result.stderr == f"wgshlb: cannot write {out}: no such folder {out.parent}\n"
    assert result.stdout == ""  # no frame statistics: nothing was rendered
    assert list(tmp_path.rglob("*.png")) == []


def _file_size_limit(limit: int) -> None:
    """A full disk, as far as this process can tell: writes past `limit` bytes fail."""
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of death


@pytest.mark.parametrize("option", ["-o", "--float"])
def test_a_full_disk_leaves_the_previous_output(option: str, tmp_path: Path) -> None:
    require_adapter()
    png, values = tmp_path / "out.png", tmp_path / "out.npy"
    args = ["render", str(DEMO), "--size", "200", "80", "-o", str(png)]
    assert wgshlb(*args).returncode == 0
    assert png.stat().st_size > 2048  # the new PNG does not fit under the limit below
    target = png if option == "-o" else values
    if option == "--float":
        args += ["--float", str(values)]
    previous = os.urandom(64 * 1024)
    target.write_bytes(previous)
    before = sorted(p.name for p in tmp_path.iterdir())
    limit = 2048 if option == "-o" else 64 * 1024 - 1
    env = dict(os.environ, WGSHLB_CACHE_DIR="off", MESA_SHADER_CACHE_DISABLE="true")
    result = wgshlb(*args, env=env, preexec_fn=lambda: _file_size_limit(limit))
    assert result.returncode == 1, result.stderr
    assert result.stderr == f"wgshlb: cannot write {target}: File too large\n"
    assert target.read_bytes() == previous
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no temporary file left


# --------------------------------------------------------------------------- the process

# stdout buffered as it is for users: PYTHONUNBUFFERED would hide the flush at exit.
BUFFERED = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}


def test_a_closed_stdout_is_quiet(tmp_path: Path) -> None:
    text = (SHADERS / "phong.shlb").read_text()
    many = tmp_path / "many.shlb"
    # Far more GLSL than a pipe holds, so the writes go on after the reader is gone.
    many.write_text("".join(text.replace("Shader Phong", f"Shader Phong{i}")
                            for i in range(200)))
    process = subprocess.Popen([sys.executable, "-m", "wgshlb", "glsl", str(many)], cwd=ROOT,
                               env=BUFFERED, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert process.stdout is not None and process.stderr is not None
    assert process.stdout.readline() == b"// ---- Shader Phong0 ----\n"
    process.stdout.close()  # like `| head -1`
    errors = process.stderr.read()
    assert process.wait(timeout=60) == 1
    assert errors == b""


@pytest.mark.parametrize("command", ["glsl", "layout"])
def test_a_stdout_closed_before_any_output_is_quiet(command: str) -> None:
    # The output fits stdout's buffer, so only the last flush meets the closed pipe.
    process = subprocess.Popen([sys.executable, "-m", "wgshlb", command,
                                str(SHADERS / "phong.shlb")], cwd=ROOT, env=BUFFERED,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert process.stdout is not None and process.stderr is not None
    process.stdout.close()
    errors = process.stderr.read()
    assert process.wait(timeout=60) == 1
    assert errors == b""


def test_version() -> None:
    result = wgshlb("--version")
    assert (result.returncode, result.stdout) == (0, f"wgshlb {__version__}\n")
    assert __version__ == "0.1.0"


def test_python_m_wgshlb_is_the_command() -> None:
    result = wgshlb("check")
    assert result.returncode == 0, result.stderr
    assert f"checked {SHIPPED_SHADERS} file(s), {SHIPPED_SHADERS} shader(s): 0 error(s)" \
            in result.stdout


@pytest.mark.parametrize("delay", [0.05, 0.2, 0.5, 1.0, 2.0])
def test_ctrl_c_during_start_up_and_rendering(delay: float, tmp_path: Path) -> None:
    out = tmp_path / "demo.png"
    process = subprocess.Popen([sys.executable, "-m", "wgshlb", "render", str(DEMO), "-o",
                                str(out)], cwd=ROOT, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=120)
    if "Fatal Python error: init_import_site" in stderr \
            or "Could not import runpy module" in stderr:
        # On a loaded machine the signal can land while CPython itself still starts
        # (site.py runs the venv's .pth files, or `-m` imports runpy), before any code of
        # wgshlb's: not ours.
        assert "wgshlb" not in stderr, stderr
        return
    assert "Traceback" not in stderr
    if process.returncode == -signal.SIGINT:
        # Before Python installs its own handler (the first milliseconds of the
        # interpreter, on a loaded machine), the default action ends it: silently.
        assert stderr == ""
    elif process.returncode != 130:
        # It had finished before the signal came: then it rendered (or reported, say, a
        # missing adapter) as it would have anyway.
        assert process.returncode in (0, 1), (process.returncode, stderr)
        assert ("wrote" in stdout) == (process.returncode == 0)
    else:
        assert stderr == ""
    # Written atomically: the whole image or nothing, and no temporary file either way.
    assert [p.name for p in tmp_path.iterdir()] in ([], ["demo.png"])
    if out.exists():
        assert Image.open(out).size == (960, 400)


def test_an_import_error_caused_by_ctrl_c_counts_as_ctrl_c() -> None:
    from wgshlb.interrupts import interrupted

    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as inner:
            raise ImportError("numpy C-extensions failed") from inner
    except ImportError as error:
        assert interrupted(error)
    assert not interrupted(ImportError("no module named x"))


def test_the_entry_point_imports_nothing_heavy_before_its_try() -> None:
    """A Ctrl-C is caught only inside main's try: before it, __main__ imports sys alone, and
    the interrupt handling it installs there (interrupts.py) imports nothing of wgshlb's."""
    import ast

    package = ROOT / "wgshlb"
    entry = ast.parse((package / "__main__.py").read_text())
    top_level = {alias.name for node in entry.body if isinstance(node, ast.Import)
                 for alias in node.names}
    top_level |= {node.module for node in entry.body if isinstance(node, ast.ImportFrom)}
    assert top_level == {"__future__", "sys"}, top_level
    handling = ast.parse((package / "interrupts.py").read_text())
    imported = [alias.name for node in ast.walk(handling) if isinstance(node, ast.Import)
                for alias in node.names]
    imported += [node.module or "" for node in ast.walk(handling)
                 if isinstance(node, ast.ImportFrom)]
    assert imported and not [name for name in imported if name.startswith("wgshlb")], imported
