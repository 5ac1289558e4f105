"""The command-line contracts: exit codes, diagnostics on stderr, the layout JSON shape."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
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


def _declared_textures(glsl: str) -> dict[str, tuple[int | None, int, int | None]]:
    """Texture name -> (group, binding, sampler binding) as the GLSL declares it."""
    found: dict[str, tuple[int | None, int, int | None]] = {}
    for group, binding, name in re.findall(
            r"layout\(set = (\d+), binding = (\d+)\) uniform texture2D wgshlb_texture_(\w+);",
            glsl):
        sampler = re.search(rf"layout\(set = {group}, binding = (\d+)\) uniform sampler "
                            rf"wgshlb_sampler_{name};", glsl)
        assert sampler is not None, name
        found[name] = (int(group), int(binding), int(sampler[1]))
    for binding, name in re.findall(r"layout\(binding = (\d+)\) uniform sampler2D "
                                    r"wgshlb_texture_(\w+);", glsl):
        found[name] = (None, int(binding), None)
    return found


@pytest.mark.parametrize("target", ["vulkan", "gl"])
def test_layout_reports_textures_where_the_targets_glsl_binds_them(target: str) -> None:
    """The "textures" of `layout --json`, and the table's rows, against the declarations of
    the GLSL `glsl` prints for the same target."""
    shader = "tests/corpus/textures.shlb"
    glsl = wgshlb("glsl", shader, "--target", target)
    assert glsl.returncode == 0, glsl.stderr
    declared = _declared_textures(glsl.stdout)
    assert set(declared) == {"albedoMap", "mask"}
    shown = wgshlb("layout", shader, "--json", "--target", target)
    assert shown.returncode == 0, shown.stderr
    (textures,) = [s["textures"] for s in json.loads(shown.stdout)["shaders"]]
    assert {t["name"]: (t["group"], t["binding"], t["sampler_binding"]) for t in textures} \
        == declared
    table = wgshlb("layout", shader, "--target", target)
    assert table.returncode == 0, table.stderr
    lines = table.stdout.splitlines()
    assert f"textures (bound beside the block, target {target}):" in lines
    for name, slots in declared.items():
        (row,) = [line.split() for line in lines if line.split()[:2] == [name, "sampler2D"]]
        assert row[2:5] == ["-" if slot is None else str(slot) for slot in slots]


def test_check_compiles_with_the_targets_own_compiler(tmp_path: Path) -> None:
    """Without glslangValidator on PATH: the gl target, compiled by glslang, cannot be
    checked (a clear message, exit 1); vulkan and trace, compiled by naga, still are."""
    env = {**os.environ, "PATH": str(tmp_path)}  # nothing to run in it
    for target, code in (("gl", 1), ("vulkan", 0), ("trace", 0)):
        result = subprocess.run([sys.executable, "-m", "wgshlb.cli", "check", "--target",
                                 target], cwd=ROOT, capture_output=True, text=True,
                                timeout=120, env=env)
        assert result.returncode == code, (target, result.stdout, result.stderr)
        assert "Traceback" not in result.stderr and "internal error" not in result.stderr
        assert ("glslangValidator not found" in result.stderr) == (target == "gl"), target
        assert (f"{SHIPPED_SHADERS} shader(s): 0 error(s)" in result.stdout) == (code == 0)


def test_the_worker_starts_early_only_for_a_shader_not_proven(tmp_path: Path) -> None:
    """`render` starts the compile worker before the device only when the renderer will
    send a shader to it: asked of render/programs.py, against a proven store filled here
    with the GLSL that assemble_fragment makes (a shader its target refuses is no reason:
    it is reported, never compiled)."""
    from functools import partial

    from wgshlb.glsl.assemble import assemble_fragment
    from wgshlb.glsl.proven import ProvenShaders
    from wgshlb.language.library import load_library
    from wgshlb.render.programs import needs_worker

    (tmp_path / "big.shlb").write_text(  # 128 KiB: over any target's block limit
        "Shader Big { Property {\n  vec4 a[4096]\n  vec4 b[4096]\n}\n"
        "  Method { color MainShader() { return material.a[0]; } } }\n")
    refused = list(load_library([tmp_path / "big.shlb"]).shaders.values())
    shaders = list(load_library([ROOT / "assets/shaders"]).shaders.values())
    assert len(shaders) == SHIPPED_SHADERS and len(refused) == 1
    for batched in (True, False):
        assemble = partial(assemble_fragment, batched=batched)
        proven = ProvenShaders(tmp_path / f"proven-{batched}")
        assert needs_worker(shaders, assemble, None)
        assert needs_worker(shaders, assemble, proven)
        for shader in shaders[:-1]:
            proven.add(assemble(shader).glsl)
        assert needs_worker(shaders, assemble, proven)  # the last is not proven yet
        proven.add(assemble(shaders[-1]).glsl)
        assert not needs_worker(shaders + refused, assemble, proven)
        assert not needs_worker(refused, assemble, None)
