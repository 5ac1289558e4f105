"""The .shlb front end: a valid corpus parses to the intended model, and every invalid
case is reported at its exact line and column."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from wgshlb.diagnostics import SourceFile
from wgshlb.glsl.targets import VULKAN
from wgshlb.language.library import load_library, parse_source
from wgshlb.language.model import Shader

CORPUS = Path(__file__).parent / "corpus"
MAIN = "Method { color MainShader() { return vec4(1.0); } }"


def parse_text(text: str, path: str = "case.shlb") -> tuple[list[Shader], list]:
    """Checked as the command line and the renderer check: for the vulkan target, whose
    template names are reserved (tests/test_targets.py covers every target)."""
    return parse_source(SourceFile(path, text), VULKAN.language_rules)


def only_shader(text: str) -> Shader:
    shaders, diagnostics = parse_text(text)
    assert not diagnostics, [d.format() for d in diagnostics]
    assert len(shaders) == 1
    return shaders[0]


def test_annex_b_verbatim_parses() -> None:
    shaders, diagnostics = parse_source(SourceFile("annex_b.shlb",
                                                   (CORPUS / "annex_b.shlb").read_text()))
    assert not diagnostics
    (shader,) = shaders
    assert shader.name == "OrenNayar"
    assert [(p.name, p.default) for p in shader.properties] == [
        ("roughness", (0.0,)), ("albedo", (0.2,))]
    (main,) = shader.functions
    text = main.source_text(shader.source)
    assert text.startswith("color MainShader(){") and text.endswith("return color;\n        }")


def test_braces_in_comments_and_nested_blocks() -> None:
    source = (CORPUS / "braces_and_comments.shlb").read_text()
    shader = only_shader(source)
    assert [p.name for p in shader.properties] == ["level"]  # the commented one is gone
    nested = shader.functions[0]
    body = nested.source_text(shader.source)
    assert "// a closing brace in a comment: }" in body  # comments are kept verbatim
    assert "/* and an opening one: { */" in body
    assert body.rstrip().endswith("return x;\n        }")


def test_several_shaders_per_file() -> None:
    shaders, diagnostics = parse_text((CORPUS / "several.shlb").read_text())
    assert not diagnostics
    assert [s.name for s in shaders] == ["First", "Second", "Third"]
    assert shaders[1].property("tint").default == (0.1, 0.2, 0.3, 0.4)


def test_expressions_evaluate_like_glsl() -> None:
    shader = only_shader((CORPUS / "expressions.shlb").read_text())
    values = {p.name: p.default for p in shader.properties}
    assert values["halved"] == (0.5,)
    assert values["precedence"] == (5.0,)
    assert values["parens"] == (9.0,)
    assert values["negative"] == (-2.5,)
    assert values["truncating"] == (3,)
    assert values["modulo"] == (-1,)
    assert values["literals"] == pytest.approx((0.5 + 5.0 + 1e-3 + 25.0 + 1.5,))
    assert values["scaled"] == (2.0, 4.0, 6.0)
    assert values["filled"] == (0.25,) * 4
    assert values["shade"] == (0.5, 0.25, 0.125, 1.0)
    assert values["full"] == pytest.approx((0.9,))
    assert values["rotation"] == (0.0, 1.0, -1.0, 0.0)
    assert values["scaleMatrix"] == (2.0, 0, 0, 0, 2.0, 0, 0, 0, 2.0)
    assert values["enabled"] == (1,)
    assert values["count8"] == (8,)
    assert values["cells"] == (3, -4)
    assert values["weights"] == (1.0, 2.0, 3.0, 4.0)
    assert values["points"] == (1.0, 2.0, 3.0, 4.0)
    full = shader.property("full")
    assert full.range.min.symbolic and full.range.min.as_json() == "partial"
    assert full.range.max.as_json() == 1.0


def test_omitted_defaults_and_ranges() -> None:
    shader = only_shader(
        "Shader D { Property { float f\n int i\n vec3 v\n color c\n mat3 m\n bool b\n"
        " uint u[2]\n mat2 r } " + MAIN + " }"
    )
    values = {p.name: (p.default, p.range) for p in shader.properties}
    assert values["f"] == ((0.0,), None)
    assert values["i"] == ((0,), None)
    assert values["v"] == ((0.0, 0.0, 0.0), None)
    assert values["c"][0] == (1.0, 1.0, 1.0, 1.0)
    color_range = values["c"][1]
    assert (color_range.min.value, color_range.max.value) == (0.0, 1.0)
    assert values["m"][0] == (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    assert values["b"][0] == (0,)
    assert values["u"][0] == (0, 0)
    assert values["r"][0] == (1.0, 0.0, 0.0, 1.0)


def test_void_parameter_list_means_no_parameters() -> None:
    shader = only_shader("Shader V { Method { float f(void) { return 0.5; }\n"
                         "color MainShader(void) { return vec4(f()); } } }")
    assert [len(f.parameters) for f in shader.functions] == [0, 0]
    _, diagnostics = parse_text("Shader V { Method { float f(void, int x) { return 0.5; } "
                                + MAIN[9:-2] + " } }")
    assert [d.message for d in diagnostics] == ["a parameter needs a type and a name"]


def test_single_bound_range_is_zero_to_max() -> None:
    shader = only_shader("Shader R { Property { float f {2} (4) } " + MAIN + " }")
    prop_range = shader.property("f").range
    assert (prop_range.min.value, prop_range.max.value) == (0.0, 4.0)


# (source, line, column, part of the message); line 1 is the `Shader` line.
INVALID = [
    ("Shader A {\n  Property {\n    vec5 v\n  }\n  " + MAIN + "\n}", 3, 5, "unknown type 'vec5'"),
    ("Shader A {\n  Property {\n    float x\n    float x\n  }\n  " + MAIN + "\n}",
     4, 11, "duplicate property 'x' (first declared at 3:11)"),
    ("Shader A {\n  Property {\n    float discard\n  }\n  " + MAIN + "\n}",
     3, 11, "GLSL keyword"),
    ("Shader A {\n  Property {\n    float gl_Thing\n  }\n  " + MAIN + "\n}", 3, 11, "gl_"),
    ("Shader A {\n  Property {\n    float a__b\n  }\n  " + MAIN + "\n}", 3, 11, "'__'"),
    ("Shader A {\n  Property {\n    float gPosition\n  }\n  " + MAIN + "\n}",
     3, 11, "declared by the shader template"),
    ("Shader A {\n  Property {\n    color c {rgb(0.1, 0.2)}\n  }\n  " + MAIN + "\n}",
     3, 14, "rgb() takes 3 components, got 2"),
    ("Shader A {\n  Property {\n    vec3 v {1, 2}\n  }\n  " + MAIN + "\n}",
     3, 12, "vec3 takes 3 values, or 1 to fill all; got 2 values"),
    ("Shader A {\n  Property {\n    int i {0.5}\n  }\n  " + MAIN + "\n}",
     3, 11, "int takes whole numbers, got 0.5"),
    ("Shader A {\n  Property {\n    bool b {2}\n  }\n  " + MAIN + "\n}", 3, 12, "bool"),
    ("Shader A {\n  Property {\n    uint u {-1}\n  }\n  " + MAIN + "\n}",
     3, 12, "cannot be negative"),
    ("Shader A {\n  Property {\n    float f {0.5} (1, 0)\n  }\n  " + MAIN + "\n}",
     3, 19, "min 1 > max 0"),
    ("Shader A {\n  Property {\n    float f {2} (0, 1)\n  }\n  " + MAIN + "\n}",
     3, 13, "outside its range 0..1"),
    ("Shader A {\n  Property {\n    color c {rgb(2, 0, 0)}\n  }\n  " + MAIN + "\n}",
     3, 13, "outside its range 0..1"),
    ("Shader A {\n  Property {\n    float a {b}\n    float b {a}\n  }\n  " + MAIN + "\n}",
     3, 11, "depend on each other"),
    ("Shader A {\n  Property {\n    float a (0, b)\n    float b (0, a)\n  }\n  " + MAIN + "\n}",
     3, 11, "depend on each other"),
    ("Shader A {\n  Property {\n    float a {missing}\n  }\n  " + MAIN + "\n}",
     3, 14, "unknown property 'missing'"),
    ("Shader A {\n  Property {\n    float a {1 / 0}\n  }\n  " + MAIN + "\n}",
     3, 14, "division by zero"),
    ("Shader A {\n  Property {\n    float a {5 % 2.0}\n  }\n  " + MAIN + "\n}",
     3, 14, "integer operands"),
    ("Shader A {\n  Property {\n    float a {foo(1)}\n  }\n  " + MAIN + "\n}",
     3, 14, "unknown function 'foo'"),
    ("Shader A {\n  Property {\n    float w[0]\n  }\n  " + MAIN + "\n}",
     3, 12, "at least one element"),
    ("Shader A {\n  Property {\n    bool b (0, 1)\n  }\n  " + MAIN + "\n}", 3, 12, "no range"),
    ("Shader A {\n  Property {\n    float f (vec(1, 2), 3)\n  }\n  " + MAIN + "\n}",
     3, 14, "single number"),
    ("Shader A {\n  Method {\n    float f() { return 1.0; }\n  }\n}",
     1, 8, "no 'color MainShader()'"),
    ("Shader A {\n  Method {\n    vec4 MainShader() { return vec4(1.0); }\n  }\n}",
     3, 5, "MainShader must return color"),
    ("Shader A {\n  Method {\n    color MainShader(float x) { return vec4(x); }\n  }\n}",
     3, 22, "takes no parameters"),
    ("Shader A {\n  Method {\n    float f() { return 1.0; }\n    float f() { return 2.0; }\n"
     "    color MainShader() { return vec4(1.0); }\n  }\n}", 4, 11, "duplicate function 'f'"),
    ("Shader A {\n  Method {\n    float lightVector() { return 1.0; }\n  }\n  " + MAIN + "\n}",
     3, 11, "declared by the shader template"),
    ("Shader A {\n  Method {\n    sampler2D f() { return 1.0; }\n  }\n  " + MAIN + "\n}",
     3, 5, "unknown return type 'sampler2D'"),
    ("Shader A {\n  Method {\n    float f(vec5 v) { return 1.0; }\n  }\n  " + MAIN + "\n}",
     3, 13, "unknown parameter type 'vec5'"),
    # syntax errors
    ("Shader A {\n  Property {\n    float x {1 +}\n  }\n  " + MAIN + "\n}",
     3, 17, "expected"),
    ("Shader A {\n  Property {\n    float x @\n  }\n  " + MAIN + "\n}",
     3, 13, "unexpected character '@'"),
    ("Shader A {\n  Property {\n    float w[2][3]\n  }\n  " + MAIN + "\n}", 3, 15, "expected"),
    ("Shader A {\n  " + MAIN + "\n", 2, 53, "the '{' at 1:10 is never closed"),
    ("Shader A {\n  Method {\n    color MainShader() { return vec4(1.0);\n  }\n}",
     5, 1, "the '{' at 1:10 is never closed"),
    ("Shader A {\n  /* unterminated\n  " + MAIN + "\n}", 2, 3, "unterminated comment"),
    ("Shader A {\n}", 2, 1, "expected 'Method' or 'Property'"),
]


@pytest.mark.parametrize(("text", "line", "col", "message"), INVALID)
def test_invalid_case_reported_at_its_line(text: str, line: int, col: int, message: str) -> None:
    shaders, diagnostics = parse_text(text)
    assert not shaders
    found = [(d.line, d.col, d.message) for d in diagnostics]
    assert any((d.line, d.col) == (line, col) and message in d.message for d in diagnostics), (
        found
    )


def test_every_error_of_a_file_is_reported() -> None:
    text = (
        "Shader A {\n  Property {\n    vec5 a\n    float b {1 +}\n    int c {0.5}\n  }\n"
        "  " + MAIN + "\n}\n"
        "Shader B {\n  Property {\n    float d @\n  }\n  " + MAIN + "\n}\n"
    )
    _, diagnostics = parse_text(text)
    lines = sorted(d.line for d in diagnostics)
    assert lines == [4, 11]  # syntax errors first; the semantic ones need a clean parse
    fixed = text.replace("{1 +}", "{1}").replace("float d @", "float d")
    _, diagnostics = parse_text(fixed)
    assert sorted(d.line for d in diagnostics) == [3, 5]


def test_a_misspelt_shader_keyword_gives_one_message() -> None:
    text = (CORPUS / "annex_b.shlb").read_text().replace("Shader OrenNayar", "hader OrenNayar")
    text += "\nShader After { " + MAIN + " x }\n"
    _, diagnostics = parse_text(text)
    assert [(d.line, d.col) for d in diagnostics] == [(1, 1), (43, 68)]
    assert diagnostics[0].message == "expected 'Shader', found 'hader'"


def test_diagnostic_format_has_source_line_and_caret() -> None:
    _, diagnostics = parse_text("Shader A {\n  Property {\n    vec5 v\n  }\n  " + MAIN + "\n}",
                                "shaders/a.shlb")
    assert diagnostics[0].format().splitlines() == [
        "shaders/a.shlb:3:5: error: unknown type 'vec5'; property types are float, int, "
        "uint, bool, vec2, vec3, vec4, ivec2, ivec3, ivec4, uvec2, uvec3, uvec4, color, "
        "mat2, mat3, mat4, sampler2D",
        "        vec5 v",
        "        ^",
    ]


def test_duplicate_shader_names_across_the_library(tmp_path: Path) -> None:
    (tmp_path / "a.shlb").write_text("Shader Same { " + MAIN + " }\n")
    (tmp_path / "b.shlb").write_text("\n\nShader Same { " + MAIN + " }\n")
    library = load_library([tmp_path])
    (diagnostic,) = library.diagnostics
    assert (Path(diagnostic.path).name, diagnostic.line, diagnostic.col) == ("b.shlb", 3, 1)
    assert "duplicate shader name 'Same'" in diagnostic.message


def test_duplicate_shader_name_after_an_invalid_shader_in_one_file() -> None:
    text = "Shader Same {\n  Property { vec5 v }\n  " + MAIN + "\n}\nShader Same { " + MAIN + " }\n"
    _, diagnostics = parse_text(text)
    assert [(d.line, d.col) for d in diagnostics] == [(2, 14), (5, 1)]
    assert "duplicate shader name 'Same' (first defined at case.shlb:1:1)" in diagnostics[1].message


def test_utf8_byte_order_mark_is_not_text(tmp_path: Path) -> None:
    path = tmp_path / "bom.shlb"
    path.write_bytes(b"\xef\xbb\xbfShader Bom { " + MAIN.encode() + b" }\n")
    library = load_library([path])
    assert not library.diagnostics and list(library.shaders) == ["Bom"]


def test_file_that_is_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "latin1.shlb"
    path.write_bytes(b"Shader A {\n  // caf\xe9\n  " + MAIN.encode() + b"\n}\n")
    (diagnostic,) = load_library([path]).diagnostics
    assert (diagnostic.line, diagnostic.col) == (2, 9)
    assert "not UTF-8" in diagnostic.message


@pytest.mark.parametrize(("properties", "message"), [
    ("int i {" + "9" * 5000 + "}", "integer literal of 5000 digits"),
    ("float w[" + "9" * 5000 + "]", "integer literal of 5000 digits"),
    ("float f {vec(" + " * ".join(["9" * 99] * 4) + ")}", "a number too large for a float"),
    ("float f {" + " * ".join(["9" * 99] * 4) + " * 1.5}", "a number too large for a float"),
])
def test_huge_literals_are_errors_not_exceptions(properties: str, message: str) -> None:
    shaders, diagnostics = parse_text(f"Shader A {{\n  Property {{ {properties} }}\n  {MAIN}\n}}")
    assert not shaders
    assert [d.line for d in diagnostics] == [2] and message in diagnostics[0].message


def test_integer_expressions_are_exact_and_truncate_like_glsl() -> None:
    shader = only_shader(f"Shader A {{ Property {{ int a {{7 / -2}} int b {{-7 % 2}}\n"
                         f"int c {{{2**62 + 1} / {2**31} - {2**31 - 1}}} }} {MAIN} }}")
    assert [p.default for p in shader.properties] == [(-3,), (-1,), (1,)]


def test_unsigned_array_sizes_are_sizes() -> None:
    shader = only_shader("Shader A { Property { float w[4u] } Method {\n"
                         "float f(float a[2u]) { return a[0]; }\n" + MAIN[9:] + " }")
    assert shader.property("w").type.array_length == 4
    assert shader.functions[0].parameters[0].array_length == 2


def test_model_objects_are_immutable_cache_keys() -> None:
    text = (CORPUS / "expressions.shlb").read_text()
    first, second = only_shader(text), only_shader(text)
    assert first == second and hash(first) == hash(second)
    assert {first: "pipeline"}[second] == "pipeline"
    prop, function = first.properties[0], first.functions[0]
    assert isinstance(first.properties, tuple) and isinstance(first.functions, tuple)
    for obj, field in ((first, "name"), (first, "properties"), (prop, "default"),
                       (prop, "range"), (function, "end")):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(obj, field, None)
    assert hash(prop) == hash(second.properties[0]) and hash(function)
    with pytest.raises(TypeError):
        first.dependencies["full"] = ()  # type: ignore[index]
    assert list(first.dependencies) == [name for name, _ in first.dependency_graph]
    assert first.dependencies["full"] == ("partial",)
