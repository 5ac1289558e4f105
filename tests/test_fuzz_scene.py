"""Fuzzing scene files: random values of every TOML type at every key of the shipped
scenes (and deleted keys) give diagnostics at a line of the file, never an exception."""

from __future__ import annotations

import contextlib
import datetime
import subprocess
import sys
import tomllib
from pathlib import Path

import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image as PilImage

from wgshlb.diagnostics import DiagnosticError, SourceFile
from wgshlb.scene.build import build_scene
from wgshlb.scene.scene_file import parse_scene

ROOT = Path(__file__).resolve().parent.parent
SCENES = {path.name: tomllib.loads(path.read_text())
          for path in sorted((ROOT / "assets/scenes").glob("*.toml"))}
# A property of every type, so every branch of the value rule is reached from a file.
ALL_TYPES = """Shader AllTypes
{
    Property
    {
        float f {0.5} (0, g)
        float g {1} (0, 10)
        int i (-5, 5)
        uint u
        bool b
        vec2 v2
        ivec3 i3
        uvec4 u4
        color c
        mat2 m2
        mat3 m3
        mat4 m4
        float w[3]
        color cs[2]
        sampler2D t
        sampler2D tf {"img.png"}
    }
    Method { color MainShader() { return vec4(material.f); } }
}
"""
EXTRA_KEYS = ["f", "g", "i", "u", "b", "v2", "i3", "u4", "c", "m2", "m3", "m4", "w", "cs",
              "t", "tf", "nothing", "shader"]

scalars = st.one_of(
    st.integers(-(2**63), 2**63 - 1), st.sampled_from([0, 1, -1, 2**31, 2**32 + 5, 3]),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([1e39, -1e300, 0.5]),
    st.booleans(), st.text(max_size=8), st.sampled_from(["sphere", "Phong", "../shaders",
                                                         "/", "x.obj", "spot", "linear",
                                                         "img.png", "nearest", "mirror",
                                                         "all.shlb"]),
    st.just(datetime.date(2026, 12, 16)),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=5),
    st.dictionaries(st.sampled_from(["a", "file", "x", "filter", "wrap", "srgb", "mipmaps"]),
                    inner, max_size=3)), max_leaves=12)


def key_paths(data: dict, prefix: tuple = ()) -> list[tuple]:
    paths = []
    for key, value in data.items():
        path = (*prefix, key)
        paths.append(path)
        if isinstance(value, dict):
            paths += key_paths(value, path)
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for index, table in enumerate(value):
                paths += key_paths(table, (*path, index))
    return paths


def set_at(data: dict, path: tuple, value: object, delete: bool) -> None:
    node = data
    for part in path[:-1]:
        node = node[part]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value


@st.composite
def fuzzed_scenes(draw: st.DrawFn, shaders: Path) -> str:
    name = draw(st.sampled_from(sorted(SCENES)))
    data = tomllib.loads(tomli_w.dumps(SCENES[name]))  # a deep copy
    data["shaders"] = [str(ROOT / "assets/shaders"), str(shaders)]
    data["materials"]["all"] = {"shader": "AllTypes"}
    data["actors"][0]["material"] = "all"
    for _ in range(draw(st.integers(1, 4))):
        if draw(st.booleans()):
            path = ("materials", "all", draw(st.sampled_from(EXTRA_KEYS)))
        else:
            path = draw(st.sampled_from(key_paths(data)))
        # An earlier change may have replaced a table on the way: then nothing to set.
        with contextlib.suppress(KeyError, IndexError, TypeError):
            set_at(data, path, draw(values), delete=draw(st.integers(0, 9)) == 0)
    return tomli_w.dumps(data)


def all_types_folder(tmp_path: Path) -> Path:
    """The AllTypes shader, and an image beside it and beside the fuzzed scene."""
    folder = tmp_path / "all"
    folder.mkdir(exist_ok=True)
    (folder / "all.shlb").write_text(ALL_TYPES)
    for place in (folder, tmp_path):
        PilImage.new("RGB", (2, 2), (255, 0, 0)).save(place / "img.png")
    return folder


def check_scene_text(text: str, path: str) -> None:
    file = parse_scene(SourceFile(path, text))
    diagnostics = list(file.diagnostics)
    if not diagnostics:
        try:
            build_scene(file)
        except DiagnosticError as error:
            diagnostics = error.diagnostics
    lines = text.count("\n") + 1
    for diagnostic in diagnostics:
        assert diagnostic.path == path
        assert 1 <= diagnostic.line <= lines, diagnostic.format()
        assert diagnostic.format().startswith(f"{path}:{diagnostic.line}:{diagnostic.col}: "
                                              "error: ")


def test_the_all_types_shader_is_valid(tmp_path: Path) -> None:
    folder = all_types_folder(tmp_path)
    text = tomli_w.dumps({"shaders": [str(folder)],
                          "materials": {"all": {"shader": "AllTypes", "f": 0.25,
                                                "cs": [[1, 0, 0], [0, 1, 0]]}},
                          "actors": [{"mesh": "sphere", "material": "all"}]})
    built = build_scene(parse_scene(SourceFile("ok.toml", text)))
    assert built.materials["all"]["cs"].tolist() == [[1, 0, 0, 1], [0, 1, 0, 1]]
    assert built.materials["all"]["tf"].path == (folder / "img.png").resolve()


@settings(max_examples=600, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_random_values_at_every_key_give_diagnostics(data: st.DataObject,
                                                     tmp_path: Path) -> None:
    text = data.draw(fuzzed_scenes(all_types_folder(tmp_path)))
    check_scene_text(text, str(tmp_path / "fuzzed.toml"))


@settings(max_examples=5, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_render_cli_on_fuzzed_scenes_never_shows_a_traceback(data: st.DataObject,
                                                            tmp_path: Path) -> None:
    scene = tmp_path / "fuzzed.toml"
    scene.write_text(data.draw(fuzzed_scenes(all_types_folder(tmp_path))))
    result = subprocess.run(
        [sys.executable, "-m", "wgshlb.cli", "render", str(scene), "-o", str(tmp_path / "x.png"),
         "--size", "32", "16"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert result.returncode in (0, 1), result.stderr
    assert "Traceback" not in result.stderr and "Warning" not in result.stderr, result.stderr
    for line in result.stderr.splitlines():
        if not line.startswith(" "):  # the source line and caret are indented
            assert line.startswith(f"{scene}:"), result.stderr
