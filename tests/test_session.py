"""The Session: reloads that keep and park values, a broken file that keeps the last good
version drawing, undo and redo back to every earlier state, and save -> load."""

from __future__ import annotations

import contextlib
import copy
import tempfile
import tomllib
from dataclasses import asdict, astuple
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from conftest import ROOT, require_adapter
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from wgshlb.diagnostics import SourceFile
from wgshlb.language.library import Library
from wgshlb.language.types import PropertyType
from wgshlb.material import Material, MaterialValueError, MaterialValuesError
from wgshlb.render.frame_data import lights_record, lights_sent
from wgshlb.render.renderer import Renderer
from wgshlb.scene.build import build_scene
from wgshlb.scene.meshes import builtin_mesh
from wgshlb.scene.model import MAX_LIGHTS, Camera, Light, Scene
from wgshlb.scene.scene_file import load_scene, parse_scene
from wgshlb.session import Session, SessionError
from wgshlb.texture.texture import Texture

SHADERS = ROOT / "assets/shaders"
MAIN = "Method { color MainShader() { return material.c; } }"

KINDS = """Shader Kinds
{
    Property
    {
        int steps {3} (-5, 5)
        uint levels {2u}
        bool flag {true}
        vec3 offset {vec(0.5, -0.25, 1.0)} (-2, 2)
        mat2 warp {1}
        mat3 frame {1}
        color tints[2] {rgb(1, 0, 0), rgb(0, 1, 0)}
        float weights[3] {0.1, 0.2, 0.3} (0, 1)
        float low {0.2} (0, high)
        float high {0.6} (0, 1)
        float third {0.1} (0, high / 3)
    }
    Method { color MainShader() { return vec4(1.0); } }
}
"""

SCENE = """shaders = [{shaders}]
size = [32, 32]
background = [0.0, 0.0, 0.0, 1.0]
ambient = [0.0, 0.0, 0.0, 1.0]

[camera]
position = [0.0, 0.0, 5.0]

{materials}
{actors}"""


def write_scene(folder: Path, shaders: list[str], materials: str, actors: str) -> Path:
    path = folder / "scene.toml"
    path.write_text(SCENE.format(shaders=", ".join(f'"{s}"' for s in shaders),
                                 materials=materials, actors=actors))
    return path


def one_shader_scene(folder: Path, shader: str, values: str = "") -> Path:
    """A scene whose only shader file is `s.shlb`, with material `m` on shader S drawn
    by one box."""
    (folder / "s.shlb").write_text(shader)
    return write_scene(folder, ["s.shlb"], f'[materials.m]\nshader = "S"\n{values}\n',
                       '[[actors]]\nname = "box"\nmesh = "box"\nmaterial = "m"\n')


def shader_text(properties: str, main: str = MAIN, name: str = "S") -> str:
    return f"Shader {name}\n{{\n    Property\n    {{\n{properties}\n    }}\n    {main}\n}}\n"


def value_of(session: Session, material: str, name: str) -> np.ndarray:
    return session.materials[material][name]


def parked(material: Material) -> dict[tuple[str, str], list]:
    return {(n, t.shlb): v.tolist() for (n, t), v in material.parked.items()}


# --- reload: values kept by name and type, parked, restored ---


def test_reload_keeps_values_by_name_and_type_and_parks_the_others(tmp_path: Path) -> None:
    first = shader_text("        color c {rgb(1, 0, 0)}\n        float keep {0.1} (0, 1)\n"
                        "        float gone {2}\n        int n {3}")
    session = Session.open(one_shader_scene(tmp_path, first))
    material = session.materials["m"]
    old_shader = material.shader
    session.set_value("m", "keep", 0.7)
    session.set_value("m", "gone", 5.5)
    session.set_value("m", "n", 7)
    session.set_value("m", "c", [0.25, 0.5, 0.75, 1.0])
    kept_bytes = (value_of(session, "m", "keep").tobytes(), value_of(session, "m", "c").tobytes())

    # gone disappears, n turns into a float, a new property comes first.
    second = shader_text("        float extra {0.25}\n        float n {1.5}\n"
                         "        color c {rgb(0, 1, 0)}\n        float keep {0.1} (0, 1)")
    (tmp_path / "s.shlb").write_text(second)
    result = session.reload(tmp_path / "s.shlb")
    assert result.ok and result.updated == ["S"]
    assert session.materials["m"] is material  # the same object: the renderer keys by it
    assert material.shader is session.library.shaders["S"] is not old_shader
    switch = result.moved["m"]
    assert switch.kept == ("c", "keep")  # in the new declaration order
    assert set(switch.parked) == {("gone", "float"), ("n", "int")}
    assert (value_of(session, "m", "keep").tobytes(), value_of(session, "m", "c").tobytes()) \
        == kept_bytes
    assert value_of(session, "m", "extra").item() == 0.25
    assert value_of(session, "m", "n").item() == 1.5  # a float n: the new default
    assert parked(material) == {("gone", "float"): 5.5, ("n", "int"): 7}
    # The saved values follow: no key the shader lacks, the kept values as they are.
    assert session.scene.materials["m"].values == {"c": [0.25, 0.5, 0.75, 1.0], "keep": 0.7}

    # Both come back exactly when they return with their old types; n as a float parks.
    session.set_value("m", "n", 2.5)
    (tmp_path / "s.shlb").write_text(first)
    result = session.reload(tmp_path / "s.shlb")
    assert result.ok and set(result.moved["m"].restored) == {"gone", "n"}
    assert value_of(session, "m", "gone").item() == 5.5
    assert value_of(session, "m", "n").item() == 7 and value_of(session, "m", "n").dtype.kind == "i"
    assert parked(material) == {("n", "float"): 2.5, ("extra", "float"): 0.25}
    assert value_of(session, "m", "keep").tobytes() == kept_bytes[0]

    # And the float n comes back through the next type change.
    (tmp_path / "s.shlb").write_text(second)
    session.reload(tmp_path / "s.shlb")
    assert value_of(session, "m", "n").item() == 2.5
    assert parked(material) == {("gone", "float"): 5.5, ("n", "int"): 7}


def test_a_parked_value_outside_the_new_range_stays_parked(tmp_path: Path) -> None:
    with_gone = shader_text("        color c\n        float gone {0.5} (0, 10)")
    session = Session.open(one_shader_scene(tmp_path, with_gone))
    session.set_value("m", "gone", 8.0)
    (tmp_path / "s.shlb").write_text(shader_text("        color c"))
    session.reload(tmp_path / "s.shlb")
    narrow = shader_text("        color c\n        float gone {0.5} (0, 1)")
    (tmp_path / "s.shlb").write_text(narrow)
    result = session.reload(tmp_path / "s.shlb")
    assert result.moved["m"].unfit == ("gone",) and result.moved["m"].restored == ()
    assert value_of(session, "m", "gone").item() == 0.5  # the default
    assert parked(session.materials["m"]) == {("gone", "float"): 8.0}
    (tmp_path / "s.shlb").write_text(shader_text("        color c"))
    session.reload(tmp_path / "s.shlb")  # leaving again parks the value it had: 0.5
    (tmp_path / "s.shlb").write_text(with_gone)
    session.reload(tmp_path / "s.shlb")
    assert value_of(session, "m", "gone").item() == 0.5


