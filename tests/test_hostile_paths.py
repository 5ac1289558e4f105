"""Hostile paths and smaller refusals (issue 18): NUL bytes, symlink loops and over-long
names wherever a path enters (scene keys, .shlb defaults, the Session); OBJ files with
non-finite numbers or index 0; the trace target's verdict on names that only look like
its built-ins; `layout --compare` on a shader without a material block; and the
Session's reload of a deleted file, texture values and indices. Every refusal: a clear
message at its file:line or key, a non-zero exit, never a traceback."""

from __future__ import annotations

import errno
import json
import os
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from conftest import require_adapter
from PIL import Image as PilImage

from wgshlb.material import MaterialValueError
from wgshlb.session import Session, SessionError

ROOT = Path(__file__).resolve().parent.parent
ELOOP = os.strerror(errno.ELOOP)  # the OS's own words, not a copy of the package's
ENAMETOOLONG = os.strerror(errno.ENAMETOOLONG)
NUL = "a path cannot contain a NUL byte"
RED = [1.0, 0.0, 0.0, 1.0]
# A texture property (line 5 of the file) and a plain color; MainShader multiplies them.
MAPPED = ('Shader Mapped\n{\n    Property\n    {\n        sampler2D map {"red.png"}\n'
          '        color tint {rgb(1, 1, 1)}\n    }\n    Method\n    {\n'
          '        color MainShader() { return texture(material.map, gTexCoord) '
          '* material.tint; }\n    }\n}\n')


def wgshlb(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "wgshlb", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "WGSHLB_CACHE_DIR": "off"})


def assert_clean_failure(result: subprocess.CompletedProcess[str], code: int = 1) -> None:
    assert result.returncode == code, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr
    assert "internal error" not in result.stderr
    assert "Warning" not in result.stderr  # nothing from inside the package but the error


def folder_with_shader(folder: Path) -> Path:
    """`folder` holding mapped.shlb and its red default image."""
    (folder / "mapped.shlb").write_text(MAPPED)
    PilImage.new("RGB", (2, 2), (255, 0, 0)).save(folder / "red.png")
    return folder


def scene(folder: Path, shaders: str = '"mapped.shlb"', value: str = "",
          mesh: str = "box") -> Path:
    """A scene: `shaders` on line 2, the material's extra `value` line on line 6, the
    actor's `mesh` on line 9."""
    path = folder / "scene.toml"
    path.write_text(f'size = [16, 16]\nshaders = [{shaders}]\n\n[materials.m]\n'
                    f'shader = "Mapped"\n{value}\n\n[[actors]]\nmesh = "{mesh}"\n'
                    f'material = "m"\n')
    return path


def errors(result: subprocess.CompletedProcess[str]) -> list[str]:
    return [line for line in result.stderr.splitlines() if ": error: " in line]


# --------------------------------------------------------------------------- 1. NUL


@pytest.mark.parametrize(("line", "key", "shaders", "value", "mesh", "shown"), [
    (2, "shaders", '"mapped.shlb", "sh\\u0000aders"', "", "box", "sh\\u0000aders"),
    (6, "materials.m.map", '"mapped.shlb"', 'map = "a\\u0000.png"', "box", "a\\u0000.png"),
    (9, "actors[0].mesh", '"mapped.shlb"', "", "a\\u0000.obj", "a\\u0000.obj"),
])
def test_a_nul_byte_in_a_scene_path_is_an_error_at_its_key(
        tmp_path: Path, line: int, key: str, shaders: str, value: str, mesh: str,
        shown: str) -> None:
    path = scene(folder_with_shader(tmp_path), shaders, value, mesh)
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"))
    assert_clean_failure(result)
    # The NUL shown as the scene file wrote it, never as a raw byte.
    assert errors(result) == [f"{path}:{line}:1: error: {key}: cannot read {shown}: {NUL}"]
    assert "\0" not in result.stderr and not (tmp_path / "out.png").exists()


