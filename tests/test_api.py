"""The Python API a user can guess (README, "The Session"): `import wgshlb` is cheap,
`wgshlb.open` gives a Session that renders, saves the CLI's PNG byte for byte and closes
as a context manager; pyglm and numpy values go through the one value rule (a glm matrix
by its columns); `render --set` is checked like the scene file. The oracles: the CLI's
own PNG (another process), the scene file with the value edited, the same value given as
the list the README's rule describes, numpy float64 matrices, the picture's geometry."""

from __future__ import annotations

import gc
import math
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import require_adapter, shader_with
from PIL import Image
from pyglm import glm

import wgshlb
from wgshlb.gpu.gl import GlUnavailable, gl_context
from wgshlb.material import Material

ROOT = Path(__file__).resolve().parent.parent
SIZE = (80, 32)  # the test scenes' own `size`: small, so that every backend is quick


def wgshlb_cli(*args: str, timeout: float = 180) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "wgshlb", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def assert_clean_failure(result: subprocess.CompletedProcess[str], code: int) -> None:
    assert result.returncode == code, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr
    assert "internal error" not in result.stderr
    assert "wrote" not in result.stdout


def require_gl() -> None:
    try:
        gl_context()
    except GlUnavailable as error:
        pytest.skip(f"no OpenGL 4.5 through EGL here: {error}")