def test_reload_settles_kept_values_in_dependency_order(tmp_path: Path) -> None:
    """A kept bound is written before its dependents are judged: the kept full=0.3 keeps
    partial=0.2 and clamps a new dependent's default 0.8 down to 0.3."""
    first = shader_text("        color c\n        float full {1} (0, 1)\n"
                        "        float partial {0.5} (0, full)")
    session = Session.open(one_shader_scene(tmp_path, first))
    session.set_value("m", "full", 0.3)
    session.set_value("m", "partial", 0.2)
    # Declared dependents first this time.
    (tmp_path / "s.shlb").write_text(shader_text(
        "        float third {0.8} (0, full)\n        float partial {0.5} (0, full)\n"
        "        color c\n        float full {1} (0, 1)"))
    result = session.reload(tmp_path / "s.shlb")
    assert result.moved["m"].kept == ("partial", "c", "full")
    material = session.materials["m"]
    assert material["full"].item() == np.float32(0.3)
    assert material["partial"].item() == np.float32(0.2)
    assert material["third"].item() == np.float32(0.3)


def test_material_parking_through_set_shader(library: Library) -> None:
    """The Material API itself: Phong -> Toon parks all four Phong values, and they come
    back exactly; set_shader's return value is unchanged (the values not kept)."""
    material = Material(library.shaders["Phong"])
    material["Shine"] = 123.25
    material["Diffuse"] = [0.1, 0.2, 0.3, 0.4]
    before = material.tobytes()
    assert material.set_shader(library.shaders["Toon"]) == []
    assert set(parked(material)) == {("Ambient", "color"), ("Diffuse", "color"),
                                     ("Spot", "color"), ("Shine", "float")}
    material["fullIntensity"] = 0.4
    switch = material.switch_shader(library.shaders["Phong"])
    assert switch.restored == ("Ambient", "Diffuse", "Spot", "Shine")
    assert material.tobytes() == before
    assert material.switch_shader(library.shaders["Toon"]).restored[:3] == (
        "Base", "fullIntensity", "partialIntensity")
    assert material["fullIntensity"].item() == np.float32(0.4)


def test_snapshot_and_restore_are_exact(library: Library) -> None:
    material = Material(library.shaders["Toon"])
    material["fullIntensity"] = 0.6
    state = material.snapshot()
    version = material.version
    material.set_shader(library.shaders["Phong"])
    material["Shine"] = 3.0
    assert material.snapshot() != state
    material.restore(state)
    assert material.snapshot() == state
    assert material.shader is library.shaders["Toon"] and material["fullIntensity"] == 0.6
    assert material.version > version  # the renderer must upload the restored bytes


# --- a broken file keeps the last good version ---


def test_a_broken_file_keeps_the_last_good_version_and_its_values(tmp_path: Path) -> None:
    good = shader_text("        color c {rgb(1, 0, 0)}\n        float k {0.5} (0, 1)")
    session = Session.open(one_shader_scene(tmp_path, good))
    session.set_value("m", "k", 0.75)
    material = session.materials["m"]
    shader, data, version = material.shader, material.tobytes(), material.version
    steps = session.undo_labels
    path = tmp_path / "s.shlb"
    broken = [
        # (text, line of the error): a syntax error, a default out of range, a missing
        # MainShader.
        (good.replace("float k {0.5}", "float k {0.5"), 6),
        (good.replace("float k {0.5} (0, 1)", "float k {5} (0, 1)"), 6),
        (shader_text("        color c", main="Method { vec4 f() { return vec4(1.0); } }"), 1),
    ]
    for text, line in broken:
        path.write_text(text)
        result = session.reload(path)
        assert not result.ok
        assert any(d.path == str(path) and d.line == line for d in result.diagnostics), \
            [d.format() for d in result.diagnostics]
        assert result.diagnostics[0].format().startswith(f"{path}:")
        assert session.broken == {str(path): result.diagnostics}
        assert material.shader is shader and session.library.shaders["S"] is shader
        assert material.tobytes() == data and material.version == version
        assert session.undo_labels == steps and not result.moved
    path.write_text(good.replace("rgb(1, 0, 0)", "rgb(0, 0, 1)"))
    result = session.reload(path)
    assert result.ok and session.broken == {}
    assert material.shader is not shader and material["k"].item() == 0.75


def test_an_unreadable_file_or_a_duplicate_name_is_refused(tmp_path: Path) -> None:
    good = shader_text("        color c")
    (tmp_path / "s.shlb").write_text(good)
    (tmp_path / "t.shlb").write_text(shader_text("        color c", name="T"))
    session = Session.open(write_scene(tmp_path, ["s.shlb", "t.shlb"], (
        '[materials.m]\nshader = "S"\n'), '[[actors]]\nmesh = "box"\nmaterial = "m"\n'))
    shader = session.materials["m"].shader
    path = tmp_path / "s.shlb"
    path.write_bytes(b"Shader S { \xff }")
    assert "not UTF-8" in session.reload(path).diagnostics[0].message
    path.write_text(good)
    assert session.reload(path).unchanged == ["S"]
    assert session.materials["m"].shader is shader  # the same text: not replaced
    other = tmp_path / "t.shlb"
    other.write_text(shader_text("        color c", name="S"))
    result = session.reload(other)
    assert not result.ok and "duplicate shader name 'S'" in result.diagnostics[0].message
    assert session.library.shaders["S"] is shader and "T" in session.library.shaders
    with pytest.raises(KeyError, match="not one of this scene's shader files"):
        session.reload(ROOT / "assets/shaders/phong.shlb")


def test_a_shader_removed_from_its_file_keeps_drawing_its_last_version(tmp_path: Path) -> None:
    good = shader_text("        color c\n        float k {0.5}")
    session = Session.open(one_shader_scene(tmp_path, good))
    session.set_value("m", "k", 2.0)
    shader = session.materials["m"].shader
    path = tmp_path / "s.shlb"
    path.write_text(shader_text("        color c", name="Other"))
    result = session.reload(path)
    assert result.ok and result.removed == ["S"] and result.kept_old == {"m": "S"}
    assert "S" not in session.library.shaders and "Other" in session.library.shaders
    assert session.materials["m"].shader is shader and session.materials["m"]["k"] == 2.0
    path.write_text(good)
    result = session.reload(path)
    assert result.added == ["S"] and result.moved["m"].kept == ("c", "k")
    assert session.materials["m"].shader is session.library.shaders["S"]
    assert session.materials["m"]["k"] == 2.0