def test_a_nul_byte_in_a_shlb_texture_default_is_an_error_at_its_line(tmp_path: Path) -> None:
    shlb = tmp_path / "mapped.shlb"
    shlb.write_bytes(MAPPED.replace("red.png", "a\0.png").encode())
    result = wgshlb("check", str(shlb))
    assert_clean_failure(result)
    col = MAPPED.splitlines()[4].index("sampler2D") + 1
    assert errors(result) == [f"{shlb}:5:{col}: error: texture 'map': cannot read "
                              f"a\\u0000.png: {NUL}"]


def test_the_session_refuses_nul_paths_as_its_other_refusals(tmp_path: Path) -> None:
    session = Session.open(scene(folder_with_shader(tmp_path)))
    before = session.scene.materials["m"].values.copy(), session.scene.actors[0].mesh
    with pytest.raises(MaterialValueError, match=f"cannot read a\\\\u0000.png: {NUL}"):
        session.set_value("m", "map", "a\0.png")
    with pytest.raises(SessionError, match=f"cannot read a\\\\u0000.obj: {NUL}"):
        session.set_mesh(0, "a\0.obj")
    with pytest.raises(KeyError, match=NUL):
        session.reload(tmp_path / "a\0.shlb")
    with pytest.raises(MaterialValueError, match=NUL):
        session.add_material("n", "Mapped", {"map": {"file": "b\0.png"}})
    assert (session.scene.materials["m"].values, session.scene.actors[0].mesh) == before
    assert session.undo_labels == [] and list(session.materials) == ["m"]


# --------------------------------------------------------------------------- 2. loops


def loop(folder: Path, name: str) -> str:
    """`name` and `name`.2 in `folder`, two symbolic links to each other."""
    os.symlink(f"{name}.2", folder / name)
    os.symlink(name, folder / f"{name}.2")
    return name


@pytest.mark.parametrize(("line", "key", "kind"), [
    (2, "shaders", "shlb"), (6, "materials.m.map", "png"), (9, "actors[0].mesh", "obj")])
def test_a_symlink_loop_in_a_scene_path_is_an_error_at_its_key(
        tmp_path: Path, line: int, key: str, kind: str) -> None:
    name = loop(folder_with_shader(tmp_path), f"loop.{kind}")
    path = scene(tmp_path, shaders=f'"mapped.shlb", "{name}"' if kind == "shlb"
                 else '"mapped.shlb"', value=f'map = "{name}"' if kind == "png" else "",
                 mesh=name if kind == "obj" else "box")
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"))
    assert_clean_failure(result)
    assert errors(result) == [f"{path}:{line}:1: error: {key}: cannot read {name}: {ELOOP}"]


@pytest.mark.parametrize("root", [False, True])
def test_a_scene_file_in_a_symlink_loop_cannot_be_read(tmp_path: Path, root: bool) -> None:
    path = tmp_path / loop(tmp_path, "scene.toml")
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"),
                    *(["--root", str(tmp_path)] if root else []))
    assert_clean_failure(result)
    (error,) = errors(result)
    assert error.startswith(f"{path}:1:1: error: cannot read ")
    assert error.endswith(f": {ELOOP}")


def test_a_symlink_loop_inside_a_shader_folder_is_an_error_at_that_file(tmp_path: Path) -> None:
    lib = tmp_path / "lib"
    lib.mkdir()
    folder_with_shader(lib)
    name = loop(lib, "loop.shlb")
    result = wgshlb("render", str(scene(tmp_path, '"lib"')), "-o", str(tmp_path / "out.png"))
    assert_clean_failure(result)
    assert errors(result) == [f"{lib / name}:1:1: error: cannot read file: {ELOOP}"]


# --------------------------------------------------------------------------- 3. long names


def test_an_over_long_shaders_entry_is_an_error_at_the_scene_line(tmp_path: Path) -> None:
    name = "s" * 300 + ".shlb"
    path = scene(folder_with_shader(tmp_path), f'"mapped.shlb", "{name}"')
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"))
    assert_clean_failure(result)
    assert errors(result) == [f"{path}:2:1: error: shaders: cannot read {name}: "
                              f"{ENAMETOOLONG}"]