@pytest.fixture(scope="module")
def assets(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the shipped assets (links followed) whose demo scene is SIZE large."""
    require_adapter()
    copy = tmp_path_factory.mktemp("api") / "assets"
    shutil.copytree(ROOT / "assets", copy)
    demo = copy / "scenes/demo.toml"
    text, count = re.subn(r"(?m)^size = \[960, 400\]$", f"size = [{SIZE[0]}, {SIZE[1]}]",
                          demo.read_text())
    assert count == 1
    demo.write_text(text)
    return copy


@pytest.fixture
def demo(assets: Path) -> Path:
    return assets / "scenes/demo.toml"


# --------------------------------------------------------------------------- the package


def test_import_wgshlb_loads_neither_numpy_nor_wgpu() -> None:
    probe = ("import sys, wgshlb; print(sorted(m for m in ('numpy', 'wgpu', 'glm', "
             "'wgshlb.session') if m in sys.modules)); print(wgshlb.__version__)")
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                            timeout=60, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == ["[]", "0.1.0"]


def test_every_public_name_resolves() -> None:
    for name in wgshlb.__all__:
        assert getattr(wgshlb, name) is not None, name
    assert issubclass(wgshlb.SessionError, ValueError)
    assert sorted(dir(wgshlb)) == sorted(wgshlb.__all__)
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        wgshlb.Nope  # noqa: B018


def test_a_broken_scene_raises_diagnostics_at_its_line(tmp_path: Path) -> None:
    scene = tmp_path / "broken.toml"
    scene.write_text('size = [8, 8]\n\n[materials.m]\nshader = "Phong"\nShine = "x"\n')
    with pytest.raises(wgshlb.DiagnosticError) as raised:
        wgshlb.open(scene)
    text = "\n".join(d.format() for d in raised.value.diagnostics)
    assert f"{scene}:5:" in text and "materials.m.Shine" in text
    with pytest.raises(wgshlb.SessionError, match="not a folder"):
        wgshlb.open(scene, root=tmp_path / "nowhere")


# --------------------------------------------------------------------------- render


@pytest.mark.parametrize("options, flags", [
    ({}, []),
    ({"msaa": 4}, ["--msaa", "4"]),
    ({"binding": "per-material"}, ["--binding", "per-material"]),
    ({"backend": "gl"}, ["--backend", "gl"]),
    ({"raytrace": True, "bounces": 0}, ["--raytrace", "--bounces", "0"]),
], ids=["vulkan", "msaa4", "per-material", "gl", "raytrace"])
def test_save_writes_the_cli_png_byte_for_byte(demo: Path, tmp_path: Path, options: dict,
                                               flags: list[str]) -> None:
    if options.get("backend") == "gl":
        require_gl()
    cli_png = tmp_path / "cli.png"
    result = wgshlb_cli("render", str(demo), "-o", str(cli_png), *flags)
    assert result.returncode == 0, result.stderr
    with wgshlb.open(demo) as session:
        image = session.render(**options)  # the scene's own size, as the CLI's
    assert image.size == SIZE
    assert image.array.shape == (SIZE[1], SIZE[0], 4) and image.array.dtype == np.float32
    assert image.save(tmp_path / "api.png") == tmp_path / "api.png"
    assert (tmp_path / "api.png").read_bytes() == cli_png.read_bytes()
    assert (image.trace is not None) == bool(options.get("raytrace"))
    assert image.stats.actors_drawn == 3


def test_the_array_is_top_row_first(demo: Path, tmp_path: Path) -> None:
    """Aimed below the spheres (y = 0), the camera sees them in the upper half."""
    with wgshlb.open(demo) as session:
        session.set_camera(target=(0.0, -1.2, 0.0))
        image = session.render(size=(64, 64))
        background = np.asarray(session.scene.background, np.float32)
    drawn = np.abs(image.array - background).max(axis=2) > 1e-3
    rows = np.flatnonzero(drawn.any(axis=1))
    assert rows.size and rows.max() < 32, rows
    image.save(tmp_path / "up.png")
    png = np.asarray(Image.open(tmp_path / "up.png").convert("RGB"), np.int16)
    png_drawn = np.abs(png - np.round(background[:3] * 255)).max(axis=2) > 1
    assert np.flatnonzero(png_drawn.any(axis=1)).max() < 32


@pytest.mark.parametrize("options, message", [
    ({"bounces": 2}, "bounces applies only with raytrace=True, not with backend='vulkan'"),
    ({"shadows": False}, "shadows applies only with raytrace=True"),
    ({"gl_layout": "shared"}, "gl_layout applies only with backend='gl'"),
    ({"backend": "gl", "binding": "batched"}, "binding applies only with backend='vulkan'"),
    ({"raytrace": True, "gl_layout": "std140"}, "gl_layout applies only with backend='gl'"),
    ({"backend": "dx12"}, "backend is one of 'vulkan', 'gl', got 'dx12'"),
    ({"msaa": 2}, "msaa is one of 1, 4, got 2"),
    ({"backend": "gl", "msaa": 4}, "the gl backend renders without MSAA"),
    ({"raytrace": True, "backend": "gl"}, "it takes no backend 'gl'"),
    ({"raytrace": True, "bounces": -1}, "bounces is a whole number >= 0, got -1"),
    ({"binding": "nope"}, "binding is one of 'batched', 'per-material', got 'nope'"),
    ({"size": (0, 10)}, "size must be positive, got 0 x 10"),
    ({"size": "big"}, "size (W, H): expected a number, got 'big'"),
    ({"size": (1, 2, 3)}, "size (W, H): uvec2 takes 2 values"),
    ({"size": (100000, 8)}, "size 100000 x 8: "),
], ids=lambda value: str(value)[:40])
def test_render_options_that_do_nothing_or_cannot_be_are_refused(demo: Path, options: dict,
                                                                 message: str) -> None:
    with wgshlb.open(demo) as session, pytest.raises(wgshlb.SessionError) as raised:
        session.render(**options)
    assert message in str(raised.value)
    assert str(raised.value).startswith("render: ")


def test_size_takes_glm_and_numpy_and_defaults_to_the_scene(demo: Path) -> None:
    with wgshlb.open(demo) as session:
        assert session.render(size=glm.ivec2(24, 12)).size == (24, 12)
        assert session.render(size=np.array([20, 10])).size == (20, 10)
        assert session.render(size=16).size == (16, 16)
        assert session.render().size == SIZE


def _compile_workers() -> set[int]:
    """This process's children that run the compile worker."""
    found = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            command = (entry / "cmdline").read_bytes()
        except (OSError, IndexError, ValueError):
            continue
        if ppid == os.getpid() and b"compile_worker" in command:
            found.add(int(entry.name))
    return found


def _gone(pids: set[int], seconds: float = 10.0) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if not pids & _compile_workers():
            return True
        time.sleep(0.1)
    return False


def test_close_releases_the_renderers_once_and_for_all(demo: Path, assets: Path) -> None:
    # Under a root every shader goes through the worker (no proven shaders skip it).
    before = _compile_workers()
    with wgshlb.open(demo, root=assets) as session:
        session.render()
        workers = _compile_workers() - before
        assert workers, "the rasterizer's compile worker should be running"
    assert _gone(workers)
    session.close()  # again: nothing happens
    with pytest.raises(wgshlb.SessionError, match="this session was closed"):
        session.render()
    session.set_value("phong", "Shine", 10.0)  # the scene stays usable
    assert session.undo()


def test_a_session_never_closed_releases_them_when_collected(demo: Path, assets: Path) -> None:
    before = _compile_workers()
    session = wgshlb.open(demo, root=assets)
    session.render()
    workers = _compile_workers() - before
    assert workers
    del session
    gc.collect()
    assert _gone(workers)


# --------------------------------------------------------------------------- values


def _rotation_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], np.float64)