def test_a_new_file_in_a_shader_folder_adds_its_shaders(tmp_path: Path) -> None:
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "s.shlb").write_text(shader_text("        color c"))
    session = Session.open(write_scene(tmp_path, ["lib"], '[materials.m]\nshader = "S"\n',
                                       '[[actors]]\nmesh = "box"\nmaterial = "m"\n'))
    new = tmp_path / "lib" / "new.shlb"
    new.write_text(shader_text("        color c {rgb(0, 1, 0)}", name="N"))
    result = session.reload(new)
    assert result.added == ["N"] and str(new) in session.library.files
    session.set_shader("m", "N")
    assert session.materials["m"]["c"].tolist() == [1.0, 1.0, 1.0, 1.0]  # c was kept


def test_a_refused_file_changes_nothing_and_a_good_one_replaces_only_what_changed(
        tmp_path: Path) -> None:
    """The library's own rules refuse a file (here a name declared twice, at the second
    declaration's line) and nothing changes; once it passes, its shaders are replaced,
    and reloading the same text again keeps their objects."""
    good, other = shader_text("        color c"), shader_text("        color d", name="U")
    session = Session.open(one_shader_scene(tmp_path, good + other))
    shader, first_u = session.materials["m"].shader, session.library.shaders["U"]
    path = tmp_path / "s.shlb"
    path.write_text(good + other + shader_text("        color e", name="U"))
    result = session.reload(path)
    line = (good + other).count("\n") + 1
    assert [(d.path, d.line) for d in result.diagnostics] == [(str(path), line)]
    assert result.diagnostics[0].message.startswith("duplicate shader name 'U'")
    assert session.materials["m"].shader is shader and session.library.shaders["U"] is first_u
    path.write_text(shader_text("        color k") + other)
    result = session.reload(path)
    assert result.ok and result.updated == ["S", "U"]
    new = dict(session.library.shaders)
    assert new["U"] is not first_u and session.materials["m"].shader is new["S"] is not shader
    result = session.reload(path)
    assert result.ok and result.unchanged == ["S", "U"] and result.updated == []
    assert session.library.shaders == new and all(
        session.library.shaders[n] is s for n, s in new.items())


def test_a_glsl_error_found_by_the_compiler_keeps_the_last_good_version(tmp_path: Path) -> None:
    """The Session checks the language; an error naga finds in method code is the
    renderer's to find: reported at its .shlb line while the last good version draws."""
    require_adapter()
    red = shader_text("        color c {rgb(1, 0, 0)}")
    session = Session.open(one_shader_scene(tmp_path, red))
    path = tmp_path / "s.shlb"
    with Renderer(background=True) as renderer:
        def centre() -> list[float]:
            frame = renderer.render(session.scene, session.actors, 32, 32)
            return np.round(frame.image[16, 16], 4).tolist()

        centre()
        assert renderer.wait_for_shaders(timeout=120)
        assert centre() == [1.0, 0.0, 0.0, 1.0]
        path.write_text(shader_text(
            "        color c {rgb(1, 0, 0)}",
            main="Method {\n color MainShader() {\n return material.c * undefinedThing;\n }"
                 "\n }"))
        assert session.reload(path).ok
        centre()
        assert renderer.wait_for_shaders(timeout=120)
        assert centre() == [1.0, 0.0, 0.0, 1.0]
        (error,) = renderer.shader_errors["S"]
    assert error.path == str(path) and error.line == 9, error.format()


def test_undo_after_a_reload_uses_the_new_version(tmp_path: Path) -> None:
    first = shader_text("        color c\n        float k {0.5}\n        float gone {1}")
    session = Session.open(one_shader_scene(tmp_path, first))
    session.set_value("m", "k", 3.0)
    session.set_value("m", "gone", 4.0)
    (tmp_path / "s.shlb").write_text(shader_text("        color c\n        float k {0.5}"))
    session.reload(tmp_path / "s.shlb")
    new = session.library.shaders["S"]
    material = session.materials["m"]
    assert session.undo()  # gone back to 1, as a parked value now
    assert material.shader is new and parked(material) == {("gone", "float"): 1.0}
    assert session.undo()
    assert material.shader is new and material["k"] == 0.5
    assert session.redo() and session.redo()
    assert material.shader is new and material["k"] == 3.0
    assert parked(material) == {("gone", "float"): 4.0}


def test_reload_redraws_with_the_new_version_and_a_broken_one_keeps_the_old(
        renderer: Renderer, tmp_path: Path) -> None:
    """Read back: red from the first version; still red after a broken reload; green
    after a good one; blue after an edit of the value the shader draws."""
    def centre() -> list[float]:
        frame = renderer.render(session.scene, session.actors, 32, 32)
        return np.round(frame.image[16, 16], 4).tolist()

    red = shader_text("        color c {rgb(1, 0, 0)}")
    session = Session.open(one_shader_scene(tmp_path, red))
    assert centre() == [1.0, 0.0, 0.0, 1.0]
    path = tmp_path / "s.shlb"
    path.write_text(red.replace("rgb(1, 0, 0)}", "rgb(1, 0, 0)"))
    assert not session.reload(path).ok
    assert centre() == [1.0, 0.0, 0.0, 1.0]
    path.write_text(red.replace("return material.c;", "return vec4(0.0, 1.0, 0.0, 1.0);"))
    assert session.reload(path).ok
    assert centre() == [0.0, 1.0, 0.0, 1.0]
    path.write_text(red)
    session.reload(path)
    session.set_value("m", "c", [0.0, 0.0, 1.0, 1.0])
    assert centre() == [0.0, 0.0, 1.0, 1.0]
    session.undo()
    assert centre() == [1.0, 0.0, 0.0, 1.0]


# --- edits and undo ---


@pytest.fixture
def demo() -> Session:
    return Session.open(ROOT / "assets/scenes/demo.toml")


def test_a_value_write_and_its_clamped_dependents_are_one_step(demo: Session) -> None:
    toon = demo.materials["toon"]
    before = toon.tobytes()
    clamped = demo.set_value("toon", "fullIntensity", 0.2)
    assert list(clamped) == ["partialIntensity"]
    assert toon["partialIntensity"] == np.float32(0.2)
    assert demo.undo_labels == ["set toon.fullIntensity"]
    assert demo.undo() and toon.tobytes() == before
    assert demo.redo() and toon["partialIntensity"] == np.float32(0.2)


def test_a_drag_is_one_step(demo: Session) -> None:
    before = demo.materials["phong"].tobytes()
    with demo.edit("drag Shine"):
        for shine in np.linspace(1, 500, 200):
            demo.set_value("phong", "Shine", float(shine))
    assert demo.undo_labels == ["drag Shine"]
    assert demo.materials["phong"]["Shine"] == 500.0
    assert demo.undo() and demo.materials["phong"].tobytes() == before
    assert not demo.undo()


