"""Material values: validated writes land on the layout's bytes; switching shaders keeps
what matches."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shader_with

from wgshlb.material import Material, MaterialValueError


def floats_at(material: Material, offset: int, count: int) -> list[float]:
    return np.frombuffer(material.tobytes(), "<f4", count, offset).tolist()


def test_defaults_and_writes_land_on_std140_offsets() -> None:
    material = Material(shader_with("float a {0.5}\n vec3 b {vec(1, 2, 3)}\n float w[2] {4, 5}\n"
                               "mat3 m\n bool on {true}"))
    assert floats_at(material, 0, 1) == [0.5]
    assert floats_at(material, 16, 3) == [1.0, 2.0, 3.0]
    assert floats_at(material, 32, 5) == [4.0, 0.0, 0.0, 0.0, 5.0]  # stride 16
    material["w"] = [6, 7]
    material["m"] = np.diag([2.0, 3.0, 4.0])
    assert floats_at(material, 32, 1) == [6.0] and floats_at(material, 48, 1) == [7.0]
    assert floats_at(material, 64, 12) == [2, 0, 0, 0, 0, 3, 0, 0, 0, 0, 4, 0]
    assert np.frombuffer(material.tobytes(), "<u4", 1, 112).tolist() == [1]
    assert material["b"].tolist() == [1.0, 2.0, 3.0]


@pytest.mark.parametrize(("name", "value", "message"), [
    ("a", [1, 2], "takes 1 value; got 2 values"),
    ("a", 2.0, "within 0..1"),
    ("a", float("nan"), "finite"),
    ("i", 0.5, "whole numbers"),
    ("u", -1, "cannot be negative"),
    ("on", 2, "bool"),
    ("full", 0.1, "within 0.4..1"),  # bounded below by `partial`
])
def test_bad_values_are_refused_and_leave_the_value(name: str, value: object,
                                                    message: str) -> None:
    material = Material(shader_with("float a {0.5} (0, 1)\n int i\n uint u\n bool on\n"
                               "float partial {0.4} (0, 1)\n float full {0.9} (partial, 1)"))
    before = material.tobytes()
    with pytest.raises(MaterialValueError, match=message):
        material[name] = value
    assert material.tobytes() == before


def test_symbolic_bound_follows_the_other_property() -> None:
    material = Material(shader_with("float partial {0.4} (0, 1)\n float full {0.9} (partial, 1)"))
    material["partial"] = 0.1
    material["full"] = 0.2  # allowed now that partial is lower
    assert material["full"].item() == pytest.approx(0.2)


def test_version_counts_changes() -> None:
    material = Material(shader_with("float a"))
    start = material.version
    material["a"] = 1.0
    assert material.version == start + 1


def test_switching_shader_keeps_same_name_and_type() -> None:
    material = Material(shader_with("float roughness {0.3} (0, 1)\n color tint\n float gone"))
    material["roughness"] = 0.7
    material["tint"] = [0.1, 0.2, 0.3, 1.0]
    new = shader_with("float roughness {0.5} (0, 1)\n vec4 tint {0.5}\n float extra {2}", "T")
    material.set_shader(new)
    assert material["roughness"].item() == pytest.approx(0.7)
    assert material["tint"].tolist() == [0.5] * 4  # vec4 is not color: reset
    assert material["extra"].item() == 2.0
    with pytest.raises(KeyError, match="no property 'gone'"):
        material["gone"]
    narrower = shader_with("float roughness {0.1} (0, 0.5)", "U")
    material.set_shader(narrower)
    assert material["roughness"].item() == pytest.approx(0.1)  # 0.7 is outside 0..0.5