def test_a_glm_matrix_goes_in_by_its_columns() -> None:
    """A non-symmetric transform made by glm, against numpy float64's T @ R @ S: numpy
    reads glm's matrix row first; the block stores its columns (translation in column
    3), as the same value's columns given as nested lists (the README's rule) do."""
    transform = glm.translate(glm.vec3(1, 2, 3)) @ glm.rotate(0.5, glm.vec3(0, 0, 1)) \
        @ glm.scale(glm.vec3(2, 3, 4))
    reference = np.eye(4)
    reference[:3, 3] = (1, 2, 3)
    reference = reference @ _rotation_z(0.5) @ np.diag([2.0, 3.0, 4.0, 1.0])
    assert np.allclose(np.asarray(transform), reference, atol=1e-6)
    material = Material(shader_with("mat4 xform mat3 basis"))
    material["xform"] = transform
    material["basis"] = glm.mat3(transform)
    stored = material["xform"]  # [column][row], as the uniform block holds it
    assert np.allclose(stored.T, reference, atol=1e-6)
    assert np.allclose(stored[3][:3], (1, 2, 3))
    assert np.allclose(material["basis"].T, reference[:3, :3], atol=1e-6)
    bytes_from_glm = material.buffer.tobytes()
    material.update({"xform": reference.T.tolist(), "basis": reference[:3, :3].T.tolist()})
    assert np.allclose(np.frombuffer(material.buffer.tobytes(), np.float32),
                       np.frombuffer(bytes_from_glm, np.float32), atol=1e-6)
    material["basis"] = np.asarray(glm.mat3(transform)).T  # numpy: first index a column
    assert np.allclose(material["basis"].T, reference[:3, :3], atol=1e-6)


def test_glm_and_numpy_vectors_in_every_session_edit(demo: Path) -> None:
    with wgshlb.open(demo) as session:
        session.move_actor("toon sphere", position=glm.vec3(1, 2, 3),
                           rotation=np.array([0, 90, 0]), scale=glm.vec3(2))
        drawn = session.actor("toon sphere")
        assert (drawn.position, drawn.rotation, drawn.scale) == \
            ((1.0, 2.0, 3.0), (0.0, 90.0, 0.0), (2.0, 2.0, 2.0))
        session.set_camera(position=glm.vec3(0, 2, 9), up=np.array([0.0, 1.0, 0.0]))
        assert session.scene.camera.position == (0.0, 2.0, 9.0)
        session.set_light(0, color=glm.vec3(0.5, 0.25, 0.5), position=np.float32([1, 2, 3]))
        assert session.scene.lights[0].color == (0.5, 0.25, 0.5, 1.0)
        assert session.scene.lights[0].position == (1.0, 2.0, 3.0)
        session.set_value("phong", "Diffuse", glm.vec4(0.25, 0.5, 0.75, 1.0))
        from_glm = session.material("phong")["Diffuse"].copy()
        session.set_value("phong", "Diffuse", [0.25, 0.5, 0.75, 1.0])
        assert np.array_equal(session.material("phong")["Diffuse"], from_glm)
        actor = session.add_actor("glm box", "box", "phong", position=glm.vec3(0, -1, 0))
        assert actor.position == (0.0, -1.0, 0.0)
        with pytest.raises(wgshlb.SessionError, match="rotation: a quaternion is not"):
            session.move_actor("glm box", rotation=glm.quat())
        with pytest.raises(wgshlb.SessionError, match="camera.up: vec3 takes 3 values"):
            session.set_camera(up=glm.vec2(0, 1))
        with pytest.raises(wgshlb.MaterialValueError, match="Diffuse"):
            session.set_value("phong", "Diffuse", glm.vec4(2, 0, 0, 1))


def test_set_values_checks_a_material_as_the_scene_file_does(demo: Path) -> None:
    with wgshlb.open(demo) as session:
        toon = session.material("toon")
        before = toon.buffer.tobytes()
        with pytest.raises(wgshlb.MaterialValuesError, match="partialIntensity"):
            session.set_values("toon", {"fullIntensity": 0.2})
        assert toon.buffer.tobytes() == before
        session.set_values("toon", {"fullIntensity": 0.2, "partialIntensity": 0.1})
        assert math.isclose(float(toon["fullIntensity"]), 0.2, rel_tol=1e-6)
        assert session.undo_labels[-1] == "set toon.fullIntensity, partialIntensity"
        assert session.undo() and toon.buffer.tobytes() == before


# --------------------------------------------------------------------------- render --set