def test_refused_edits_change_nothing_and_add_no_step(demo: Session) -> None:
    state = copy.deepcopy(demo.scene)
    data = {n: m.tobytes() for n, m in demo.materials.items()}
    refusals = [
        (MaterialValueError, lambda: demo.set_value("phong", "Shine", 2000.0)),
        (MaterialValueError, lambda: demo.set_value("phong", "Diffuse", [1.0, 0.0])),
        (KeyError, lambda: demo.set_value("phong", "Shininess", 1.0)),
        (KeyError, lambda: demo.set_value("nope", "Shine", 1.0)),
        (KeyError, lambda: demo.set_shader("phong", "Nope")),
        (SessionError, lambda: demo.remove_material("phong")),  # an actor uses it
        (SessionError, lambda: demo.rename_material("phong", "toon")),
        (SessionError, lambda: demo.add_material("a.b", "Phong")),
        (MaterialValuesError, lambda: demo.add_material("new", "Phong", {"Shine": -1})),
        (SessionError, lambda: demo.add_actor("x", "teapot", "phong")),
        (SessionError, lambda: demo.add_actor("x", "box", "phong", position=[0, float("nan"), 0])),
        (SessionError, lambda: demo.add_actor("toon sphere", "box", "phong")),
        (KeyError, lambda: demo.add_actor("x", "box", "nope")),
        (SessionError, lambda: demo.move_actor(0, position=[1, 2, 3], scale=[1, 2])),
        (SessionError, lambda: demo.rename_actor(0, "")),
        (IndexError, lambda: demo.assign(7, "phong")),
        (KeyError, lambda: demo.assign("nobody", "phong")),
    ]
    for error, edit in refusals:
        with pytest.raises(error):
            edit()
        assert demo.scene == state and {n: m.tobytes() for n, m in demo.materials.items()} \
            == data
    assert demo.undo_labels == [] and not demo.has_unsaved_changes
    demo.set_value("phong", "Shine", 40.0)  # the value it has: nothing changed
    demo.move_actor("toon sphere")
    assert demo.undo_labels == []


def test_a_new_edit_after_undo_clears_redo(demo: Session) -> None:
    demo.set_value("phong", "Shine", 1.0)
    demo.set_value("phong", "Shine", 2.0)
    demo.undo()
    assert demo.redo_labels == ["set phong.Shine"]
    demo.move_actor(0, position=[0, 1, 0])
    assert demo.redo_labels == [] and not demo.redo()
    assert demo.undo_labels == ["set phong.Shine", "move phong sphere"]


def test_structure_edits_keep_objects_and_order(demo: Session) -> None:
    actors, materials = demo.actors, demo.materials
    toon = demo.materials["toon"]
    sphere = demo.actor("toon sphere")
    demo.rename_material("toon", "cartoon")
    assert list(demo.materials) == ["phong", "orennayar", "cartoon"]
    assert list(demo.scene.materials) == list(demo.materials)
    assert demo.scene.actors[2].material == "cartoon" and sphere.material is toon
    demo.add_actor("cube", "box", "cartoon", position=1.5, index=0)
    assert demo.actors[0].name == "cube" and demo.scene.actors[0].position == (1.5, 1.5, 1.5)
    demo.remove_actor("toon sphere")
    demo.add_material("steel", "Phong", {"Shine": 300})
    demo.assign("cube", "steel")
    demo.remove_material("cartoon")
    assert "cartoon" not in demo.materials and demo.actors[0].material is demo.materials["steel"]
    while demo.undo():
        pass
    assert demo.actors is actors and demo.materials is materials
    assert demo.materials["toon"] is toon and demo.actor("toon sphere") is sphere
    assert [a.name for a in demo.actors] == ["phong sphere", "oren-nayar sphere", "toon sphere"]
    assert demo.scene == load_scene(ROOT / "assets/scenes/demo.toml").scene


# --- random edits: undo and redo return to every earlier state ---


@pytest.fixture(scope="module")
def kinds_scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("kinds")
    (folder / "kinds.shlb").write_text(KINDS)
    return write_scene(folder, [str(SHADERS), "kinds.shlb"], (
        '[materials.shiny]\nshader = "Phong"\nShine = 80.0\n\n'
        '[materials.toon]\nshader = "Toon"\n\n'
        '[materials.kinds]\nshader = "Kinds"\nflag = false\n'), (
        '[[actors]]\nname = "a"\nmesh = "box"\nmaterial = "shiny"\n\n'
        '[[actors]]\nname = "b"\nmesh = "sphere"\ntessellation = 0\nmaterial = "toon"\n\n'
        '[[actors]]\nname = "c"\nmesh = "plane"\nmaterial = "kinds"\n'))


def snapshot(session: Session) -> tuple:
    """Everything an edit may change, by value and by object identity."""
    return (
        copy.deepcopy(session.scene),
        [(name, id(m), id(m.shader), m.tobytes(), sorted(
            (n, t.shlb, v.key if isinstance(v, Texture) else v.tobytes())
            for (n, t), v in m.parked.items()),
          [(n, texture.key) for n, texture in m.textures.items()])
         for name, m in session.materials.items()],
        [(id(a), a.name, id(a.material), a.mesh_key, a.position, a.rotation, a.scale, a.visible)
         for a in session.actors],
    )


def consistent(session: Session) -> None:
    """The model and what is drawn agree."""
    assert list(session.materials) == list(session.scene.materials)
    assert [a.name for a in session.actors] == [a.name for a in session.scene.actors]
    for drawn, model in zip(session.actors, session.scene.actors, strict=True):
        assert session.materials[model.material] is drawn.material
        assert (drawn.position, drawn.rotation, drawn.scale, drawn.visible) == (
            model.position, model.rotation, model.scale, model.visible)
    for name, material in session.materials.items():
        assert session.scene.materials[name].shader == material.shader.name


def components(prop_type: PropertyType) -> st.SearchStrategy:
    scalar = prop_type.element.scalar
    number = {"float": st.floats(-1.5, 1.5, width=32), "int": st.integers(-7, 7),
              "uint": st.integers(-1, 9), "bool": st.booleans()}[scalar]
    if prop_type.components == 1:
        return number
    return st.lists(number, min_size=prop_type.components, max_size=prop_type.components)


NAMES = ["shiny", "toon", "kinds", "fresh", "other", "a.b"]
ACTORS = ["a", "b", "c", "d", "e"]
VECTOR = st.one_of(st.lists(st.floats(-10, 10, width=32), min_size=3, max_size=3),
                   st.floats(-10, 10), st.just([0.0, float("inf"), 0.0]))
