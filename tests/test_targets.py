"""GLSL targets: `wgshlb glsl --target vulkan|gl` output compiles with glslang under that
target's semantics for every shipped and test shader; each target reserves its templates'
names and checks its own limits, wherever the shader was checked; every uniform block
says std140; the parse cache keeps the targets' results apart."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from conftest import SHIPPED_SHADERS

from wgshlb.diagnostics import DiagnosticError, SourceFile
from wgshlb.glsl.assemble import assemble_fragment
from wgshlb.glsl.targets import GL, TARGETS, VULKAN, Target
from wgshlb.language.cache import ParseCache
from wgshlb.language.library import parse_source
from wgshlb.language.model import Shader
from wgshlb.language.rules import NO_TARGET, LanguageRules

ROOT = Path(__file__).resolve().parent.parent
SHADER_FILES = sorted([*(ROOT / "assets/shaders").glob("*.shlb"),
                       *(ROOT / "tests/corpus").glob("*.shlb"),
                       *(ROOT / "tests/nan_scene/shaders").glob("*.shlb"),
                       *(ROOT / "tests/crash_scene").glob("*.shlb")])
MAIN = "Method { color MainShader() { return vec4(1.0); } }"
# The names a user's code shares a scope with, as the README lists them.
DOCUMENTED = {"camera", "viewMatrix", "projectionMatrix", "projectionType", "viewDir",
              "lights", "ambient", "count", "props", "Light", "material", "gPosition",
              "gNormal", "gColor", "viewVector", "shadingNormal", "lightVector", "lightColor"}


def wgshlb(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "wgshlb", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120, check=False)


@pytest.fixture(scope="module")
def glslang() -> str:
    found = shutil.which("glslangValidator")
    if found is None:
        print("\nskipped: glslangValidator not found: install glslang-tools")
        pytest.skip("glslangValidator not found: install glslang-tools")
    return found


def glslang_errors(glslang: str, source: str, stage: str, target: Target) -> str:
    """glslang's complaints about a stage under the target's semantics ('' when none):
    -V is Vulkan, no option OpenGL (GLSL 4.50 core)."""
    with tempfile.TemporaryDirectory(prefix="targets-") as folder:
        path = Path(folder) / f"stage.{stage}"
        path.write_text(source)
        options = list(target.dialect.glslang_options)
        if "-V" in options:
            options += ["-o", str(Path(folder) / "stage.spv")]
        result = subprocess.run([glslang, *options, "-S", stage, str(path)],
                                capture_output=True, text=True, check=False)
        return "" if result.returncode == 0 else result.stdout + result.stderr


def shader_names(path: Path) -> list[str]:
    (_, *shaders) = re.split(r"^\s*Shader\s+(\w+)", path.read_text(), flags=re.M)
    return shaders[::2]


CASES = [(path, name) for path in SHADER_FILES for name in shader_names(path)]


@pytest.mark.parametrize("target", TARGETS, ids=str)
@pytest.mark.parametrize(("path", "name"), CASES,
                         ids=[f"{p.parent.name}/{p.name}:{n}" for p, n in CASES])
def test_glsl_command_output_compiles_for_the_target(glslang: str, target: str, path: Path,
                                                     name: str) -> None:
    result = wgshlb("glsl", str(path), "--shader", name, "--target", target)
    assert result.returncode == 0, result.stderr
    stage = {"fragment": "frag", "compute": "comp"}[TARGETS[target].stage]
    assert glslang_errors(glslang, result.stdout, stage, TARGETS[target]) == ""


@pytest.mark.parametrize("target", TARGETS.values(), ids=lambda target: target.name)
def test_vertex_stage_compiles_for_the_target(glslang: str, target: Target) -> None:
    assert glslang_errors(glslang, target.vertex_source(), "vert", target) == ""


def test_gl_output_is_not_vulkan_glsl(glslang: str) -> None:
    """The gl text is OpenGL GLSL: glslang refuses Vulkan's `set =` there, and a GL
    uniform outside a block in Vulkan; so each target's output is its own."""
    shader = parse_source(SourceFile("p.shlb", (ROOT / "assets/shaders/phong.shlb")
                                     .read_text()))[0][0]
    vulkan, gl = assemble_fragment(shader, VULKAN).glsl, assemble_fragment(shader, GL).glsl
    assert "set =" in vulkan and "set =" not in gl
    assert "set" in glslang_errors(glslang, vulkan, "frag", GL)
    assert glslang_errors(glslang, GL.vertex_source(), "vert", VULKAN) != ""


