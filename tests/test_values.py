"""One rule for every value: a `.shlb` default, a scene file value and the Material API
accept and refuse the same values and store the same components; ranges bounded by
another property hold after every change, in any order of writes."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from conftest import MAIN, shader_with
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wgshlb.diagnostics import DiagnosticError, SourceFile
from wgshlb.language.library import load_library, parse_source
from wgshlb.language.types import TYPES, PropertyType
from wgshlb.language.values import FLOAT32_MAX, ValueRuleError, coerce
from wgshlb.material import Material, MaterialValueError, MaterialValuesError
from wgshlb.scene.build import build_scene
from wgshlb.scene.scene_file import parse_scene

ROOT = Path(__file__).resolve().parent.parent


# --- the rule, type by type (an independent table, not the implementation's) ---

RULE_CASES = [
    # (type, value, stored components or the part of the refusal's message)
    ("float", 0.5, (0.5,)),
    ("float", 3, (3.0,)),
    ("float", 3.4e38, (3.4e38,)),
    ("float", 1e39, "float32"),
    ("float", -1e39, "float32"),
    ("float", 10**400, "float32"),
    ("float", math.inf, "not finite"),
    ("float", math.nan, "not finite"),
    ("float", True, "not true"),
    ("float", "40", "expected a number"),
    ("float", [1.0, 2.0], "takes 1 value"),
    ("int", 2**31 - 1, (2**31 - 1,)),
    ("int", -(2**31), (-(2**31),)),
    ("int", 2**31, "32 bits"),
    ("int", 3_000_000_000, "32 bits"),
    ("int", 3.0, (3,)),
    ("int", 3.5, "whole numbers"),
    ("int", False, "not false"),
    ("uint", 2**32 - 1, (2**32 - 1,)),
    ("uint", 2**32 + 5, "32 bits"),
    ("uint", -1, "cannot be negative"),
    ("bool", True, (1,)),
    ("bool", 0, (0,)),
    ("bool", 2, "bool takes"),
    ("bool", "true", "bool takes"),
    ("vec3", [1, 2, 3], (1.0, 2.0, 3.0)),
    ("vec3", 2, (2.0, 2.0, 2.0)),
    ("vec3", [1e300, 0, 0], "float32"),
    ("vec3", [1, 2], "takes 3 values"),
    ("vec3", [[1, 2, 3]], "takes 3 values"),
    ("ivec2", [1, 2.0], (1, 2)),
    ("uvec2", [1, -2], "cannot be negative"),
    ("color", [0.1, 0.2, 0.3], (0.1, 0.2, 0.3, 1.0)),
    ("color", [0.1, 0.2, 0.3, 0.4], (0.1, 0.2, 0.3, 0.4)),
    ("color", [0.1, 0.2], "or 3 with alpha 1"),
    ("mat2", [[1, 2], [3, 4]], (1.0, 2.0, 3.0, 4.0)),  # columns
    ("mat2", [1, 2, 3, 4], (1.0, 2.0, 3.0, 4.0)),  # flat, column-major
    ("mat2", 5, (5.0, 0.0, 0.0, 5.0)),  # the diagonal
    ("mat2", [[1, 2, 3], [4, 5, 6]], "shape"),
    ("mat2", [[1, 2], [3]], "different lengths"),
    ("float[2]", [1, 2], (1.0, 2.0)),
    ("float[2]", 1, "takes 2 values"),
    ("color[2]", [[1, 0, 0], [0, 1, 0]], (1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0)),
    ("vec2[2]", [[1, 2], [3, 4]], (1.0, 2.0, 3.0, 4.0)),
    ("vec2[2]", [[[1, 2], [3, 4]]], "shape"),
    ("float", [[[[1.0]]]], "levels of lists"),
    ("float", {"x": 1}, "expected a number"),
]


def property_type(text: str) -> PropertyType:
    name, _, length = text.partition("[")
    return PropertyType(TYPES[name], int(length.rstrip("]") or 0))


@pytest.mark.parametrize(("type_text", "value", "expected"), RULE_CASES,
                         ids=lambda v: repr(v)[:30])
def test_rule_table(type_text: str, value: object, expected: tuple | str) -> None:
    prop_type = property_type(type_text)
    if isinstance(expected, str):
        with pytest.raises(ValueRuleError, match=expected):
            coerce(prop_type, value)
    else:
        stored = coerce(prop_type, value)
        assert stored == expected
        kinds = float if prop_type.element.scalar == "float" else int
        assert all(type(c) is kinds for c in stored)


def test_numpy_inputs_follow_the_same_rule() -> None:
    assert coerce(property_type("vec3"), np.array([1, 2, 3], np.int64)) == (1.0, 2.0, 3.0)
    assert coerce(property_type("bool"), np.bool_(True)) == (1,)
    assert coerce(property_type("mat2"), np.eye(2)) == (1.0, 0.0, 0.0, 1.0)
    with pytest.raises(ValueRuleError, match="32 bits"):
        coerce(property_type("uint"), np.uint64(2**32 + 5))
    with pytest.raises(ValueRuleError, match="expected numbers"):
        coerce(property_type("vec2"), np.array(["1", "2"]))
    with pytest.raises(ValueRuleError, match="float32"):
        coerce(property_type("float"), np.float64(1e39))


# --- the four entry points agree ---

TYPE_TEXTS = ["float", "int", "uint", "bool", "vec2", "ivec3", "uvec2", "color", "mat2",
              "mat3", "float[2]", "color[2]", "bool[2]"]
EDGE_NUMBERS = [0, 1, -1, 2, 2**31 - 1, 2**31, -(2**31), -(2**31) - 1, 2**32 - 1, 2**32,
                2**32 + 5, 3_000_000_000, 2**63 - 1, 0.5, 2.0, -3.0, 1e-50, 3.4e38, 3.5e38,
                1e39, -1e300, math.inf, -math.inf, math.nan]
scalars = st.one_of(st.sampled_from(EDGE_NUMBERS), st.booleans(), st.sampled_from(["40", ""]),
                    st.integers(-(2**40), 2**40), st.floats(allow_nan=True))


@st.composite
def typed_values(draw: st.DrawFn) -> tuple[str, object]:
    type_text = draw(st.sampled_from(TYPE_TEXTS))
    shape = property_type(type_text).shape
    form = draw(st.sampled_from(["natural", "flat", "scalar", "short", "color3"]))
    if form == "scalar":
        return type_text, draw(scalars)
    size = math.prod(shape) + (-1 if form == "short" else 0)
    if form == "color3" and shape and shape[-1] == 4:
        shape = (*shape[:-1], 3)
        size = math.prod(shape)
    flat = [draw(scalars) for _ in range(max(size, 0))]
    if form != "natural" or len(shape) < 2:
        return type_text, flat
    nested = np.array(flat, dtype=object).reshape(shape).tolist()
    return type_text, nested


def shlb_literal(value: object) -> str | None:
    """The value as `.shlb` default text, or None where the language has no literal."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return None
        if math.isinf(value):
            return "1e999" if value > 0 else "-1e999"
        return repr(value)
    return None