REFUSED = (KeyError, IndexError, ValueError)  # ValueError: SessionError, MaterialValue(s)Error


def random_edit(session: Session, data: st.DataObject) -> str:
    """One random edit, often a refused one; returns its kind."""
    def material() -> str:
        return data.draw(st.sampled_from([*session.materials, "missing"]))

    def actor() -> int | str:
        return data.draw(st.one_of(st.integers(-1, len(session.actors)),
                                   st.sampled_from(ACTORS)))

    def set_some(name: str) -> None:
        if name not in session.materials:
            session.set_value(name, "x", 1)
        props = session.materials[name].shader.properties
        prop = data.draw(st.sampled_from(props))
        session.set_value(name, prop.name, data.draw(components(prop.type)))

    kind = data.draw(st.sampled_from([
        "set", "set", "set", "drag", "shader", "assign", "add material", "remove material",
        "rename material", "add actor", "remove actor", "rename actor", "move", "visible"]))
    event(kind)
    if kind == "set":
        set_some(material())
    elif kind == "drag":
        name = material()
        with session.edit("drag"):
            for _ in range(data.draw(st.integers(1, 4))):
                with contextlib.suppress(*REFUSED):  # a refused write: the drag goes on
                    set_some(name)
    elif kind == "shader":
        session.set_shader(material(), data.draw(st.sampled_from(
            [*session.library.shaders, "Missing"])))
    elif kind == "assign":
        session.assign(actor(), material())
    elif kind == "add material":
        session.add_material(data.draw(st.sampled_from(NAMES)),
                             data.draw(st.sampled_from(list(session.library.shaders))))
    elif kind == "remove material":
        unused = [n for n, m in session.materials.items()
                  if all(a.material is not m for a in session.actors)]
        # Mostly one that no actor uses, which can go; sometimes any, often refused.
        session.remove_material(data.draw(st.sampled_from(unused)) if unused and data.draw(
            st.booleans()) else material())
    elif kind == "rename material":
        session.rename_material(material(), data.draw(st.sampled_from(
            ["fresh", "renamed", "other", *NAMES])))
    elif kind == "add actor":
        mesh, tessellation = data.draw(st.sampled_from(
            [("box", None), ("plane", None), ("sphere", 0), ("sphere", 1), ("teapot", None)]))
        session.add_actor(data.draw(st.sampled_from(ACTORS)), mesh, material(),
                          position=data.draw(VECTOR), tessellation=tessellation,
                          index=data.draw(st.none() | st.integers(0, len(session.actors))))
    elif kind == "remove actor":
        session.remove_actor(actor())
    elif kind == "rename actor":
        session.rename_actor(actor(), data.draw(st.sampled_from(ACTORS)))
    elif kind == "move":
        session.move_actor(actor(), **data.draw(st.fixed_dictionaries({}, optional={
            "position": VECTOR, "rotation": VECTOR, "scale": VECTOR})))
    else:
        session.set_visible(actor(), data.draw(st.booleans()))
    return kind


def saved_and_loaded(session: Session, folder: Path) -> None:
    """Save, load and build: the same scene model and the same material bytes."""
    folder.mkdir(exist_ok=True)
    path = session.save(folder / "saved.toml")
    assert not session.has_unsaved_changes
    again = build_scene(load_scene(path))
    assert again.file.scene == session.scene
    assert list(again.materials) == list(session.materials)
    for name, material in session.materials.items():
        assert again.materials[name].shader.name == material.shader.name
        assert again.materials[name].tobytes() == material.tobytes(), name
    assert [(a.name, a.mesh_key, a.position, a.rotation, a.scale, a.visible)
            for a in again.actors] == [(a.name, a.mesh_key, a.position, a.rotation, a.scale,
                                        a.visible) for a in session.actors]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_undo_and_redo_return_to_every_earlier_state(kinds_scene: Path,
                                                     data: st.DataObject) -> None:
    session = Session.open(kinds_scene)
    states = [snapshot(session)]
    for _ in range(data.draw(st.integers(1, 20), label="edits")):
        steps = len(session.undo_labels)
        try:
            kind = random_edit(session, data)
            event(f"{kind}: {'a step' if len(session.undo_labels) > steps else 'no step'}")
        except REFUSED:
            assert len(session.undo_labels) == steps and snapshot(session) == states[-1]
        consistent(session)
        if len(session.undo_labels) == steps + 1:
            assert session.redo_labels == [] and session.has_unsaved_changes
            states.append(snapshot(session))
        else:  # no step: nothing may have changed
            assert len(session.undo_labels) == steps and snapshot(session) == states[-1]
    for earlier in reversed(states[:-1]):
        assert session.undo()
        assert snapshot(session) == earlier
        consistent(session)
    assert not session.undo() and not session.has_unsaved_changes
    for later in states[1:]:
        assert session.redo()
        assert snapshot(session) == later
        consistent(session)
    assert not session.redo()
    assert session.has_unsaved_changes == (len(states) > 1)
    with tempfile.TemporaryDirectory() as folder:
        saved_and_loaded(session, Path(folder))


# --- save ---


def test_save_round_trips_every_kind_of_value_in_its_natural_form(kinds_scene: Path,
                                                                   tmp_path: Path) -> None:
    session = Session.open(kinds_scene)
    session.set_value("kinds", "flag", True)  # its default, but set: written
    session.set_value("kinds", "steps", -4)
    session.set_value("kinds", "levels", 4000000000)
    session.set_value("kinds", "warp", [[2.0, 0.5], [0.0, 1.0]])
    session.set_value("kinds", "tints", [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]])
    session.set_value("kinds", "high", 0.3)
    session.set_value("kinds", "low", 0.3)  # at its bound, which is not a float32 number
    session.set_value("shiny", "Shine", 0.1)
    saved_and_loaded(session, tmp_path)
    data = tomllib.loads((tmp_path / "saved.toml").read_text())
    assert data["materials"]["kinds"] == {
        "shader": "Kinds", "steps": -4, "levels": 4000000000, "flag": True,
        "warp": [[2.0, 0.5], [0.0, 1.0]], "tints": [[0.1, 0.2, 0.3, 1.0], [0.4, 0.5, 0.6, 1.0]],
        "low": 0.3, "high": 0.3}
    assert data["materials"]["shiny"] == {"shader": "Phong", "Shine": 0.1}  # not 0.100000001
    assert data["materials"]["toon"] == {"shader": "Toon"}  # never edited: as it was


