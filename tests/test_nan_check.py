"""`wgshlb render` on user shaders: --check-nan names the material that produced NaN or
Inf and finds none in the shipped scenes; a shader that aborts naga is a diagnostic."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def render_check(scene: Path, tmp_path: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "wgshlb.cli", "render", str(scene), "-o",
         str(tmp_path / "out.png"), "--size", "96", "64", "--check-nan"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_broken_user_shader_is_named_with_its_pixels(tmp_path: Path) -> None:
    scene = ROOT / "tests/nan_scene/scene.toml"
    result = render_check(scene, tmp_path)
    assert result.returncode == 1, result.stdout + result.stderr
    (line,) = [x for x in result.stderr.splitlines() if "NaN" in x]
    match = re.fullmatch(
        rf"{re.escape(str(scene))}: error: material 'broken' \(shader Unclamped\): (\d+) "
        r"pixel\(s\) with NaN or Inf, within x (\d+)\.\.(\d+), y (\d+)\.\.(\d+) .*", line)
    assert match, line
    pixels, x1 = int(match[1]), int(match[3])
    assert pixels > 100
    assert x1 < 48  # the broken sphere is the left one; the Phong one is clean
    assert "phong" not in result.stderr


@pytest.mark.parametrize("name", ["demo.toml", "shared.toml"])
def test_shipped_scenes_have_no_nan(tmp_path: Path, name: str) -> None:
    result = render_check(ROOT / "assets/scenes" / name, tmp_path)
    assert result.returncode == 0, result.stderr
    assert "no NaN or Inf" in result.stdout


def test_shader_that_aborts_naga_is_reported_by_render(tmp_path: Path) -> None:
    scene = ROOT / "tests/crash_scene/scene.toml"
    result = subprocess.run(
        [sys.executable, "-m", "wgshlb.cli", "render", str(scene), "-o", str(tmp_path / "x.png")],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 1
    crash = ROOT / "tests/crash_scene/crash.shlb"
    assert result.stderr.startswith(f"{crash}:11:13: error: argument 1 of 'setIt' is an "
                                    "out/inout parameter given 'p.y'")
    assert "Traceback" not in result.stderr and not (tmp_path / "x.png").exists()
