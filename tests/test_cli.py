"""The command-line contracts: exit codes, diagnostics on stderr, the layout JSON shape."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from conftest import SHIPPED_SHADERS

ROOT = Path(__file__).resolve().parent.parent
BROKEN = (
    "Shader Broken {\n  Property {\n    vec5 v\n  }\n"
    "  Method { color MainShader() { return vec4(1.0); } }\n}\n"
)


def wgshlb(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "wgshlb.cli", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def test_check_default_library_is_valid() -> None:
    result = wgshlb("check")
    assert result.returncode == 0, result.stderr
    assert f"{SHIPPED_SHADERS} shader(s): 0 error(s)" in result.stdout


def test_check_reports_errors_with_exit_1(tmp_path: Path) -> None:
    (tmp_path / "broken.shlb").write_text(BROKEN)
    result = wgshlb("check", str(tmp_path))
    assert result.returncode == 1
    first = result.stderr.splitlines()[0]
    assert first == f"{tmp_path / 'broken.shlb'}:3:5: error: " + first.split(": error: ")[1]
    assert "unknown type 'vec5'" in first
    assert "Traceback" not in result.stderr


def test_usage_errors_exit_2(tmp_path: Path) -> None:
    assert wgshlb("check", "--no-such-flag").returncode == 2
    assert wgshlb("layout").returncode == 2
    shader = ROOT / "assets/shaders/toon.shlb"
    result = wgshlb("layout", str(shader), "--shader", "NoSuchShader")
    assert result.returncode == 2 and "no shader named 'NoSuchShader'" in result.stderr


def test_missing_file_is_an_error_not_a_traceback(tmp_path: Path) -> None:
    result = wgshlb("check", str(tmp_path / "nothing.shlb"))
    assert result.returncode == 1 and "no such file or folder" in result.stderr
    result = wgshlb("layout", str(tmp_path / "nothing.shlb"))
    assert result.returncode == 1 and "Traceback" not in result.stderr


def test_layout_json_shape() -> None:
    result = wgshlb("layout", "tests/corpus/expressions.shlb", "--json")
    assert result.returncode == 0, result.stderr
    (shader,) = json.loads(result.stdout)["shaders"]
    assert set(shader) == {"name", "rules", "size", "members"}
    assert (shader["name"], shader["rules"], shader["size"]) == ("Expressions", "std140", 288)
    members = {m["name"]: m for m in shader["members"]}
    keys = {"name", "type", "glsl_type", "offset", "size", "align", "array_stride",
            "matrix_stride", "default", "range"}
    assert all(set(m) == keys for m in members.values())
    assert members["weights"] == {
        "name": "weights", "type": "float[4]", "glsl_type": "float[4]", "offset": 192,
        "size": 64, "align": 16, "array_stride": 16, "matrix_stride": 0,
        "default": [1.0, 2.0, 3.0, 4.0], "range": None,
    }
    assert members["rotation"]["glsl_type"] == "vec4[2]"  # mat2 as naga can read it
    assert members["enabled"]["default"] == [1] and members["enabled"]["glsl_type"] == "uint"
    assert members["full"]["range"] == ["partial", 1.0]
    assert members["shade"]["range"] == [0.0, 1.0]


def test_layout_rules_and_table() -> None:
    result = wgshlb("layout", "tests/corpus/expressions.shlb", "--rules", "std430", "--json")
    members = {m["name"]: m for m in json.loads(result.stdout)["shaders"][0]["members"]}
    assert members["weights"]["array_stride"] == 4
    table = wgshlb("layout", "assets/shaders/phong.shlb")
    assert table.returncode == 0
    assert "material block of 64 bytes" in table.stdout
    assert table.stdout.splitlines()[1].split()[:4] == ["name", "type", "glsl", "type"]


def test_glsl_prints_the_assembled_shader() -> None:
    result = wgshlb("glsl", "tests/corpus/annex_b.shlb")
    assert result.returncode == 0
    text = result.stdout
    assert text.startswith("#version 450\n")
    order = [text.index(s) for s in ("uniform Camera", "uniform Lights", "uniform MaterialBlock",
                                     "in vec3 gPosition", "vec4 MainShader()", "void main()")]
    assert order == sorted(order)
    assert "vec4 color = lights.ambient" in text  # Annex B's local named color is kept