def test_a_value_clamped_to_an_inexact_bound_saves_and_loads(tmp_path: Path) -> None:
    """full / 3 is no float32 number: `part` is clamped to the float32 nearest to it,
    whose shortest decimal lies just beyond the bound, where a scene file's value (checked
    as given) would be refused. The saved value is the bound itself."""
    session = Session.open(one_shader_scene(tmp_path, shader_text(
        "        color c\n        float full {1} (0, 1)\n        float part {0.1} (0, full / 3)")))
    session.set_value("m", "part", 0.3)
    session.set_value("m", "full", 0.01643821910955478)
    material = session.materials["m"]
    bound = material.current_range("part")[1]
    assert float(str(np.float32(material["part"].item()))) > bound  # the hard case
    assert session.scene.materials["m"].values["part"] == bound
    saved_and_loaded(session, tmp_path / "saved")


@settings(max_examples=200, deadline=None)
@given(value=st.floats(width=32, allow_nan=False, allow_infinity=False))
def test_every_float32_value_saves_as_a_number_that_loads_the_same_bytes(value: float) -> None:
    from wgshlb.language.types import TYPES
    from wgshlb.language.values import coerce
    from wgshlb.scene.scene_file import toml_value

    written = toml_value(PropertyType(TYPES["float"]), np.array(np.float32(value)))
    assert isinstance(written, float)
    loaded = tomllib.loads(tomli_w.dumps({"v": written}))["v"]
    assert np.float32(coerce(PropertyType(TYPES["float"]), loaded)[0]).tobytes() == \
        np.float32(value).tobytes()


def test_unsaved_changes(demo: Session, tmp_path: Path) -> None:
    assert not demo.has_unsaved_changes
    demo.set_value("phong", "Shine", 10.0)
    assert demo.has_unsaved_changes
    demo.save(tmp_path / "demo.toml")
    assert not demo.has_unsaved_changes and demo.path == tmp_path / "demo.toml"
    demo.undo()
    assert demo.has_unsaved_changes
    demo.redo()
    assert not demo.has_unsaved_changes  # back at the saved step
    demo.undo()
    demo.set_value("phong", "Shine", 11.0)  # the saved step is gone from redo
    assert demo.has_unsaved_changes
    demo.save()
    assert not demo.has_unsaved_changes
    assert load_scene(tmp_path / "demo.toml").scene.materials["phong"].values["Shine"] == 11.0


def test_a_reload_that_changes_values_is_an_unsaved_change(tmp_path: Path) -> None:
    first = shader_text("        color c\n        float k {0.5}")
    session = Session.open(one_shader_scene(tmp_path, first, "k = 2.0"))
    path = tmp_path / "s.shlb"
    path.write_text(first.replace("float k {0.5}", "float k {0.5}\n        float j {1}"))
    session.reload(path)
    assert not session.has_unsaved_changes  # the file would say the same
    path.write_text(first.replace("float k {0.5}", "int k {1}"))
    session.reload(path)
    assert session.has_unsaved_changes  # k = 2.0 no longer fits: save writes otherwise
    session.save()
    # The float 2.0 is parked, which is not saved; the int k is at its default.
    assert load_scene(tmp_path / "scene.toml").scene.materials["m"].values == {}


def test_save_elsewhere_rebases_relative_paths(tmp_path: Path) -> None:
    source = tmp_path / "a"
    source.mkdir()
    (source / "mesh.obj").write_text((ROOT / "tests/data/quad.obj").read_text())
    scene = one_shader_scene(source, shader_text("        color c"))
    session = Session.open(scene)
    session.add_actor("quad", "mesh.obj", "m")
    session.remove_actor("quad")
    target = tmp_path / "b" / "c"
    target.mkdir(parents=True)
    session.save(target / "scene.toml")
    assert session.scene.shaders == ["../../a/s.shlb"]
    session.undo()  # the removed actor comes back with its path rebased too
    assert session.scene.actors[-1].mesh == "../../a/mesh.obj"
    saved_and_loaded(session, target)


def test_an_edit_group_refuses_undo_save_and_reload(demo: Session, tmp_path: Path) -> None:
    with demo.edit("drag"):
        demo.set_value("phong", "Shine", 5.0)
        for refused in (demo.undo, demo.redo, lambda: demo.save(tmp_path / "x.toml"),
                        lambda: demo.reload(SHADERS / "phong.shlb")):
            with pytest.raises(RuntimeError, match="inside the edit 'drag'"):
                refused()
    assert demo.undo_labels == ["drag"]



# --- camera and light edits: the scene file's rules, undo, save, the frame ---


def toml_table(model: Camera | Light) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(model).items()}


def scene_file_problems(data: dict) -> tuple[str, Scene]:
    """The scene file's messages for `data` written as TOML, joined as a SessionError
    joins them, and the scene the file reads."""
    file = parse_scene(SourceFile("scene.toml", tomli_w.dumps(data)))
    return "; ".join(d.message for d in file.diagnostics), file.scene


INF, NAN = float("inf"), float("nan")
# (changes, accepted) against the demo's camera: fov 30, position [0, 1, 9], far 100.
CAMERA_CASES = [
    ({"projection": "parallel"}, True), ({"projection": "fish"}, False),
    ({"projection": 3}, False),
    ({"fov": 60}, True), ({"fov": 179.5}, True), ({"fov": 180}, False), ({"fov": 200}, False),
    ({"fov": 0}, False), ({"fov": -5.0}, False), ({"fov": "wide"}, False),
    ({"fov": True}, False), ({"fov": NAN}, False), ({"fov": 1e39}, False),
    ({"projection": "parallel", "fov": 200}, True),  # the limit is perspective's
    ({"height": 3.5}, True), ({"height": 0}, False), ({"height": -1}, False),
    ({"position": [1, 2, 3]}, True), ({"position": 2}, True), ({"position": [1, 2]}, False),
    ({"position": [0, INF, 0]}, False), ({"position": "here"}, False),
    ({"position": [0, 0, 0]}, False),  # the target
    ({"target": [0, 1, 0]}, True), ({"target": [0, 1, 9]}, False),
    ({"up": [1, 0, 0]}, True), ({"up": [[1, 0, 0]]}, False), ({"up": [1, 0, 0, 0]}, False),
    ({"near": 0.5}, True), ({"near": 0}, False), ({"near": 200}, False),
    ({"far": 50}, True), ({"far": 0.05}, False), ({"far": -1}, False), ({"far": "x"}, False),
    ({"fov": "x", "far": -1}, False), ({"zoom": 2}, False),
]
# (changes, accepted) against the demo's second light, a spot.
LIGHT_CASES = [
    ({"type": "directional"}, True), ({"type": "laser"}, False), ({"type": 1}, False),
    ({"color": [0.5, 0.5, 0.5]}, True), ({"color": 0.25}, True), ({"color": [1, 0]}, False),
    ({"color": "red"}, False), ({"color": [1, NAN, 0]}, False),
    ({"position": [1, 2, 3]}, True), ({"position": [1, 2]}, False),
    ({"direction": [0, -1, 0]}, True), ({"direction": "down"}, False),
    ({"falloff": "quadratic"}, True), ({"falloff": "cubic"}, False),
    ({"range": 10}, True), ({"range": "far"}, False), ({"range": INF}, False),
    ({"angle": 30}, True), ({"angle": True}, False),
    ({"on": False}, True), ({"on": 0}, False), ({"on": "no"}, False),
    ({"brightness": 1}, False), ({"type": "laser", "color": [1, 0], "on": 1}, False),
]