def test_set_renders_what_the_edited_scene_file_renders(demo: Path, tmp_path: Path) -> None:
    edited = demo.with_name("edited.toml")
    text = demo.read_text().replace("Diffuse = [0.8, 0.2, 0.2, 1.0]",
                                    "Diffuse = [0.2, 0.8, 0.2, 1]")
    text = text.replace('shader = "Toon"\n', 'shader = "Toon"\nfullIntensity = 0.4\n'
                        'partialIntensity = 0.2\n')
    edited.write_text(text)
    from_file = wgshlb_cli("render", str(edited), "-o", str(tmp_path / "file.png"))
    assert from_file.returncode == 0, from_file.stderr
    from_set = wgshlb_cli("render", str(demo), "-o", str(tmp_path / "set.png"),
                          "--set", "phong.Diffuse=[0.2, 0.8, 0.2, 1]",
                          "--set", "toon.fullIntensity=0.4", "--set", "toon.partialIntensity=0.2")
    assert from_set.returncode == 0, from_set.stderr
    assert (tmp_path / "set.png").read_bytes() == (tmp_path / "file.png").read_bytes()
    plain = wgshlb_cli("render", str(demo), "-o", str(tmp_path / "plain.png"))
    assert plain.returncode == 0, plain.stderr
    assert (tmp_path / "plain.png").read_bytes() != (tmp_path / "set.png").read_bytes()


@pytest.mark.parametrize("sets, message", [
    (["phong.Diffuse=[2,0,0,1]"],
     "--set phong.Diffuse=[2,0,0,1]: materials.phong.Diffuse: must be within 0..1"),
    (["phong.Nope=1"], "--set phong.Nope=1: materials.phong.Nope: shader 'Phong' has no "
                       "property 'Nope'"),
    (["nope.Shine=1"], "--set nope.Shine=1: no material 'nope' (the scene has: phong, "
                       "orennayar, toon)"),
    (["toon.fullIntensity=0.2"], "--set toon.fullIntensity=0.2: materials.toon."
                                 "fullIntensity: puts 'partialIntensity' (0.5) outside"),
    (['phong.Shine="40"'], "materials.phong.Shine: expected a number, got '40'"),
    (["phong.Shine=1", "phong.Shine=2"], "--set phong.Shine=2: phong.Shine is set twice"),
    (["phong.Shine=1e39"], "materials.phong.Shine: 1e+39 is beyond float32's range"),
    (["phong"], "argument --set: 'phong': expected MATERIAL.PROPERTY=VALUE"),
    (["phong.Shine"], "argument --set: 'phong.Shine': expected MATERIAL.PROPERTY=VALUE"),
    (["phong.Diffuse=[1,"], "argument --set: 'phong.Diffuse=[1,': '[1,' is not one TOML "
                            "value"),
    (["phong.Shine=1\nx = 2"], "is not one TOML value"),
    (["phong.Shine=1\n[tables]"], "is not one TOML value"),
], ids=lambda value: str(value)[:40])
def test_set_refusals_are_usage_errors_naming_the_set(demo: Path, tmp_path: Path,
                                                      sets: list[str], message: str) -> None:
    flags = [part for text in sets for part in ("--set", text)]
    result = wgshlb_cli("render", str(demo), "-o", str(tmp_path / "out.png"), *flags)
    assert_clean_failure(result, 2)
    assert message in result.stderr
    assert not (tmp_path / "out.png").exists()


def test_compare_takes_set_too(demo: Path) -> None:
    result = wgshlb_cli("compare", str(demo), "--set", "phong.Nope=1")
    assert_clean_failure(result, 2)
    assert "--set phong.Nope=1: materials.phong.Nope: shader 'Phong' has no property" \
        in result.stderr


# --------------------------------------------------------------------------- the README


def _readme_session_examples() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("\n## The Session\n"):]
    section = section[:section.index("\n## ", 1)]
    return re.findall(r"```python\n(.*?)```", section, re.S)


def test_the_readme_session_examples_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    require_adapter()
    require_gl()
    examples = _readme_session_examples()
    assert len(examples) >= 2
    shutil.copytree(ROOT / "assets", tmp_path / "assets")
    monkeypatch.chdir(tmp_path)
    for number, code in enumerate(examples):
        exec(compile(code, f"README.md, The Session, example {number + 1}", "exec"), {})
    printed = capsys.readouterr().out
    assert "(200, 480, 4) float32" in printed
    for name in ("demo.png", "demo-traced.png"):
        assert Image.open(name).size == (480, 200)
    sweep = [np.asarray(Image.open(f"shine-{shine}.png")) for shine in (5, 20, 80)]
    assert all(picture.shape == (100, 240, 4) for picture in sweep)
    assert not np.array_equal(sweep[0], sweep[2])  # the value moved the highlight
