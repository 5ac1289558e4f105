"""Texture properties from the .shlb file to the scene file: the language (defaults, every
error at its line), layouts and GLSL per target (glslang, naga's errors on the user's
line), the Material API's one rule for texture values, scene overrides with their errors
at the scene's line, and saving them through a Session."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from conftest import MAIN, ROOT, require_adapter
from PIL import Image as PilImage

from wgshlb.diagnostics import DiagnosticError, SourceFile
from wgshlb.glsl.assemble import assemble_fragment
from wgshlb.glsl.compile import IsolatedCompiler
from wgshlb.glsl.targets import GL, VULKAN
from wgshlb.language.cache import ParseCache
from wgshlb.language.library import load_library, parse_source
from wgshlb.language.model import Shader
from wgshlb.language.printer import format_shader
from wgshlb.material import Material, MaterialValueError, MaterialValuesError
from wgshlb.session import Session
from wgshlb.texture.texture import Sampling, Texture

SAMPLING_MAIN = ("Method { color MainShader() { return texture(material.map, gTexCoord); } }")


def parse(text: str, path: str = "t.shlb") -> tuple[list[Shader], list[str]]:
    shaders, diagnostics = parse_source(SourceFile(path, text))
    return shaders, [d.format().splitlines()[0] for d in diagnostics]


def one(properties: str, method: str = SAMPLING_MAIN, path: str = "t.shlb") -> Shader:
    shaders, errors = parse(f"Shader T {{ Property {{ {properties} }} {method} }}", path)
    assert not errors, errors
    return shaders[0]


def wgshlb(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "wgshlb", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def write_png(path: Path, pixels: np.ndarray) -> Path:
    PilImage.fromarray(pixels).save(path)
    return path


def red_png(path: Path) -> Path:
    return write_png(path, np.tile(np.array([255, 0, 0, 255], np.uint8), (2, 2, 1)))


# --- the language ---


def test_defaults_file_color_and_omitted() -> None:
    shader = one('sampler2D map {"textures/a.png"} sampler2D mask {rgba(1, 0.5, 0, 0.25)} '
                 "float f {2} sampler2D plain sampler2D tint {rgb(0, 1, 0)}")
    assert [(t.name, t.file, t.color) for t in shader.textures] == [
        ("map", "textures/a.png", (1.0, 1.0, 1.0, 1.0)),
        ("mask", None, (1.0, 0.5, 0.0, 0.25)),
        ("plain", None, (1.0, 1.0, 1.0, 1.0)),
        ("tint", None, (0.0, 1.0, 0.0, 1.0)),
    ]
    assert [p.name for p in shader.properties] == ["f"]  # textures are not in the block
    assert [p.name for p in shader.declarations()] == ["map", "mask", "f", "plain", "tint"]


ERRORS = [  # (properties, where the error points: the text there, message)
    ("sampler2D a[2]", "[2]", "a sampler2D property cannot be an array"),
    ('sampler2D a {"x.png"} (0, 1)', "(0, 1)", "sampler2D 'a' takes no range"),
    ('sampler2D a {"x.png", 1}', "{", "the default of 'a' is one image file, or a color"),
    ("sampler2D a {rgb(2, 0, 0)}", "{", "the color of texture 'a' (2) is outside 0..1"),
    ('sampler2D a {""}', '""', "an empty image file name"),
    ("sampler2D a {}", "{", "empty default for sampler2D 'a'"),
    ("sampler2D a float b {a}", "a}", "'a' is a texture: it has no value to use in an "
                                      "expression"),
    ('float b {"x.png"}', '"x.png"', "a string can only be the image file of a texture "
                                     "property (sampler2D)"),
    ("sampler2D a float b (0, a)", "a)", "'a' is a texture: it has no value to use in an "
                                         "expression"),
]


@pytest.mark.parametrize(("properties", "anchor", "message"), ERRORS)
def test_texture_property_errors_at_their_line(properties: str, anchor: str,
                                               message: str) -> None:
    text = f"Shader T {{ Property {{ {properties} }} {MAIN} }}"
    col = text.index(properties) + properties.index(anchor) + 1
    _, errors = parse(text)
    assert errors == [f"t.shlb:1:{col}: error: {message}"]


def test_a_texture_outside_a_sampling_call_is_an_error_at_its_use() -> None:
    text = ("Shader T {\n  Property { sampler2D map }\n  Method {\n    color MainShader() {\n"
            "      vec4 c = texture(material.map, gTexCoord);\n"
            "      vec4 d = material.map;\n"
            "      return c + textureLod( material . map, gTexCoord, 0.0);\n    }\n  }\n}\n")
    _, errors = parse(text)
    assert errors == ["t.shlb:6:16: error: texture 'map' can only be sampled: pass it as the "
                      "first argument of texture(), textureLod(), textureSize() or another "
                      "sampling function"]


def test_texture_shaders_print_back_and_come_back_from_the_cache(tmp_path: Path) -> None:
    source = tmp_path / "t.shlb"
    source.write_text('Shader T {\n Property {\n  float f {1}\n  sampler2D map {"a.png"}\n'
                      '  sampler2D mask {rgba(1, 1, 1, 0.5)}\n }\n ' + SAMPLING_MAIN + "\n}\n")
    first = load_library([source], ParseCache(tmp_path / "cache")).shaders["T"]
    again = load_library([source], ParseCache(tmp_path / "cache")).shaders["T"]
    assert again.textures == first.textures and again.properties == first.properties
    printed = format_shader(first)
    assert 'sampler2D map {"a.png"}' in printed and "sampler2D mask {rgba(1, 1, 1, 0.5)}" in printed
    (reparsed,), errors = parse(printed)
    assert not errors
    assert [(t.name, t.file, t.color) for t in reparsed.textures] == \
        [(t.name, t.file, t.color) for t in first.textures]
    assert [p.name for p in reparsed.declarations()] == ["f", "map", "mask"]


# --- layouts and GLSL per target ---


def test_layout_lists_textures_as_bindings_beside_the_block() -> None:
    result = wgshlb("layout", "assets/shaders/textured_phong.shlb", "--json")
    assert result.returncode == 0, result.stderr
    (shader,) = json.loads(result.stdout)["shaders"]
    assert "albedoMap" not in [m["name"] for m in shader["members"]]
    assert shader["textures"] == [{"name": "albedoMap", "type": "sampler2D", "group": 1,
                                   "binding": 1, "sampler_binding": 2,
                                   "default": "../textures/brick.png"}]
    gl = json.loads(wgshlb("layout", "assets/shaders/textured_phong.shlb", "--json",
                           "--target", "gl").stdout)["shaders"][0]["textures"]
    assert [(t["group"], t["binding"], t["sampler_binding"]) for t in gl] == [(None, 0, None)]
    # Without texture properties the JSON is as before: no "textures" key.
    plain = json.loads(wgshlb("layout", "assets/shaders/phong.shlb", "--json").stdout)
    assert set(plain["shaders"][0]) == {"name", "rules", "size", "members"}
    table = wgshlb("layout", "assets/shaders/textured_phong.shlb").stdout
    assert "albedoMap  sampler2D  1      1        2" in table


def test_each_target_declares_and_samples_its_way() -> None:
    shader = one("sampler2D map sampler2D mask float f",
                 "Method { color MainShader() { return texture(material.map, gTexCoord) * "
                 "texture(material.mask, gTexCoord) * material.f; } }")
    vulkan = assemble_fragment(shader, VULKAN).glsl
    assert "layout(set = 1, binding = 3) uniform texture2D wgshlb_texture_mask;" in vulkan
    assert "layout(set = 1, binding = 4) uniform sampler wgshlb_sampler_mask;" in vulkan
    assert "texture(sampler2D(wgshlb_texture_map, wgshlb_sampler_map), gTexCoord)" in vulkan
    gl = assemble_fragment(shader, GL).glsl
    assert "layout(binding = 1) uniform sampler2D wgshlb_texture_mask;" in gl
    assert "texture(wgshlb_texture_map, gTexCoord)" in gl
    assert "layout(location = 3) in vec2 gTexCoord;" in gl and "gTexCoord;" in vulkan


def test_the_gl_target_compiles_textures_with_glslang() -> None:
    result = wgshlb("check", "--target", "gl", "assets/shaders/textured_phong.shlb")
    if "glslangValidator" in result.stderr:
        print("\nskipped: glslangValidator not found: install glslang-tools")
        pytest.skip("glslangValidator not found: install glslang-tools")
    assert result.returncode == 0, result.stderr


@pytest.fixture(scope="module")
def compiler() -> Iterator[IsolatedCompiler]:
    require_adapter()
    with IsolatedCompiler() as isolated:
        yield isolated


def test_naga_errors_in_sampling_code_stay_on_the_users_line(
        compiler: IsolatedCompiler) -> None:
    text = ("Shader T {\n  Property { sampler2D map }\n  Method {\n    color MainShader() {\n"
            "      return texture(material.map, 1.0, 2.0, 3.0);\n    }\n  }\n}\n")
    (shader,), errors = parse(text)
    assert not errors
    diagnostics = compiler.compile(assemble_fragment(shader))
    assert [d.line for d in diagnostics] == [5], [d.format() for d in diagnostics]


def test_more_textures_than_a_target_takes_is_an_error_at_the_first_too_many() -> None:
    properties = " ".join(f"sampler2D t{i}" for i in range(17))
    shader = one(properties, MAIN)
    (problem,) = VULKAN.check(shader)
    assert problem.message == "'T' has 17 texture properties; a material takes at most 16 " \
                              "(target vulkan)"
    assert shader.source.text[shader.source.offset_of(problem.line, problem.col):].startswith("t16")


# --- the Material API ---


def test_the_material_api_takes_paths_tables_arrays_and_textures(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    red_png(tmp_path / "red.png")
    monkeypatch.chdir(tmp_path)
    material = Material(one("sampler2D map"))
    default = material["map"]
    assert isinstance(default, Texture) and default.image.pixels.tolist() == [[[255] * 4]]
    assert not default.srgb and default.file is None  # a solid color is linear
    material["map"] = "red.png"  # relative to the working folder
    texture = material["map"]
    assert texture.srgb and texture.sampling == Sampling() and texture.path == tmp_path / "red.png"
    material["map"] = {"filter": "nearest", "wrap": "mirror"}  # keys not given are kept
    assert material["map"].sampling == Sampling("nearest", "mirror", True)
    assert material["map"].image is texture.image
    material["map"] = {"file": "red.png", "srgb": False, "mipmaps": False}
    assert (material["map"].srgb, material["map"].sampling.mipmaps) == (False, False)
    material["map"] = np.zeros((2, 3), np.float32)  # a gray array: linear
    assert material["map"].image.pixels.shape == (2, 3, 4) and not material["map"].srgb
    version = material.version
    material["map"] = texture
    assert material["map"] == texture and material.version == version + 1


REFUSED = [
    ("missing.png", "cannot read image missing.png"),
    ("notes.png", "missing.png"),  # replaced below: a text file named .png
    ({"file": "red.png", "sharpness": 2}, "unknown key 'sharpness' (known: file, filter, wrap, "
                                         "srgb, mipmaps)"),
    ({"filter": "cubic"}, "filter: expected one of linear, nearest, got 'cubic'"),
    ({"wrap": "border"}, "wrap: expected one of repeat, clamp, mirror, got 'border'"),
    ({"srgb": 1}, "srgb: expected true or false, got 1"),
    (3.5, "a texture takes an image path, a table of file, filter, wrap, srgb, mipmaps or an "
          "array of pixels, not float"),
    ("", "expected an image path, got an empty string"),
]


@pytest.mark.parametrize(("value", "message"), REFUSED)
def test_refused_texture_values_change_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                               value: object, message: str) -> None:
    red_png(tmp_path / "red.png")
    (tmp_path / "notes.png").write_text("not an image\n")
    monkeypatch.chdir(tmp_path)
    material = Material(one("sampler2D map"))
    before, version = material["map"], material.version
    if value == "notes.png":
        message = "cannot read image notes.png: not an image"
    with pytest.raises(MaterialValueError) as raised:
        material["map"] = value
    assert raised.value.name == "map" and message in str(raised.value)
    assert material["map"] is before and material.version == version


def test_an_image_larger_than_the_device_allows_is_refused(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    PilImage.new("RGB", (9000, 1)).save(tmp_path / "wide.png")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(MaterialValueError, match="9000 x 1 pixels is larger than the device "
                                                 "allows"):
        Material(one("sampler2D map"))["map"] = "wide.png"


def test_update_checks_textures_with_the_values(tmp_path: Path) -> None:
    material = Material(one("sampler2D map float f (0, 1)"))
    with pytest.raises(MaterialValuesError) as raised:
        material.update({"map": {"wrap": "sideways"}, "f": 2.0})
    assert sorted(raised.value.errors) == ["f", "map"]
    assert material["map"].sampling == Sampling()


def test_switching_shaders_keeps_parks_and_brings_back_textures() -> None:
    material = Material(one("sampler2D map sampler2D mask"))
    material["map"] = np.full((1, 1, 4), 10, np.uint8)
    chosen = material["map"]
    without = one("float f", MAIN)
    switch = material.switch_shader(without)
    assert ("map", "sampler2D") in switch.parked and not material.textures
    back = material.switch_shader(one("sampler2D map float f"))
    assert back.restored == ("map",) and back.kept == ("f",)
    assert material["map"] == chosen
    state = material.snapshot()
    material["map"] = np.full((1, 1, 4), 99, np.uint8)
    material.restore(state)
    assert material["map"] == chosen and material.snapshot() == state


def test_a_missing_default_image_refuses_the_material(tmp_path: Path) -> None:
    shader = one('sampler2D map {"gone.png"}', path=str(tmp_path / "t.shlb"))
    with pytest.raises(MaterialValueError, match="cannot read image gone.png"):
        Material(shader)


# --- scene files ---


def textured_scene(folder: Path, material: str, shader: str = 'sampler2D map {"red.png"}',
                   method: str = SAMPLING_MAIN) -> Path:
    """A scene of one box with material `m` (its scene lines `material`, from line 6)
    on shader T (its property `shader` at line 5 of shaders/t.shlb)."""
    (folder / "shaders").mkdir(exist_ok=True)
    (folder / "shaders" / "t.shlb").write_text(
        f"Shader T\n{{\n    Property\n    {{\n        {shader}\n    }}\n    {method}\n}}\n")
    red_png(folder / "shaders" / "red.png")
    red_png(folder / "red.png")
    path = folder / "scene.toml"
    path.write_text('shaders = ["shaders"]\nsize = [8, 8]\n\n[materials.m]\nshader = "T"\n'
                    f"{material}\n\n[[actors]]\nmesh = \"box\"\nmaterial = \"m\"\n")
    return path


def test_scene_overrides_take_paths_and_tables_relative_to_the_scene(tmp_path: Path) -> None:
    path = textured_scene(tmp_path, 'map = { file = "red.png", filter = "nearest", '
                                    'wrap = "clamp", srgb = false }')
    session = Session.open(path)
    texture = session.materials["m"]["map"]
    assert (texture.path, texture.srgb, texture.sampling) == \
        (tmp_path / "red.png", False, Sampling("nearest", "clamp", True))


SCENE_ERRORS = [
    ('map = "gone.png"', 6, "materials.m.map: cannot read image gone.png"),
    ('map = { file = "red.png", blur = 1 }', 6, "materials.m.map: unknown key 'blur'"),
    ('map = { filter = "linear-ish" }', 6, "materials.m.map: filter: expected one of linear, "
                                          "nearest"),
    ("map = 4", 6, "materials.m.map: a texture takes an image path"),
]


@pytest.mark.parametrize(("line", "at", "message"), SCENE_ERRORS)
def test_scene_texture_errors_at_the_scene_line(tmp_path: Path, line: str, at: int,
                                                message: str) -> None:
    path = textured_scene(tmp_path, line)
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"))
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert result.stderr.startswith(f"{path}:{at}:1: error: {message}"), result.stderr


def test_a_shaders_missing_default_image_is_an_error_at_its_shlb_line(tmp_path: Path) -> None:
    path = textured_scene(tmp_path, "", shader='sampler2D map {"nowhere.png"}')
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"))
    assert result.returncode == 1 and "Traceback" not in result.stderr
    shlb = tmp_path / "shaders" / "t.shlb"
    assert result.stderr.startswith(f"{shlb}:5:9: error: texture 'map': cannot read image "
                                    "nowhere.png"), result.stderr
    check = wgshlb("check", str(shlb))
    assert check.returncode == 1 and "5:9: error: texture 'map'" in check.stderr


def test_root_confines_texture_files(tmp_path: Path) -> None:
    inside = tmp_path / "inside"
    inside.mkdir()
    path = textured_scene(inside, 'map = "../outside.png"')
    red_png(tmp_path / "outside.png")
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"), "--root", str(inside))
    assert result.returncode == 1
    assert "materials.m.map: ../outside.png is outside the --root folder" in result.stderr


def test_the_session_saves_textures_relative_to_the_scene(tmp_path: Path) -> None:
    path = textured_scene(tmp_path, "")
    session = Session.open(path)
    session.set_value("m", "map", {"file": "red.png", "wrap": "mirror"})
    session.save()
    saved = tomllib.loads(path.read_text())["materials"]["m"]
    assert saved["map"] == {"file": "red.png", "wrap": "mirror"}
    assert Session.open(path).materials["m"]["map"] == session.materials["m"]["map"]
    moved = tmp_path / "elsewhere" / "scene.toml"
    moved.parent.mkdir()
    session.save(moved)
    assert tomllib.loads(moved.read_text())["materials"]["m"]["map"]["file"] == "../red.png"
    assert Session.open(moved).materials["m"]["map"] == session.materials["m"]["map"]
    session.undo()  # the undone value was relative to the old folder: it is rebased too
    session.redo()
    session.save()
    assert tomllib.loads(moved.read_text())["materials"]["m"]["map"]["file"] == "../red.png"
    with pytest.raises(MaterialValueError, match="has none to save"):
        session.set_value("m", "map", np.zeros((2, 2, 4), np.uint8))


def test_the_shipped_textured_scene_renders(tmp_path: Path) -> None:
    require_adapter()
    out = tmp_path / "textured.png"
    result = wgshlb("render", "assets/scenes/textured.toml", "-o", str(out), "--check-nan",
                    "--size", "160", "90")
    assert result.returncode == 0, result.stderr
    image = np.asarray(PilImage.open(out))
    # The brick map's two colors: reddish bricks and light mortar are both on screen.
    lit = image[..., :3].astype(int)
    assert ((lit[..., 0] > lit[..., 1] + 40) & (lit[..., 0] > 60)).sum() > 500
    assert ((lit.min(axis=-1) > 90) & (np.ptp(lit, axis=-1) < 40)).sum() > 20


def test_check_nan_finds_a_texture_made_nan(tmp_path: Path) -> None:
    require_adapter()
    # sqrt of a negative number is NaN: where the red texel's green is 0, sqrt(-1).
    method = ("Method { color MainShader() { vec4 c = texture(material.map, gTexCoord); "
              "return vec4(sqrt(c.g - 1.0)); } }")
    path = textured_scene(tmp_path, "", method=method)
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"), "--check-nan")
    assert result.returncode == 1
    assert "material 'm' (shader T)" in result.stderr and "NaN or Inf" in result.stderr


def test_a_diagnostic_error_is_raised_by_render_for_a_bad_texture(tmp_path: Path) -> None:
    path = textured_scene(tmp_path, 'map = "gone.png"')
    with pytest.raises(DiagnosticError) as raised:
        Session.open(path)
    (diagnostic,) = raised.value.diagnostics
    assert (diagnostic.line, diagnostic.message.split(":")[0]) == (6, "materials.m.map")


def test_an_obj_without_texture_coordinates_renders_with_a_warning(tmp_path: Path) -> None:
    require_adapter()
    (tmp_path / "tri.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    path = textured_scene(tmp_path, "")
    text = path.read_text().replace('mesh = "box"', 'mesh = "tri.obj"')
    path.write_text(text + '\n[[actors]]\nmesh = "tri.obj"\nmaterial = "m"\n')
    result = wgshlb("render", str(path), "-o", str(tmp_path / "out.png"))
    assert result.returncode == 0, result.stderr
    line = text.splitlines().index('mesh = "tri.obj"') + 1
    # Once for the file, at the first actor that loads it.
    assert result.stderr.splitlines()[0] == (
        f"{path}:{line}:1: warning: actors[0].mesh: OBJ file {(tmp_path / 'tri.obj').resolve()} "
        "has no texture coordinates (vt); they are all 0")
    assert result.stderr.count("warning:") == 1


def test_a_reload_with_a_missing_default_image_keeps_the_last_good_version(
        tmp_path: Path) -> None:
    path = textured_scene(tmp_path, 'map = { file = "red.png", filter = "nearest" }')
    session = Session.open(path)
    material = session.materials["m"]
    chosen, shader = material["map"], material.shader
    shlb = tmp_path / "shaders" / "t.shlb"
    shlb.write_text(shlb.read_text().replace('{"red.png"}', '{"gone.png"} float gain {2}'))
    result = session.reload(shlb)
    assert not result.ok
    assert [(d.line, d.col) for d in result.diagnostics] == [(5, 9)]
    assert "cannot read image gone.png" in result.diagnostics[0].message
    assert material.shader is shader and material["map"] == chosen
    red_png(tmp_path / "shaders" / "gone.png")
    result = session.reload(shlb)
    assert result.ok and material.shader is not shader
    assert material["map"] == chosen and material["gain"] == 2.0  # the scene's texture kept
