"""The shipped shaders are package data (wgshlb/assets/), found under their names by every
scene wherever it is; a scene's own shader of the same name overrides one, and `check`
says so; an unknown shader's message names what was searched (README, "Scenes")."""

from __future__ import annotations

import fnmatch
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
from conftest import require_adapter
from PIL import Image

from wgshlb.language.library import SHIPPED_SHADERS

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "wgshlb"
SCENE = """size = [32, 16]
{shaders}
[materials.m]
shader = "{shader}"

[[actors]]
material = "m"
mesh = "box"
scale = [3.0, 3.0, 3.0]
"""
RED_PHONG = """Shader Phong
{
    Property { color Diffuse }
    Method { color MainShader() { return vec4(1.0, 0.0, 0.0, 1.0); } }
}
"""


def wgshlb(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "wgshlb", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def assert_clean(result: subprocess.CompletedProcess[str], code: int) -> None:
    assert result.returncode == code, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr


def scene(folder: Path, shader: str, shaders: str = "") -> Path:
    path = folder / "scene.toml"
    path.write_text(SCENE.format(shaders=shaders, shader=shader))
    return path


def render(path: Path, *args: str) -> np.ndarray:
    out = path.parent / "out.png"
    result = wgshlb("render", str(path), "-o", str(out), *args, cwd=path.parent)
    assert_clean(result, 0)
    assert result.stderr == ""
    return np.asarray(Image.open(out))


def test_package_data_covers_every_shipped_file() -> None:
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())[
        "tool"]["setuptools"]["package-data"]["wgshlb"]
    shipped = [p.relative_to(PACKAGE).as_posix() for p in (PACKAGE / "assets").rglob("*")
               if p.is_file()]
    assert {"assets/shaders/phong.shlb", "assets/textures/brick.png"} <= set(shipped)
    assert [f for f in shipped if not any(fnmatch.fnmatch(f, p) for p in patterns)] == []
    assert SHIPPED_SHADERS == PACKAGE / "assets/shaders"


def test_a_scene_outside_the_repository_draws_the_shipped_shaders(tmp_path: Path) -> None:
    require_adapter()
    for shader in ("Phong", "TexturedPhong"):
        shipped = render(scene(tmp_path, shader))
        # The same files as the scene's own (a copy overrides the shipped ones): alike.
        copy = tmp_path / "copy"
        shutil.rmtree(copy, ignore_errors=True)
        shutil.copytree(SHIPPED_SHADERS.parent, copy)
        own = render(scene(tmp_path, shader, 'shaders = ["copy/shaders"]'))
        assert np.array_equal(shipped, own) and shipped[..., :3].max() > 0


def test_a_scenes_own_shader_overrides_the_shipped_one(tmp_path: Path) -> None:
    require_adapter()
    mine = tmp_path / "mine.shlb"
    mine.write_text(RED_PHONG)
    image = render(scene(tmp_path, "Phong", 'shaders = ["mine.shlb"]'))
    assert tuple(image[8, 16]) == (255, 0, 0, 255)  # its own constant, not Ds's Phong
    result = wgshlb("check", str(mine), cwd=tmp_path)
    assert_clean(result, 0)
    assert result.stderr.startswith(f"{mine}:1:1: note: Phong overrides the shipped Phong "
                                    f"({SHIPPED_SHADERS / 'phong.shlb'})\n")
    assert "checked 1 file(s), 1 shader(s): 0 error(s)" in result.stdout


def test_an_unknown_shader_names_what_was_searched(tmp_path: Path) -> None:
    (tmp_path / "mine.shlb").write_text(RED_PHONG.replace("Phong", "Mine"))
    path = scene(tmp_path, "Nope", 'shaders = ["mine.shlb"]')
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"), cwd=tmp_path)
    assert_clean(result, 1)
    assert result.stderr.startswith(
        f"{path}:4:1: error: materials.m.shader: unknown shader 'Nope' (searched shaders = "
        f'["mine.shlb"] and the shipped shaders ({SHIPPED_SHADERS}); found: LayoutProbe, '
        "Mine, OrenNayar, Phong, TexturedPhong, Toon)")


def test_root_does_not_confine_a_shipped_shaders_own_image(tmp_path: Path) -> None:
    require_adapter()
    inside = tmp_path / "jail"
    inside.mkdir()
    path = scene(inside, "TexturedPhong")
    assert render(path, "--root", str(inside))[..., :3].max() > 0


def test_check_without_paths_checks_the_shipped_shaders(tmp_path: Path) -> None:
    result = wgshlb("check", cwd=tmp_path)  # a folder with no assets/
    assert_clean(result, 0)
    count = len(list(SHIPPED_SHADERS.glob("*.shlb")))
    assert f"checked {count} file(s), {count} shader(s): 0 error(s)" in result.stdout