def declaration(prop_type: PropertyType) -> str:
    """`TYPE p` or `TYPE p[N]`: the property under test, default omitted."""
    length = prop_type.array_length
    return f"{prop_type.element.name} p" + (f"[{length}]" if length else "")


def api_verdict(prop_type: PropertyType, value: object) -> tuple | str:
    material = Material(shader_with(declaration(prop_type)))
    before = material.tobytes()
    try:
        material["p"] = value
    except MaterialValueError as error:
        assert error.name == "p"
        assert material.tobytes() == before  # a refused value changes nothing
        return "refused"
    return tuple(material["p"].reshape(-1).tolist())


@settings(max_examples=400, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(typed=typed_values())
def test_shlb_scene_and_api_agree(typed: tuple[str, object], tmp_path: Path) -> None:
    type_text, value = typed
    prop_type = property_type(type_text)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy warning may escape any of them
        try:
            expected: tuple | str = coerce(prop_type, value)
        except ValueRuleError:
            expected = "refused"
        stored = api_verdict(prop_type, value)
        if prop_type.element.name == "color" and expected != "refused" and not all(
                0 <= c <= 1 for c in expected):
            expected = "refused"  # a color's implicit range is 0..1
        if expected != "refused":  # the bytes hold the components (float32-rounded)
            kind = np.float32 if prop_type.element.scalar == "float" else np.int64
            expected = tuple(np.asarray(expected, kind).tolist())
        assert stored == expected

        # a scene file giving the same value (TOML has 64-bit integers only)
        shader_file = tmp_path / "v.shlb"
        shader_file.write_text(f"Shader V {{ Property {{ {declaration(prop_type)} }} {MAIN} }}\n")
        try:
            toml = tomli_w.dumps({"shaders": [str(shader_file)],
                                  "materials": {"m": {"shader": "V", "p": value}},
                                  "actors": [{"mesh": "sphere", "material": "m"}]})
        except (TypeError, OverflowError, ValueError):
            toml = None
        if toml is not None:
            file = parse_scene(SourceFile(str(tmp_path / "s.toml"), toml))
            assert not file.diagnostics
            try:
                built = build_scene(file)
                scene_stored: tuple | str = tuple(
                    built.materials["m"]["p"].reshape(-1).tolist())
            except DiagnosticError as error:
                assert all("materials.m.p" in d.message for d in error.diagnostics)
                scene_stored = "refused"
            assert scene_stored == expected

        # the same value as a .shlb default, where the language can write it
        leaves = np.array(value, dtype=object).reshape(-1).tolist() \
            if isinstance(value, list) else [value]
        texts = [shlb_literal(v) for v in leaves]
        if leaves and None not in texts:
            source = SourceFile("d.shlb", f"Shader D {{ Property {{ {declaration(prop_type)} "
                                          f"{{{', '.join(texts)}}} }} {MAIN} }}")
            shaders, diagnostics = parse_source(source)
            if expected == "refused":
                assert diagnostics and not shaders
            else:
                assert not diagnostics, [d.format() for d in diagnostics]
                default = Material(shaders[0])["p"].reshape(-1).tolist()
                assert tuple(default) == expected


# --- the cases, each at its entry point ---

def test_float32_overflow_in_defaults_is_an_error_at_its_line() -> None:
    text = (f"Shader S {{\n  Property {{\n    float h {{1e39}}\n    vec3 v {{1e300}}\n  }}\n"
            f"  {MAIN}\n}}")
    shaders, diagnostics = parse_source(SourceFile("big.shlb", text))
    assert not shaders
    assert [(d.line, d.col) for d in diagnostics] == [(3, 13), (4, 12)]
    assert all("float32" in d.message for d in diagnostics)
    text = text.replace("{1e39}", f"{{{FLOAT32_MAX!r}}}").replace("{1e300}", "{-3e38}")
    (shader,), diagnostics = parse_source(SourceFile("edge.shlb", text))
    assert np.isfinite(Material(shader).buffer["h"])


def test_api_refuses_integers_beyond_32_bits() -> None:
    material = Material(shader_with("uint u\n int i"))
    for name, value in (("u", 2**32 + 5), ("i", 3_000_000_000), ("i", -(2**31) - 1)):
        with pytest.raises(MaterialValueError, match="32 bits") as caught:
            material[name] = value
        assert caught.value.name == name
    material["u"] = 2**32 - 1
    assert np.frombuffer(material.tobytes(), "<u4", 1, 0)[0] == 2**32 - 1


SCENE = """shaders = ["{shaders}"]
[materials.m]
shader = "{shader}"
{values}
[[actors]]
mesh = "sphere"
material = "m"
"""


def scene_result(tmp_path: Path, values: str, shader: str = "Toon",
                 shaders: Path = ROOT / "assets/shaders"):
    path = tmp_path / "scene.toml"
    path.write_text(SCENE.format(shaders=shaders, shader=shader, values=values))
    try:
        return build_scene(parse_scene(SourceFile(str(path), path.read_text()))), path
    except DiagnosticError as error:
        return error.diagnostics, path


def test_scene_int_beyond_32_bits_exits_1_at_its_line(tmp_path: Path) -> None:
    shaders = tmp_path / "shaders"
    shaders.mkdir()
    (shaders / "n.shlb").write_text(f"Shader N {{ Property {{ int n {{1}} }} {MAIN} }}\n")
    path = tmp_path / "scene.toml"
    path.write_text(SCENE.format(shaders=shaders, shader="N", values="n = 3000000000"))
    result = subprocess.run([sys.executable, "-m", "wgshlb.cli", "render", str(path), "-o",
                             str(tmp_path / "x.png")], capture_output=True, text=True,
                            timeout=300, cwd=ROOT)
    assert result.returncode == 1
    assert result.stderr.startswith(f"{path}:4:1: error: materials.m.n: 3000000000 does "
                                    "not fit in 32 bits"), result.stderr
    assert "Warning" not in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "x.png").exists()