def test_camera_fields_follow_the_scene_files_rule(demo: Session) -> None:
    """Each value is also written into a scene file: the file reads the camera the session
    now has, or refuses it with the message of the SessionError."""
    camera = demo.scene.camera
    for changes, accepted in CAMERA_CASES:
        before = astuple(camera)
        problems, scene = scene_file_problems({"camera": {**toml_table(camera), **changes}})
        if accepted:
            demo.set_camera(**changes)
            assert not problems and astuple(camera) == astuple(scene.camera), changes
            assert demo.undo_labels == [f"set camera {', '.join(changes)}"]
            assert demo.undo() and astuple(camera) == before
        else:
            with pytest.raises(SessionError) as refused:
                demo.set_camera(**changes)
            assert problems and str(refused.value) == problems, changes
            assert astuple(camera) == before and demo.undo_labels == []
    assert demo.scene.camera is camera and not demo.has_unsaved_changes
    with pytest.raises(SessionError, match=r"^camera\.fov: must be below 180 degrees, "
                                           r"got 200\.0$"):
        demo.set_camera(fov=200)


def test_light_fields_follow_the_scene_files_rule(demo: Session) -> None:
    light = demo.scene.lights[1]
    for changes, accepted in LIGHT_CASES:
        before = astuple(light)
        problems, scene = scene_file_problems({"lights": [
            toml_table(demo.scene.lights[0]), {**toml_table(light), **changes}]})
        if accepted:
            demo.set_light(1, **changes)
            assert not problems and astuple(light) == astuple(scene.lights[1]), changes
            assert demo.undo() and astuple(light) == before
        else:
            with pytest.raises(SessionError) as refused:
                demo.set_light(1, **changes)
            assert problems.startswith("lights[1].") and str(refused.value) == problems
            assert astuple(light) == before and demo.undo_labels == []
    demo.set_light(1, color=[0.5, 0.5, 0.5])  # 3 components get alpha 1
    assert light.color == (0.5, 0.5, 0.5, 1.0)
    # A new light is read as the next [[lights]] table of a file.
    lights = [toml_table(lt) for lt in demo.scene.lights]
    for changes in [{"type": "laser"}, {"color": [1, 0]}, {"range": "far", "on": 0}]:
        problems, _ = scene_file_problems({"lights": [*lights, changes]})
        with pytest.raises(SessionError) as refused:
            demo.add_light(**changes)
        assert problems.startswith("lights[2].") and str(refused.value) == problems
    assert len(demo.scene.lights) == 2 and demo.undo_labels == ["set light 1 color"]


def test_a_light_index_must_name_a_light(demo: Session) -> None:
    state = copy.deepcopy(demo.scene)
    for index in (2, 5, -1, "0", True, None):
        message = rf"^no light {index!r} \(the scene has 2\)$"
        with pytest.raises(SessionError, match=message):
            demo.set_light(index, on=False)
        with pytest.raises(SessionError, match=message):
            demo.remove_light(index)
    assert demo.scene == state and demo.undo_labels == []


def test_camera_and_light_edits_undo_and_redo_exactly(demo: Session) -> None:
    camera, lights = demo.scene.camera, demo.scene.lights
    point, spot = lights
    states = [(astuple(camera), [astuple(lt) for lt in lights])]
    demo.set_camera(position=[-0.0, 2.5, 7.0], fov=35.5, up=[0, 1, 0.1])
    demo.set_light(0, on=False, color=[0.3, 0.2, 0.1])
    demo.set_light(1, type="point", range=12.5)
    index = demo.add_light("directional", direction=[0, -1, 0], color=[0.1, 0.1, 0.1, 0.5])
    assert index == 2 and lights[2].type == "directional" and lights[2].on
    added = lights[2]
    demo.remove_light(0)
    assert demo.undo_labels == ["set camera position, fov, up", "set light 0 on, color",
                                "set light 1 type, range", "add directional light",
                                "remove light 0"]
    assert lights == [spot, added] and spot.type == "point"
    after = (astuple(camera), [astuple(lt) for lt in lights])
    assert after[0][3][0].hex() == "-0x0.0p+0"  # -0.0 kept as given
    while demo.undo():
        pass
    assert (astuple(camera), [astuple(lt) for lt in lights]) == states[0]
    assert demo.scene.camera is camera and demo.scene.lights is lights
    assert lights[0] is point and lights[1] is spot
    assert not demo.has_unsaved_changes
    while demo.redo():
        pass
    assert (astuple(camera), [astuple(lt) for lt in lights]) == after
    assert lights[0] is spot and lights[1] is added
    assert demo.has_unsaved_changes


def test_remove_then_undo_brings_the_light_back_at_its_index(demo: Session) -> None:
    lights = demo.scene.lights
    demo.add_light(position=[0, 3, 0])
    first, middle, last = lights
    demo.remove_light(1)
    assert lights == [first, last]
    assert demo.undo() and lights == [first, middle, last]
    assert lights[1] is middle
    assert demo.redo() and lights == [first, last]


