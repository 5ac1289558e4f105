"""Assembled GLSL compiles through wgpu/naga; naga's errors land on the user's lines; a
naga abort costs one diagnostic, not the process."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import require_adapter

from wgshlb.diagnostics import SourceFile
from wgshlb.glsl.assemble import assemble_fragment
from wgshlb.glsl.compile import IsolatedCompiler
from wgshlb.language.library import load_library, parse_source

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def compiler() -> Iterator[IsolatedCompiler]:
    require_adapter()
    with IsolatedCompiler() as isolated:
        yield isolated


def compile_text(compiler: IsolatedCompiler, text: str) -> list:
    shaders, diagnostics = parse_source(SourceFile("case.shlb", text))
    assert not diagnostics, [d.format() for d in diagnostics]
    return [d for s in shaders for d in compiler.compile(assemble_fragment(s))]


@pytest.mark.parametrize("folder", ["assets/shaders", "tests/corpus"])
def test_valid_shaders_compile(compiler: IsolatedCompiler, folder: str) -> None:
    library = load_library([ROOT / folder])
    assert not library.diagnostics
    assert library.shaders
    for shader in library.shaders.values():
        assert compiler.compile(assemble_fragment(shader)) == [], shader.name


GLSL_ERRORS = [
    # (method lines, line, col, part of the message)
    ("color MainShader() {\n  float x = undefinedThing;\n  return vec4(x);\n}",
     5, 13, "unknown variable 'undefinedThing'"),
    ("color MainShader() {\n  float x = 1.0\n  return vec4(x);\n}",
     6, 3, "unexpected 'return', expected ',' or ';'"),
    # An int the checker cannot type (its own refusals are in test_one_verdict.py): naga's
    # mismatch, which names the function, is put at the return.
    ("float helper() {\n  return lights.count;\n}\n"
     "color MainShader() { return vec4(helper()); }",
     5, 3, "does not match the return type of 'helper'"),
    ("color MainShader() {\n  return vec4(clamp(1.0), 1.0, 1.0, 1.0);\n}",
     5, 15, "no function 'clamp' takes these arguments"),
    ("color MainShader() {\n  material.level = 2.0;\n  return vec4(1.0);\n}",
     4, 7, "writes to something read-only"),
]


@pytest.mark.parametrize(("method", "line", "col", "message"), GLSL_ERRORS)
def test_naga_errors_map_to_user_lines(
    compiler: IsolatedCompiler, method: str, line: int, col: int, message: str
) -> None:
    text = "Shader S {\n  Property { float level {0.5} }\n  Method {\n" + method + "\n  }\n}\n"
    diagnostics = compile_text(compiler, text)
    assert [(d.line, d.col) for d in diagnostics] == [(line, col)], diagnostics
    assert message in diagnostics[0].message
    assert "Span" not in diagnostics[0].message and "Error {" not in diagnostics[0].message


def test_naga_abort_is_survived_and_located(compiler: IsolatedCompiler) -> None:
    text = (
        "Shader Crash {\n  Method {\n    void setIt(out float x) { x = 1.0; }\n"
        "    color MainShader() {\n      vec3 p = vec3(0.0);\n      setIt(p.y);\n"
        "      return vec4(p, 1.0);\n    }\n  }\n}\n"
        "Shader Fine {\n  Method { color MainShader() { return vec4(0.5); } }\n}\n"
    )
    shaders, _ = parse_source(SourceFile("crash.shlb", text))
    crash, fine = (assemble_fragment(s) for s in shaders)
    (diagnostic,) = compiler.compile(crash)
    assert (diagnostic.line, diagnostic.col) == (6, 7)
    assert "naga aborts" in diagnostic.message and "'p.y'" in diagnostic.message
    assert compiler.compile(fine) == []  # a fresh worker took over


def test_naga_abort_on_a_template_function_is_located(compiler: IsolatedCompiler) -> None:
    text = (
        "Shader LV {\n  Method {\n    color MainShader() {\n      vec3 L;\n"
        "      float ds[2];\n      lightVector(0, gPosition, L, ds[1]);\n"
        "      return vec4(L, ds[1]);\n    }\n  }\n}\n"
    )
    (diagnostic,) = compile_text(compiler, text)
    assert (diagnostic.line, diagnostic.col) == (6, 7)
    assert "argument 4 of 'lightVector'" in diagnostic.message


def test_bool_and_mat2_reach_method_code_as_declared(compiler: IsolatedCompiler) -> None:
    text = (
        "Shader Converted {\n  Property {\n    bool on {true}\n    bool flags[3]\n"
        "    mat2 turn {0, 1, -1, 0}\n    mat2 turns[2]\n  }\n  Method {\n"
        "    color MainShader() {\n      bool b = material.on && !material.flags[1];\n"
        "      vec2 v = material.turn * material.turns[1][0];\n"
        "      return vec4(v, b ? 1.0 : 0.0, 1.0);\n    }\n  }\n}\n"
    )
    assert compile_text(compiler, text) == []