def test_scene_color_of_three_gets_alpha_and_strings_and_bools_are_refused(
        tmp_path: Path) -> None:
    built, _ = scene_result(tmp_path, "Base = [0.1, 0.2, 0.3]")
    assert built.materials["m"]["Base"].tolist() == pytest.approx([0.1, 0.2, 0.3, 1.0])
    material = Material(built.materials["m"].shader)
    material["Base"] = (0.5, 0.5, 0.5)
    assert material["Base"].tolist() == [0.5, 0.5, 0.5, 1.0]
    for values, message in (('fullIntensity = "0.9"', "expected a number, got '0.9'"),
                            ("fullIntensity = true", "float takes numbers, not true"),
                            ('Base = ["a", 0, 0]', "expected a number, got 'a'")):
        diagnostics, path = scene_result(tmp_path, values)
        assert [(d.line, d.message.split(": ", 1)[1]) for d in diagnostics] == [(4, message)]


# --- ranges bounded by another property: the whole file, any key order ---

@pytest.mark.parametrize(("values", "line", "message"), [
    # full alone moves the bound below partial's default 0.5: blamed on the key written
    ("fullIntensity = 0.2", 4, "materials.m.fullIntensity: puts 'partialIntensity' (0.5) "
                               "outside its range 0..0.2"),
    ("partialIntensity = 0.5\nfullIntensity = 0.2", 4,
     "materials.m.partialIntensity: must be within 0..0.2, got 0.5"),
    ("fullIntensity = 0.2\npartialIntensity = 0.5", 5,
     "materials.m.partialIntensity: must be within 0..0.2, got 0.5"),
    ("fullThreshold = -0.5", 4, "materials.m.fullThreshold: puts 'partialThreshold' (0.3)"),
])
def test_scene_ranges_are_checked_as_a_whole(tmp_path: Path, values: str, line: int,
                                             message: str) -> None:
    diagnostics, path = scene_result(tmp_path, values)
    assert [(d.path, d.line) for d in diagnostics] == [(str(path), line)]
    assert diagnostics[0].message.startswith(message), diagnostics[0].message