_BLOCK = re.compile(r"^(.*)\b(uniform|buffer)\s+(\w+)\s*\{", re.M)


@pytest.mark.parametrize("target", TARGETS.values(), ids=lambda target: target.name)
def test_every_block_says_its_layout(target: Target) -> None:
    shader = parse_source(SourceFile("e.shlb", (ROOT / "tests/corpus/expressions.shlb")
                                     .read_text()))[0][0]
    for source in (assemble_fragment(shader, target).glsl, target.vertex_source()):
        blocks = _BLOCK.findall(source)
        assert blocks
        for qualifiers, kind, name in blocks:
            packing = "std140" if kind == "uniform" else "std430"
            assert re.search(rf"layout\({packing}\b", qualifiers), (name, qualifiers)


# --- what each target reserves and limits, wherever the shader was checked ---


def one_shader(text: str, rules: LanguageRules = NO_TARGET) -> Shader:
    (shader,), diagnostics = parse_source(SourceFile("t.shlb", text), rules)
    assert not diagnostics, [d.format() for d in diagnostics]
    return shader


@pytest.mark.parametrize("target", TARGETS.values(), ids=lambda target: target.name)
def test_template_names_are_reserved_for_every_target(target: Target) -> None:
    reserved = target.language_rules.reserved_names
    assert reserved >= DOCUMENTED
    for name in sorted(reserved):
        text = f"Shader A {{\n  Property {{\n    float {name}\n  }}\n  {MAIN}\n}}"
        shaders, diagnostics = parse_source(SourceFile("t.shlb", text), target.language_rules)
        assert not shaders
        why = ("starts with 'wgshlb_', reserved for the generated code"
               if name.startswith("wgshlb_") else "is declared by the shader template")
        assert [(d.line, d.col, d.message) for d in diagnostics] == [
            (3, 11, f"property name '{name}' {why}")]


def test_a_shader_checked_without_a_target_is_refused_by_the_target() -> None:
    """The language alone does not know the templates; the target's own check (which the
    assembly runs) reports the same error at the same place."""
    text = ("Shader A {\n  Property {\n    float gPosition\n  }\n  Method {\n"
            "    float lightVector() { return 1.0; }\n    color MainShader() "
            "{ return vec4(1.0); }\n  }\n}")
    shader = one_shader(text)
    _, checked = parse_source(SourceFile("t.shlb", text), VULKAN.language_rules)
    for target in TARGETS.values():
        problems = target.check(shader)
        assert [(d.line, d.col, d.message) for d in problems] == [
            (d.line, d.col, d.message) for d in checked] == [
            (3, 11, "property name 'gPosition' is declared by the shader template"),
            (6, 11, "function name 'lightVector' is declared by the shader template")]
        with pytest.raises(DiagnosticError) as refused:
            assemble_fragment(shader, target)
        assert refused.value.diagnostics == problems


def test_limits_are_the_targets() -> None:
    # 2048 vec4 = 32 KiB: within vulkan's (WebGPU's) 64 KiB, over OpenGL 4.5's 16 KiB.
    shader = one_shader(f"Shader Mid {{ Property {{ vec4 a[2048] }} {MAIN} }}")
    assert VULKAN.check(shader) == []
    (problem,) = GL.check(shader)
    assert (problem.line, problem.col) == (1, 8)
    assert "needs 32768 bytes; OpenGL 4.5 guarantees 16384" in problem.message


def test_glsl_command_reports_the_targets_limit(tmp_path: Path) -> None:
    path = tmp_path / "mid.shlb"
    path.write_text(f"Shader Mid {{ Property {{ vec4 a[2048] }} {MAIN} }}\n")
    assert wgshlb("glsl", str(path)).returncode == 0
    refused = wgshlb("glsl", str(path), "--target", "gl")
    assert refused.returncode == 1 and refused.stdout == ""
    assert f"{path}:1:8: error: the material block of 'Mid' needs 32768 bytes" in refused.stderr