# --------------------------------------------------------------------------- 4. OBJ


TRIANGLE = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"


@pytest.mark.parametrize(("obj", "reason"), [
    ("v inf 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "it has non-finite vertex positions"),
    ("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "it has non-finite vertex positions"),
    ("v 1e300 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "its vertex positions do not fit in float32"),
    (TRIANGLE + "vt inf 0\nvt 0 0\nvt 1 1\nf 1/1 2/2 3/3\n",
     "it has non-finite texture coordinates"),
])
def test_non_finite_obj_numbers_are_refused_without_warnings(tmp_path: Path, obj: str,
                                                            reason: str) -> None:
    (tmp_path / "bad.obj").write_text(obj)
    path = scene(folder_with_shader(tmp_path), mesh="bad.obj")
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"))
    assert_clean_failure(result)
    # Only the error, its source line and the caret: no numpy warning before them.
    assert result.stderr.splitlines() == [
        f"{path}:9:1: error: actors[0].mesh: cannot read OBJ file {tmp_path / 'bad.obj'}: "
        f"{reason}", '    mesh = "bad.obj"', "    ^"]


def test_an_obj_normal_beyond_float32_is_replaced_without_warnings(tmp_path: Path) -> None:
    require_adapter()
    (tmp_path / "n.obj").write_text(TRIANGLE + "vt 0 0\nvt 1 0\nvt 0 1\nvn 1e300 0 0\n"
                                    "vn 0 0 1\nvn 0 0 1\nf 1/1/1 2/2/2 3/3/3\n")
    path = scene(folder_with_shader(tmp_path), mesh="n.obj")
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"))
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""


@pytest.mark.parametrize(("faces", "line", "col", "index"), [
    ("f 0 1 2\n", 4, 3, "0"), ("f 1 2 3\nf 1/1 2/0 3\n", 5, 9, "0"),
    ("f 1 2 3 # 0 is no index\nf 3 -0 1\n", 5, 5, "-0")])
def test_an_obj_face_index_0_is_refused_at_its_line(tmp_path: Path, faces: str, line: int,
                                                    col: int, index: str) -> None:
    obj = tmp_path / "zero.obj"
    obj.write_text(TRIANGLE + faces)
    assert obj.read_text().splitlines()[line - 1][col - 1:].startswith(index)
    path = scene(folder_with_shader(tmp_path), mesh="zero.obj")
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"))
    assert_clean_failure(result)
    assert errors(result) == [
        f"{path}:9:1: error: actors[0].mesh: cannot read OBJ file {obj}:{line}:{col}: "
        f"face index {index}: OBJ indices start at 1 (or count back from -1)"]


# --------------------------------------------------------------------------- 5. trace


def one_shader_scene(folder: Path, shlb: str, name: str) -> Path:
    (folder / "s.shlb").write_text(shlb)
    path = folder / "scene.toml"
    path.write_text(f'size = [16, 16]\nshaders = ["s.shlb"]\nbackground = [0.0, 0.0, 0.0, 1.0]'
                    f'\n\n[camera]\nprojection = "parallel"\nheight = 2.0\n'
                    f'position = [0.0, 0.0, 5.0]\n\n[materials.m]\nshader = "{name}"\n\n'
                    f'[[actors]]\nmesh = "box"\nmaterial = "m"\nscale = [0.5, 0.5, 0.5]\n')
    return path


@pytest.mark.parametrize("member", ["texture", "dFdx", "fwidth"])
def test_check_trace_and_render_raytrace_agree_on_a_property_named_like_a_builtin(
        tmp_path: Path, member: str) -> None:
    """`material.texture` is a member, not the ray tracer's texture macro; `material.dFdx`
    is no derivative: both check and draw, as the rasterizer draws them."""
    require_adapter()
    shlb = (f"Shader B {{ Property {{ color {member} {{rgb(1, 0, 0)}} }} Method {{ color "
            f"MainShader() {{ return material.{member}; }} }} }}\n")
    path = one_shader_scene(tmp_path, shlb, "B")
    checked = wgshlb("check", str(tmp_path / "s.shlb"), "--target", "trace")
    assert checked.returncode == 0, checked.stderr
    images = {}
    for how in ("raster", "traced"):
        npy = tmp_path / f"{how}.npy"
        result = wgshlb("render", str(path), "-o", str(tmp_path / f"{how}.png"), "--float",
                        str(npy), *(["--raytrace"] if how == "traced" else []))
        assert result.returncode == 0, result.stderr
        images[how] = np.load(npy)
    # The box covers the middle half of the parallel view: the property's colour there.
    assert images["traced"][6:10, 6:10].reshape(-1, 4).tolist() == [RED] * 16
    assert np.array_equal(images["traced"], images["raster"])


def test_check_trace_and_render_raytrace_agree_on_a_function_named_texture(
        tmp_path: Path) -> None:
    """A function `texture` would be expanded by the trace kernel's texture macro: both
    refuse it at its name, while the Vulkan target takes it."""
    require_adapter()  # the Vulkan target's check compiles through wgpu
    shlb = ("Shader F {\n    Method {\n        vec4 texture(vec4 c) { return c; }\n"
            "        color MainShader() { return texture(vec4(1.0)); }\n    }\n}\n")
    path = one_shader_scene(tmp_path, shlb, "F")
    at = f"{tmp_path / 's.shlb'}:3:14: error: function name 'texture'"
    assert wgshlb("check", str(tmp_path / "s.shlb")).returncode == 0
    for result in (wgshlb("check", str(tmp_path / "s.shlb"), "--target", "trace"),
                   wgshlb("render", str(path), "-o", str(tmp_path / "o.png"), "--raytrace")):
        assert_clean_failure(result)
        assert [e.split(" is ")[0] for e in errors(result)] == [at]


# --------------------------------------------------------------------------- 6. layout


@pytest.mark.parametrize("properties", ["", 'Property { sampler2D map {"red.png"} }'])
def test_layout_compare_reports_no_material_block_without_running_oracles(
        tmp_path: Path, properties: str) -> None:
    folder_with_shader(tmp_path)
    shlb = tmp_path / "e.shlb"
    shlb.write_text(f"Shader E {{ {properties} Method {{ color MainShader() {{ return "
                    f"vec4(1.0); }} }} }}\n")
    # The assembled shader declares no material block: nothing for an oracle to ask.
    glsl = wgshlb("glsl", str(shlb))
    assert glsl.returncode == 0 and "MaterialBlock" not in glsl.stdout
    result = wgshlb("layout", str(shlb), "--compare", "--json")
    assert result.returncode == 0, result.stderr
    (shader,) = json.loads(result.stdout)["shaders"]
    assert set(shader) == {"name", "block", "sizes", "members", "missing", "gl_400_core"}
    engine = ("wgshlb-std140", "wgshlb-std430", "wgshlb-scalar")
    oracles = ("glslang-vulkan", "naga", "gl-std140", "gl-shared", "gl-packed")
    assert shader["members"] == [] and shader["gl_400_core"] == {}
    assert shader["sizes"] == {**dict.fromkeys(engine, 0), **dict.fromkeys(oracles, None)}
    assert list(shader["missing"]) == list(oracles)
    assert all(r.startswith("not asked: no material block") and "syntax error" not in r
               for r in shader["missing"].values())
    text = wgshlb("layout", str(shlb), "--compare")
    assert text.returncode == 0 and text.stdout.splitlines()[0] == "E: no material block"
    assert "syntax error" not in text.stdout + text.stderr


# --------------------------------------------------------------------------- 7. reload


def test_reloading_a_deleted_shader_file_returns_its_diagnostic(tmp_path: Path) -> None:
    session = Session.open(scene(folder_with_shader(tmp_path)))
    shader = session.materials["m"].shader
    shlb = tmp_path / "mapped.shlb"
    shlb.unlink()
    result = session.reload(shlb)
    assert not result.ok
    assert [d.format().splitlines()[0] for d in result.diagnostics] == [
        f"{shlb}:1:1: error: cannot read file: {os.strerror(errno.ENOENT)}"]
    assert session.broken == {str(shlb): result.diagnostics}
    assert session.materials["m"].shader is shader  # the last good version draws on
    shlb.write_text(MAPPED.replace("rgb(1, 1, 1)", "rgb(0, 1, 0)"))
    assert session.reload(shlb).updated == ["Mapped"] and session.broken == {}


# --------------------------------------------------------------------------- 8. values


def test_a_scene_texture_value_given_as_an_array_is_refused_at_its_key(tmp_path: Path) -> None:
    path = scene(folder_with_shader(tmp_path), value="map = [[[1.0, 0.0, 0.0, 1.0]]]")
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"))
    assert_clean_failure(result)
    reason = ("a scene's texture is an image file (a path, or a table of file, filter, "
              "wrap, srgb, mipmaps); an array of pixels has none to save")
    assert errors(result) == [f"{path}:6:1: error: materials.m.map: {reason}"]
    # The Session takes texture values by the same rule.
    session = Session.open(scene(tmp_path))
    for array in ([[[1.0, 0.0, 0.0, 1.0]]], np.ones((2, 2, 4), np.float32)):
        with pytest.raises(MaterialValueError, match=re.escape(reason)):
            session.set_value("m", "map", array)


@pytest.mark.parametrize("value", ["1.0000001", "-1e-300", "1.5"])
def test_a_reflectivity_out_of_range_is_shown_as_written(tmp_path: Path, value: str) -> None:
    path = scene(folder_with_shader(tmp_path), value=f"trace = {{ reflectivity = {value} }}")
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"))
    assert_clean_failure(result)
    assert errors(result) == [f"{path}:6:1: error: materials.m.trace.reflectivity: must be "
                              f"within 0..1, got {float(value)!r}"]


# Every Session method that takes an actor's or a light's index.
INDEXED: dict[str, Callable[[Session, int], object]] = {
    "actor": lambda s, i: s.actor(i),
    "assign": lambda s, i: s.assign(i, "m"),
    "set_mesh": lambda s, i: s.set_mesh(i, "sphere"),
    "remove_actor": lambda s, i: s.remove_actor(i),
    "rename_actor": lambda s, i: s.rename_actor(i, "new"),
    "move_actor": lambda s, i: s.move_actor(i, position=(1.0, 2.0, 3.0)),
    "set_visible": lambda s, i: s.set_visible(i, False),
    "light": lambda s, i: s.light(i),
    "set_light": lambda s, i: s.set_light(i, range=2.0),
    "remove_light": lambda s, i: s.remove_light(i),
}


@pytest.mark.parametrize("method", sorted(INDEXED))
def test_every_index_method_refuses_negative_and_out_of_range_indices_alike(
        tmp_path: Path, method: str) -> None:
    path = scene(folder_with_shader(tmp_path))
    with path.open("a") as out:  # a second actor and two lights
        out.write('\n[[actors]]\nname = "two"\nmesh = "box"\nmaterial = "m"\n'
                  '\n[[lights]]\ntype = "point"\n\n[[lights]]\ntype = "point"\n')
    session = Session.open(path)
    what = "light" if "light" in method else "actor"
    count = len(session.scene.lights if what == "light" else session.actors)
    assert count == 2
    state = repr(session.scene)
    for index in (-1, -count, count, count + 3):
        with pytest.raises(SessionError) as refused:
            INDEXED[method](session, index)
        assert str(refused.value) == f"no {what} {index} (the scene has 2)"
        assert repr(session.scene) == state and session.undo_labels == []
    INDEXED[method](session, count - 1)  # the last one by its own index is fine