@pytest.mark.parametrize("values", ["fullIntensity = 0.2\npartialIntensity = 0.1",
                                    "partialIntensity = 0.1\nfullIntensity = 0.2"])
def test_scene_values_that_fit_together_load_in_any_order(tmp_path: Path, values: str) -> None:
    built, _ = scene_result(tmp_path, values)
    material = built.materials["m"]
    assert material["fullIntensity"].item() == pytest.approx(0.2)
    assert material["partialIntensity"].item() == pytest.approx(0.1)


CHAIN = ("float top {1.0} (0, 1)\n float mid {0.5} (0, top)\n float low {0.25} (0, mid)\n"
         "int steps {4} (1, total)\n int total {8} (1, 10)\n float band {0.5} (low, top)")


def test_moving_a_bound_clamps_its_dependents_and_says_which() -> None:
    material = Material(shader_with(CHAIN))
    clamped = material.set("top", 0.2)
    # mid (0, top) follows top, low (0, mid) follows mid, band (low, top) both
    assert {k: v.tolist() for k, v in clamped.items()} == pytest.approx(
        {"mid": 0.2, "low": 0.2, "band": 0.2})
    clamped = material.set("total", 3)
    assert {k: v.tolist() for k, v in clamped.items()} == {"steps": 3}
    material["mid"] = 0.1  # low (0.25) follows mid down
    assert material["low"].item() == pytest.approx(0.1)


