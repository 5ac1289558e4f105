"""Scene files: every shipped scene loads, saving round-trips, and each bad value is
reported at its file, line and key."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from wgshlb.diagnostics import DiagnosticError, SourceFile
from wgshlb.scene.build import build_scene
from wgshlb.scene.scene_file import load_scene, parse_scene, save_scene, scene_to_toml

ROOT = Path(__file__).resolve().parent.parent
SCENES = sorted((ROOT / "assets/scenes").glob("*.toml"))

HEADER = 'shaders = ["{shaders}"]\n\n[camera]\nposition = [0.0, 0.0, 5.0]\n\n'
MATERIAL = '[materials.red]\nshader = "Phong"\nShine = 10.0\n\n'
ACTOR = '[[actors]]\nmesh = "sphere"\nmaterial = "red"\n'


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.name)
def test_shipped_scenes_load_and_round_trip(path: Path) -> None:
    file = load_scene(path)
    built = build_scene(file)
    assert built.actors
    again = parse_scene(SourceFile("again.toml", scene_to_toml(file.scene)))
    assert not again.diagnostics
    assert again.scene == file.scene


def test_save_scene_writes_what_load_scene_reads(tmp_path: Path) -> None:
    file = load_scene(ROOT / "assets/scenes/shared.toml")
    file.scene.actors[0].visible = False
    file.scene.materials["red"].values["Shine"] = 12.5
    file.scene.shaders = [str(ROOT / "assets/shaders")]
    path = tmp_path / "saved.toml"
    save_scene(file.scene, path)
    again = load_scene(path)
    assert again.scene == file.scene
    assert build_scene(again).materials["red"]["Shine"].item() == 12.5


def test_a_materials_trace_reflectivity_is_a_renderer_setting(tmp_path: Path) -> None:
    path = write_scene(tmp_path, MATERIAL + "trace = { reflectivity = 0.25 }\n\n" + ACTOR)
    file = load_scene(path)
    assert file.scene.materials["red"].reflectivity == 0.25
    assert "trace" not in file.scene.materials["red"].values  # not a shader property
    build_scene(file)  # Phong has no property `trace`: no error
    again = parse_scene(SourceFile("again.toml", scene_to_toml(file.scene)))
    assert not again.diagnostics and again.scene == file.scene


def write_scene(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "scene.toml"
    path.write_text(HEADER.format(shaders=ROOT / "assets/shaders") + text)
    return path


# (scene text after the header, line, part of the message); the header has 5 lines.
BAD_SCENES = [
    (MATERIAL.replace('"Phong"', '"Nope"') + ACTOR, 7, "unknown shader 'Nope'"),
    (MATERIAL + "Shininess = 3.0\n\n" + ACTOR, 10, "no property 'Shininess'"),
    (MATERIAL + "Diffuse = [0.5, 0.5]\n\n" + ACTOR, 10, "materials.red.Diffuse"),
    (MATERIAL.replace("10.0", "2000.0") + ACTOR, 8, "within 0..1000"),
    (MATERIAL.replace("10.0", "nan") + ACTOR, 8, "finite"),
    (MATERIAL.replace("10.0", '"shiny"') + ACTOR, 8, "materials.red.Shine"),
    (MATERIAL + ACTOR.replace('"sphere"', '"teapot"'), 11, "unknown mesh 'teapot'"),
    (MATERIAL + ACTOR.replace('"sphere"', '"missing.obj"'), 11, "missing.obj"),
    (MATERIAL + ACTOR.replace('"red"', '"blue"'), 12, "unknown material 'blue'"),
    (MATERIAL + ACTOR + "position = [1.0, inf, 0.0]\n", 13, "finite"),
    (MATERIAL + ACTOR + "scale = [1.0, 2.0]\n", 13, "vec3 takes 3 values"),
    (MATERIAL + ACTOR + "colour = 3\n", 13, "unknown key"),
    ('[[lights]]\ntype = "laser"\n\n' + MATERIAL + ACTOR, 7, "expected one of directional"),
    (MATERIAL + ACTOR + "visible = 1\n", 13, "true or false"),
    (MATERIAL + ACTOR + "= broken\n", 13, "invalid TOML"),
    (MATERIAL + "trace = { reflectivity = 1.5 }\n\n" + ACTOR, 10, "within 0..1, got 1.5"),
    (MATERIAL + "trace = 0.5\n\n" + ACTOR, 10, "materials.red.trace: expected a table"),
    (MATERIAL + "trace = { shine = 0.5 }\n\n" + ACTOR, 10, "unknown key (trace takes"),
]


@pytest.mark.parametrize(("text", "line", "message"), BAD_SCENES)
def test_bad_scene_values_name_file_line_and_key(tmp_path: Path, text: str, line: int,
                                                 message: str) -> None:
    path = write_scene(tmp_path, text)
    with pytest.raises(DiagnosticError) as caught:
        build_scene(load_scene(path))
    found = [(d.path, d.line, d.message) for d in caught.value.diagnostics]
    assert any(p == str(path) and ln == line and message in m for p, ln, m in found), found


def test_render_cli_writes_png_float_and_stats(tmp_path: Path) -> None:
    png, npy = tmp_path / "demo.png", tmp_path / "demo.npy"
    result = subprocess.run(
        [sys.executable, "-m", "wgshlb.cli", "render", "assets/scenes/demo.toml", "-o", str(png),
         "--size", "120", "50", "--float", str(npy), "--stats"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    image = np.asarray(Image.open(png))
    values = np.load(npy)
    assert image.shape == (50, 120, 4) and values.shape == (50, 120, 4)
    expected = np.round(np.clip(values, 0, 1) * 255).astype(np.uint8)
    assert np.array_equal(image, expected)  # the PNG is the float output, rounded
    assert "pipeline switches    3" in result.stdout and "lights sent          2" in result.stdout


def test_render_cli_reports_scene_errors_without_traceback(tmp_path: Path) -> None:
    path = write_scene(tmp_path, MATERIAL.replace('"Phong"', '"Nope"') + ACTOR)
    result = subprocess.run(
        [sys.executable, "-m", "wgshlb.cli", "render", str(path), "-o", str(tmp_path / "x.png")],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 1
    assert result.stderr.startswith(f"{path}:7:1: error: materials.red.shader: unknown shader")
    assert "Traceback" not in result.stderr