def test_an_orbit_is_one_step_and_copies_nothing(demo: Session,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    camera = demo.scene.camera
    before = astuple(camera)

    def refused(value: object, memo: object = None) -> object:
        raise AssertionError("an orbit deep-copied something")

    with demo.edit("orbit"):
        monkeypatch.setattr(copy, "deepcopy", refused)
        for angle in np.linspace(0, np.pi, 100):
            demo.set_camera(position=[9 * np.sin(angle), 1.0, 9 * np.cos(angle)])
        monkeypatch.undo()
    assert demo.undo_labels == ["orbit"]
    end = camera.position
    assert end == pytest.approx((0.0, 1.0, -9.0))
    assert demo.undo() and astuple(camera) == before
    assert demo.redo() and camera.position == end


def test_equal_writes_add_no_step(demo: Session) -> None:
    demo.set_camera(fov=30)  # 30.0 already
    demo.set_camera(position=[0, 1, 9], projection="perspective")
    demo.set_camera()
    demo.set_light(0, on=True, color=[0.9, 0.9, 0.9])  # alpha 1, as it has
    demo.set_light(1, angle=40, falloff="constant")
    with demo.edit("orbit"):  # moved and back: nothing changed
        demo.set_camera(position=[1, 1, 9])
        demo.set_camera(position=[0, 1, 9])
    assert demo.undo_labels == [] and not demo.has_unsaved_changes


def test_camera_and_lights_save_and_load(demo: Session, tmp_path: Path) -> None:
    demo.set_camera(projection="parallel", height=4.5, position=[3, 2, 1], near=0.25, far=30)
    demo.set_light(1, on=False, color=[0.2, 0.4, 0.6])
    demo.remove_light(0)
    for _ in range(MAX_LIGHTS + 1):  # more than are sent: the scene keeps them all
        demo.add_light("spot", angle=25.5, falloff="linear")
    assert demo.has_unsaved_changes
    saved_and_loaded(demo, tmp_path)
    loaded = load_scene(tmp_path / "saved.toml").scene
    assert loaded.camera == demo.scene.camera and loaded.lights == demo.scene.lights
    assert len(loaded.lights) == MAX_LIGHTS + 2 and not loaded.lights[0].on
    demo.undo()
    assert demo.has_unsaved_changes
    demo.redo()
    assert not demo.has_unsaved_changes


def test_the_lights_sent_follow_the_edits(tmp_path: Path) -> None:
    """Without lights the scene has Ds's default at the camera; an added light replaces
    it, and removing the last one brings it back. Lights that are all off send none."""
    session = Session.open(one_shader_scene(tmp_path, shader_text("        color c")))
    scene = session.scene
    assert scene.lights == [] and lights_sent(scene) == [Light(position=(0.0, 0.0, 5.0))]
    session.add_light("directional", direction=[0, 0, -1])
    assert lights_sent(scene) == [scene.lights[0]]
    session.set_light(0, on=False)
    assert lights_sent(scene) == []
    session.remove_light(0)
    assert lights_sent(scene) == [Light(position=(0.0, 0.0, 5.0))]
    for _ in range(MAX_LIGHTS + 2):
        session.add_light()
    session.set_light(0, on=False)
    assert lights_sent(scene) == scene.lights[1:MAX_LIGHTS + 1]


def test_a_light_turned_off_uploads_new_light_bytes(renderer: Renderer, demo: Session) -> None:
    def frame() -> tuple[int, int]:
        stats = renderer.render(demo.scene, demo.actors, 48, 20).stats
        return stats.frame_bytes, stats.lights_sent

    identity = np.identity(4)
    frame()
    assert frame() == (0, 2)  # nothing changed: nothing uploaded
    lit = lights_record(demo.scene, identity).tobytes()
    demo.set_light(0, on=False)
    uploaded, sent = frame()
    assert uploaded > 0 and sent == 1
    assert lights_record(demo.scene, identity).tobytes() != lit
    assert frame() == (0, 1)
    demo.undo()
    assert frame()[0] > 0 and lights_record(demo.scene, identity).tobytes() == lit
    demo.set_camera(fov=50)
    assert frame()[0] > 0


def random_view_edit(session: Session, data: st.DataObject) -> str:
    """One random camera or light edit, often a refused one; returns its kind."""
    number = st.floats(-1, 200, allow_nan=False) | st.sampled_from([0, "x", True, INF])
    camera = st.fixed_dictionaries({}, optional={
        "projection": st.sampled_from(["perspective", "parallel", "fish"]), "fov": number,
        "height": number, "position": VECTOR, "target": VECTOR | st.just([0, 0, 0]),
        "up": VECTOR, "near": number, "far": number})
    light = st.fixed_dictionaries({}, optional={
        "type": st.sampled_from(["directional", "point", "spot", "laser"]),
        "color": VECTOR | st.just("red"), "position": VECTOR, "direction": VECTOR,
        "falloff": st.sampled_from(["constant", "linear", "quadratic", "cubic"]),
        "range": number, "angle": number, "on": st.booleans() | st.just(0)})
    index = st.integers(-1, len(session.scene.lights))
    kind = data.draw(st.sampled_from(["camera", "orbit", "light", "add light",
                                      "remove light"]))
    event(kind)
    if kind == "camera":
        session.set_camera(**data.draw(camera))
    elif kind == "orbit":
        with session.edit("orbit"):
            for _ in range(data.draw(st.integers(1, 4))):
                with contextlib.suppress(SessionError):
                    session.set_camera(position=data.draw(VECTOR))
    elif kind == "light":
        session.set_light(data.draw(index), **data.draw(light))
    elif kind == "add light":
        changes = data.draw(light)
        session.add_light(changes.pop("type", "point"), **changes)
    else:
        session.remove_light(data.draw(index))
    return kind


def view_snapshot(session: Session) -> tuple:
    return (snapshot(session), id(session.scene.camera), id(session.scene.lights),
            [id(lt) for lt in session.scene.lights])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_camera_and_light_edits_undo_among_the_others(kinds_scene: Path,
                                                      data: st.DataObject) -> None:
    session = Session.open(kinds_scene)
    states = [view_snapshot(session)]
    for _ in range(data.draw(st.integers(1, 16), label="edits")):
        steps = len(session.undo_labels)
        edit = random_view_edit if data.draw(st.booleans()) else random_edit
        with contextlib.suppress(*REFUSED):
            edit(session, data)
        if len(session.undo_labels) == steps + 1:
            states.append(view_snapshot(session))
        else:  # refused or equal: nothing may have changed
            assert len(session.undo_labels) == steps and view_snapshot(session) == states[-1]
    for earlier in reversed(states[:-1]):
        assert session.undo() and view_snapshot(session) == earlier
    for later in states[1:]:
        assert session.redo() and view_snapshot(session) == later
    with tempfile.TemporaryDirectory() as folder:
        saved_and_loaded(session, Path(folder))


def test_set_mesh_swaps_the_mesh_with_undo_and_save(tmp_path: Path) -> None:
    path = one_shader_scene(tmp_path, shader_text("        float f"))
    session = Session.open(path)
    actor = session.actors[0]
    before = (actor.mesh, actor.mesh_key)
    session.set_mesh(0, "torus", 12)
    assert actor.mesh_key == "torus:12"
    assert np.array_equal(actor.mesh.positions, builtin_mesh("torus", 12).positions)
    assert (session.scene.actors[0].mesh, session.scene.actors[0].tessellation) == ("torus", 12)
    steps = len(session.undo_labels)
    session.set_mesh(0, "torus", 12)  # the same mesh again: no step
    assert len(session.undo_labels) == steps
    with pytest.raises(SessionError, match="tessellation must be an integer"):
        session.set_mesh(0, "sphere", 99)
    with pytest.raises(SessionError, match="unknown mesh 'teapot'"):
        session.set_mesh(0, "teapot")
    assert actor.mesh_key == "torus:12"  # refusals changed nothing
    session.save()
    assert Session.open(path).actors[0].mesh_key == "torus:12"
    session.undo()
    assert (actor.mesh, actor.mesh_key) == before
    assert (session.scene.actors[0].mesh, session.scene.actors[0].tessellation) == ("box", None)