def test_a_write_leaving_an_empty_range_is_refused_and_changes_nothing() -> None:
    material = Material(shader_with("float a {0.2} (0, 1)\n float b {0.5} (a, c)\n"
                                   "float c {0.8} (0, 1)"))
    before, version = material.tobytes(), material.version
    for name, value in (("c", 0.1), ("a", 0.9)):
        with pytest.raises(MaterialValueError, match="leave 'b' an empty range") as caught:
            material[name] = value
        assert caught.value.name == name
        assert (material.tobytes(), material.version) == (before, version)
    clamped = material.set("c", 0.3)  # b (0.5) follows its bound down
    assert {k: v.item() for k, v in clamped.items()} == {"b": pytest.approx(0.3)}


def invariant_holds(material: Material) -> bool:
    for prop in material.shader.properties:
        prop_range = material.current_range(prop.name)
        if prop_range is not None:
            value = material[prop.name]
            if (value < prop_range[0]).any() or (value > prop_range[1]).any():
                return False
    return True


writes = st.lists(st.tuples(st.sampled_from(["top", "mid", "low", "steps", "total", "band"]),
                            st.one_of(st.floats(-1, 12), st.integers(-2, 12))),
                  max_size=30)


@settings(max_examples=300, deadline=None)
@given(sequence=writes)
def test_every_value_stays_in_range_after_any_sequence_of_writes(sequence) -> None:
    material = Material(shader_with(CHAIN))
    for name, value in sequence:
        before = material.tobytes()
        try:
            material[name] = value
        except MaterialValueError:
            assert material.tobytes() == before
        assert invariant_holds(material)


def test_update_is_all_or_nothing_and_names_every_problem() -> None:
    material = Material(shader_with(CHAIN))
    before = material.tobytes()
    with pytest.raises(MaterialValuesError) as caught:
        material.update({"top": 0.1, "mid": 0.5, "nothing": 1, "total": 2**40})
    # mid is outside 0..top; band (low, top) is left empty by top; total is no int32
    assert set(caught.value.errors) == {"mid", "top", "nothing", "total"}
    assert material.tobytes() == before
    material.update({"low": 0.05, "mid": 0.1, "top": 0.15, "band": 0.1})
    assert material["mid"].item() == pytest.approx(0.1) and invariant_holds(material)


def test_set_shader_keeps_the_invariant_and_says_what_it_dropped() -> None:
    material = Material(shader_with("float full {1} (0, 1)\n float partial {0.5} (0, 1)"))
    material["full"] = 0.2
    material["partial"] = 0.9  # no dependency in this shader
    toon_like = shader_with("float full {1} (0, 1)\n float partial {0.5} (0, full)\n"
                           "float third {0.8} (0, full)", "T")
    dropped = material.set_shader(toon_like)
    assert dropped == ["partial"]  # 0.9 is outside 0..0.2; its default 0.5 is clamped too
    assert material["full"].item() == pytest.approx(0.2)
    assert material["partial"].item() == pytest.approx(0.2)
    assert material["third"].item() == pytest.approx(0.2)  # a default clamped into range
    assert invariant_holds(material)


def test_the_readme_example_toon_clamps_partial_intensity() -> None:
    toon = load_library([ROOT / "assets/shaders"]).shaders["Toon"]
    clamped = Material(toon).set("fullIntensity", 0.2)
    assert {k: v.item() for k, v in clamped.items()} == {
        "partialIntensity": pytest.approx(0.2)}


def test_the_dependency_graph_is_kept_on_the_shader() -> None:
    library = load_library([ROOT / "assets/shaders"])
    toon = library.shaders["Toon"]
    assert toon.dependencies["partialIntensity"] == ("fullIntensity",)
    assert toon.bound_names("partialThreshold") == ("fullThreshold",)
    order = list(toon.dependencies)
    assert order.index("fullIntensity") < order.index("partialIntensity")