def test_parse_cache_keeps_rules_apart(tmp_path: Path) -> None:
    text = f"Shader A {{\n  Property {{\n    float gColor\n  }}\n  {MAIN}\n}}"
    source = SourceFile("t.shlb", text)
    cache = ParseCache(tmp_path)
    assert cache.key(source) != cache.key(source, VULKAN.language_rules)
    assert cache.check_file(source).shaders  # the language alone allows it
    result = cache.check_file(source, VULKAN.language_rules)  # not the entry above
    assert not result.shaders and "declared by the shader template" in \
        result.diagnostics[0].message
    assert (cache.hits, cache.misses) == (0, 2)
    assert not ParseCache(tmp_path).check_file(source, VULKAN.language_rules).shaders


# --- the command line ---


def test_layout_json_per_target() -> None:
    """Same bytes, declared as each target's compiler takes them."""
    shown = {}
    for target in TARGETS:
        result = wgshlb("layout", "tests/corpus/expressions.shlb", "--json", "--target", target)
        assert result.returncode == 0, result.stderr
        shown[target] = {m["name"]: m for m in json.loads(result.stdout)["shaders"][0]["members"]}
    default = wgshlb("layout", "tests/corpus/expressions.shlb", "--json")
    assert json.loads(default.stdout)["shaders"][0]["members"] == list(shown["vulkan"].values())
    for name in ("rotation", "enabled"):
        vulkan, gl = shown["vulkan"][name], shown["gl"][name]
        assert {k: v for k, v in vulkan.items() if k != "glsl_type"} == \
            {k: v for k, v in gl.items() if k != "glsl_type"}
    assert (shown["vulkan"]["rotation"]["glsl_type"], shown["gl"]["rotation"]["glsl_type"]) \
        == ("vec4[2]", "mat2")
    assert (shown["vulkan"]["enabled"]["glsl_type"], shown["gl"]["enabled"]["glsl_type"]) \
        == ("uint", "bool")


def test_check_for_gl_compiles_with_glslang(glslang: str, tmp_path: Path) -> None:
    result = wgshlb("check", "--target", "gl")
    assert result.returncode == 0, result.stderr
    assert f"{SHIPPED_SHADERS} shader(s): 0 error(s)" in result.stdout
    bad = tmp_path / "bad.shlb"
    bad.write_text("Shader Bad\n{\n    Property { float k {0.5} }\n    Method\n    {\n"
                   "        color MainShader() {\n"
                   "            float x = material.k + undefinedThing;\n"
                   "            return vec4(x);\n        }\n    }\n}\n")
    result = wgshlb("check", str(bad), "--target", "gl")
    assert result.returncode == 1
    assert result.stderr.splitlines()[0] == (
        f"{bad}:7:36: error: undeclared identifier 'undefinedThing' (glslang)")


def test_unknown_target_is_a_usage_error() -> None:
    result = wgshlb("glsl", "assets/shaders/phong.shlb", "--target", "metal")
    assert result.returncode == 2 and "invalid choice: 'metal'" in result.stderr


@pytest.mark.parametrize("target", TARGETS.values(), ids=lambda target: target.name)
def test_source_map_covers_filled_values(target: Target) -> None:
    """A byte of a value the target filled in maps to its placeholder's template line; a
    byte of the user's code to the user's line, in every target."""
    text = "Shader A {\n  Property { float k }\n  Method {\n    color MainShader() {\n" \
           "      return vec4(material.k);\n    }\n  }\n}\n"
    assembled = assemble_fragment(one_shader(text), target)
    data = assembled.glsl.encode()
    qualifier = target.dialect.resource_layout("MaterialBlock").encode()
    where = assembled.locate(data.index(qualifier) + len(qualifier) - 2, "x")
    assert where.message == "x (in template material_block.glsl, line 6: an error of wgshlb " \
                            "itself)"
    where = assembled.locate(data.index(b"vec4(material.k)") + 5, "x")
    assert (where.line, where.col) == (5, 19)
