"""The editor driven like a user drives it, with no display: the same Editor on
rendercanvas's offscreen canvas, input fed through imgui's io one transition a frame.
Each step is checked in the material's bytes (the Session) and in the viewport's pixels
(read back from the texture imgui shows). One test opens the real glfw window under
Xvfb (`wgshlb edit --screenshot`)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, require_adapter
from PIL import Image as PilImage

from wgshlb.diagnostics import SourceFile
from wgshlb.editor.widgets import widget_for
from wgshlb.language.library import parse_source
from wgshlb.material import Material
from wgshlb.render.targets import read_image
from wgshlb.session import Session

imgui = pytest.importorskip("imgui_bundle", reason="the editor's imgui-bundle is not "
                                                    "installed").imgui

FLAT = """Shader Flat
{
    Property
    {
        color Base {rgb(0.8, 0.2, 0.2)}
        float gain {1} (0, 1)
        bool invert
    }
    Method
    {
        color MainShader()
        {
            vec3 c = material.Base.rgb * material.gain;
            return vec4(material.invert ? vec3(1.0) - c : c, 1.0);
        }
    }
}

Shader Other
{
    Property
    {
        color Base {rgb(0.1, 0.9, 0.1)}
        float gain {0.5} (0, 1)
    }
    Method { color MainShader() { return vec4(material.Base.rgb * material.gain, 1.0); } }
}
"""
SCENE = """shaders = ["shaders"]
background = [0.0, 0.0, 0.0, 1.0]

[camera]
projection = "parallel"
height = 3.0
position = [0.0, 0.0, 5.0]

[materials.red]
shader = "Flat"

[materials.green]
shader = "Flat"
Base = [0.1, 0.7, 0.2, 1.0]

[[actors]]
name = "left box"
mesh = "box"
material = "red"
position = [-1.3, 0.0, 0.0]
scale = [0.5, 0.5, 0.5]

[[actors]]
name = "right box"
mesh = "box"
material = "green"
position = [1.3, 0.0, 0.0]
scale = [0.5, 0.5, 0.5]
"""
WINDOW = (1100, 700)


def write_scene(folder: Path) -> Path:
    (folder / "shaders").mkdir()
    (folder / "shaders" / "flat.shlb").write_text(FLAT)
    path = folder / "scene.toml"
    path.write_text(SCENE)
    return path


class Driver:
    """A user at the offscreen editor: each input transition, then a frame."""

    def __init__(self, editor: object) -> None:
        self.editor = editor
        self.io = imgui.get_io()

    def frame(self, count: int = 1) -> None:
        for _ in range(count):
            self.editor.changed()
            self.editor.canvas.draw()

    def center(self, key: str, fraction: float = 0.5) -> tuple[float, float]:
        x0, y0, x1, y1 = self.editor.state.rects[key]
        return x0 + (x1 - x0) * fraction, (y0 + y1) / 2

    def move(self, x: float, y: float) -> None:
        self.io.add_mouse_pos_event(x, y)
        self.frame()

    def click(self, x: float, y: float, button: int = 0) -> None:
        self.move(x, y)
        self.io.add_mouse_button_event(button, True)
        self.frame()
        self.io.add_mouse_button_event(button, False)
        self.frame()

    def click_on(self, key: str, fraction: float = 0.5) -> None:
        self.click(*self.center(key, fraction))

    def drag(self, start: tuple[float, float], end: tuple[float, float],
             steps: int = 6) -> None:
        self.move(*start)
        self.io.add_mouse_button_event(0, True)
        self.frame()
        for step in range(1, steps + 1):
            t = step / steps
            self.move(start[0] + (end[0] - start[0]) * t, start[1] + (end[1] - start[1]) * t)
        self.io.add_mouse_button_event(0, False)
        self.frame(2)

    def chord(self, *keys: object) -> None:
        for key in keys:
            self.io.add_key_event(key, True)
            self.frame()
        for key in reversed(keys):
            self.io.add_key_event(key, False)
            self.frame()

    def like_a_window(self, until: Callable[[], bool], seconds: float = 30.0) -> bool:
        """Run as the window's loop does: poll the files on a timer, draw only when the
        editor asked for a frame; stop once `until()` holds (True) or time is up."""
        deadline = time.perf_counter() + seconds
        seen = self.editor.frames_requested
        while time.perf_counter() < deadline:
            if until():
                return True
            self.editor.poll_files()
            if self.editor.frames_requested != seen:
                seen = self.editor.frames_requested
                self.editor.canvas.draw()
            else:
                time.sleep(0.01)
        return until()

    def viewport(self) -> np.ndarray:
        """The viewport's pixels, as imgui shows them."""
        target = self.editor.viewport.target
        return read_image(self.editor.renderer.device, target.image)

    def color_of(self, actor: str) -> np.ndarray:
        """The viewport's color at the middle of an actor's box (found by its position)."""
        image = self.viewport()
        height, width = image.shape[:2]
        x = -1.3 if actor == "left box" else 1.3
        # As the viewport frames it: fitted to the panel (issue 20).
        camera = self.editor.viewport.camera(self.editor.session.scene)
        scale = height / camera.height
        column = int(width / 2 + (x - camera.position[0]) * scale)
        return image[height // 2, column, :3]


@pytest.fixture
def ui(tmp_path: Path) -> Iterator[Driver]:
    require_adapter()
    from rendercanvas.offscreen import RenderCanvas

    from wgshlb.editor.app import Editor

    session = Session.open(write_scene(tmp_path))
    editor = Editor(session, RenderCanvas(size=WINDOW))
    editor.state.select("actor", 0)
    driver = Driver(editor)
    driver.frame(3)  # a new imgui window is hidden on its first frame
    editor.renderer.wait_for_shaders(60)
    driver.frame()
    yield driver
    editor.close()


def test_each_property_type_gets_its_widget() -> None:
    text = ("Shader W { Property { float f (0, 1) float free int i (0, n) int n {5} int j "
            "uint u uint v {4} (2, 9) bool b vec2 v2 vec3 v3 (0, 2) ivec3 i3 uvec4 u4 color c "
            "mat2 m2 mat3 m3 mat4 m4 float fs[3] (0, 1) color cs[2] mat2 ms[2] bool bs[4] "
            'sampler2D t } Method { color MainShader() { return vec4(1.0); } } }')
    (shader,), errors = parse_source(SourceFile("w.shlb", text))
    assert not errors
    material = Material(shader)
    widgets = {p.name: widget_for(p, material) for p in shader.declarations()}
    table = {name: (w.kind, w.scalar, w.components, w.rows, w.low, w.high, w.elements)
             for name, w in widgets.items()}
    assert table == {
        "f": ("slider", "float", 1, 1, 0.0, 1.0, 0),
        "free": ("drag", "float", 1, 1, None, None, 0),
        "i": ("slider", "int", 1, 1, 0.0, 5.0, 0),  # the bound follows n's live value
        "n": ("drag", "int", 1, 1, None, None, 0),
        "j": ("drag", "int", 1, 1, None, None, 0),
        "u": ("drag", "uint", 1, 1, 0, 2**32 - 1, 0),
        "v": ("slider", "uint", 1, 1, 2.0, 9.0, 0),
        "b": ("checkbox", "bool", 1, 1, None, None, 0),
        "v2": ("vector", "float", 2, 1, None, None, 0),
        "v3": ("vector", "float", 3, 1, 0.0, 2.0, 0),
        "i3": ("vector", "int", 3, 1, None, None, 0),
        "u4": ("vector", "uint", 4, 1, 0, 2**32 - 1, 0),
        "c": ("color", "float", 4, 1, 0.0, 1.0, 0),
        "m2": ("matrix", "float", 2, 2, None, None, 0),
        "m3": ("matrix", "float", 3, 3, None, None, 0),
        "m4": ("matrix", "float", 4, 4, None, None, 0),
        "fs": ("slider", "float", 1, 1, 0.0, 1.0, 3),
        "cs": ("color", "float", 4, 1, 0.0, 1.0, 2),
        "ms": ("matrix", "float", 2, 2, None, None, 2),
        "bs": ("checkbox", "bool", 1, 1, None, None, 4),
        "t": ("texture", "texture", 1, 1, None, None, 0),
    }
    material["n"] = 3  # a live bound: the slider's range follows
    assert widget_for(shader.property("i"), material).high == 3.0


def test_click_selects_the_actor_under_the_mouse(ui: Driver) -> None:
    editor = ui.editor
    x0, y0, x1, y1 = editor.state.rects["viewport"]
    image = ui.viewport()
    green = np.argwhere(image[..., 1] > 0.5)  # the right box's pixels
    row, column = green[len(green) // 2]
    ui.click(x0 + column + 0.5, y0 + row + 0.5)
    assert editor.state.selection.kind == "actor" and editor.state.selection.index == 1
    assert editor.state.material_name() == "green"


def test_inspector_edits_reach_the_material_and_the_pixels(ui: Driver) -> None:
    session = ui.editor.session
    red = session.materials["red"]
    assert np.allclose(ui.color_of("left box"), [0.8, 0.2, 0.2], atol=1 / 255)

    ui.click_on("property:gain", 0.25)  # a slider over 0..1, clicked at a quarter
    gain = float(red["gain"])
    assert 0.15 < gain < 0.35
    assert np.allclose(ui.color_of("left box"), np.array([0.8, 0.2, 0.2]) * gain, atol=2 / 255)
    steps = len(session.undo_labels)

    ui.click_on("property:invert", 0.1)  # the checkbox
    assert bool(red["invert"])
    expected = 1.0 - np.array([0.8, 0.2, 0.2]) * gain
    assert np.allclose(ui.color_of("left box"), expected, atol=2 / 255)
    assert len(session.undo_labels) == steps + 1

    # Drag the color's first field (red) to the left: one undo step for the whole drag.
    start = ui.center("property:Base", 0.08)
    ui.drag(start, (start[0] - 60, start[1]))
    base = red["Base"]
    assert base[0] < 0.8 and np.allclose(base[1:], [0.2, 0.2, 1.0])
    assert len(session.undo_labels) == steps + 2
    assert np.allclose(ui.color_of("left box"), 1.0 - base[:3] * gain, atol=2 / 255)

    ui.click_on("reset:invert")
    assert not bool(red["invert"])

    # Undo (Ctrl+Z) puts back the invert, redo (Ctrl+Shift+Z) the reset.
    ui.chord(imgui.Key.mod_ctrl, imgui.Key.z)
    assert bool(red["invert"])
    ui.chord(imgui.Key.mod_ctrl, imgui.Key.mod_shift, imgui.Key.z)
    assert not bool(red["invert"])
    assert np.allclose(ui.color_of("left box"), base[:3] * gain, atol=2 / 255)


def test_shader_combo_switches_keeping_values_by_name_and_type(ui: Driver) -> None:
    session = ui.editor.session
    red = session.materials["red"]
    red_base = red["Base"].copy()
    ui.click_on("shader combo")
    ui.frame()  # the popup is placed on its first frame, shown on the next
    ui.click_on("shader item:Other")
    assert red.shader.name == "Other"
    assert np.array_equal(red["Base"], red_base) and float(red["gain"]) == 1.0  # kept
    assert ("invert", "bool") in [(n, t.shlb) for n, t in red.parked]
    assert np.allclose(ui.color_of("left box"), red_base[:3], atol=1 / 255)


def test_dragging_a_material_onto_an_actor_assigns_it_and_save_reopens(ui: Driver,
                                                                     tmp_path: Path) -> None:
    editor = ui.editor
    session = editor.session
    ui.drag(ui.center("material:green"), ui.center("actor:left box"))
    assert session.actors[0].material is session.materials["green"]
    assert np.allclose(ui.color_of("left box"), [0.1, 0.7, 0.2], atol=1 / 255)
    assert session.has_unsaved_changes and editor.title.endswith(" *")
    ui.chord(imgui.Key.mod_ctrl, imgui.Key.z)
    assert session.actors[0].material is session.materials["red"]
    ui.chord(imgui.Key.mod_ctrl, imgui.Key.mod_shift, imgui.Key.z)
    ui.chord(imgui.Key.mod_ctrl, imgui.Key.s)
    assert not session.has_unsaved_changes and not editor.title.endswith(" *")
    reopened = Session.open(tmp_path / "scene.toml")
    assert reopened.scene.actors[0].material == "green"


def test_hot_reload_redraws_and_a_broken_edit_keeps_the_last_good_version(
        ui: Driver, tmp_path: Path) -> None:
    editor = ui.editor
    session = editor.session
    red = session.materials["red"]
    session.set_value("red", "gain", 0.5)
    shlb = tmp_path / "shaders" / "flat.shlb"

    def reload_and_draw(text: str) -> None:
        shlb.write_text(text)
        time.sleep(0.3)  # the watcher polls a few times a second
        ui.frame()
        editor.renderer.wait_for_shaders(60)
        ui.frame(2)

    # A new version: blue in place of the inverted channel, values kept.
    reload_and_draw(FLAT.replace("return vec4(material.invert ? vec3(1.0) - c : c, 1.0);",
                                 "return vec4(c.b, c.g, c.r, 1.0);"))
    assert np.allclose(ui.color_of("left box"), [0.1, 0.1, 0.4], atol=2 / 255)
    # Broken (a .shlb error): the error at its line, the last good version still drawn.
    reload_and_draw(FLAT.replace("float gain {1} (0, 1)", "float gain {2} (0, 1)"))
    lines = [d.format().splitlines()[0] for d in editor.state.diagnostics()]
    assert lines == [f"{shlb}:6:20: error: default of 'gain' (2) is outside its range 0..1"]
    assert np.allclose(ui.color_of("left box"), [0.1, 0.1, 0.4], atol=2 / 255)
    assert float(red["gain"]) == 0.5
    # Broken for the compiler (naga): the last good version still drawn, the error shown.
    reload_and_draw(FLAT.replace("vec3 c = material.Base.rgb * material.gain;",
                                 "vec3 c = material.Base.rgb * undefinedThing;"))
    assert any("undefinedThing" in d.message for d in editor.state.diagnostics())
    assert np.allclose(ui.color_of("left box"), [0.1, 0.1, 0.4], atol=2 / 255)
    # Fixed: the values are intact.
    reload_and_draw(FLAT)
    assert not list(editor.state.diagnostics())
    assert float(red["gain"]) == 0.5
    assert np.allclose(ui.color_of("left box"), [0.4, 0.1, 0.1], atol=2 / 255)


def test_a_save_reaches_the_pixels_with_no_input(ui: Driver, tmp_path: Path) -> None:
    """No frame is forced: the file poll, the reload, the compile in the background and
    the frame that shows its answer all follow from the save alone."""
    shlb = tmp_path / "shaders" / "flat.shlb"
    temporary = shlb.with_suffix(".tmp")
    temporary.write_text(FLAT.replace("vec3 c = material.Base.rgb * material.gain;",
                                      "vec3 c = vec3(0.0, 0.0, 1.0);"))
    temporary.replace(shlb)  # an editor's atomic save
    assert ui.like_a_window(lambda: np.allclose(ui.color_of("left box"), [0, 0, 1],
                                                atol=1 / 255))
    frames = ui.editor.frames
    assert not ui.like_a_window(lambda: ui.editor.frames > frames, seconds=0.6)  # then idle


def edit(*args: str, under: tuple[str, ...] = (), env: dict[str, str] | None = None,
         timeout: float = 240) -> subprocess.CompletedProcess[str]:
    """`wgshlb edit ARGS` in a new process (`under` a wrapper such as xvfb-run)."""
    return subprocess.run([*under, sys.executable, "-m", "wgshlb", "edit", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout, env=env)


def no_display(home: Path) -> dict[str, str]:
    """An environment with no DISPLAY."""
    return {"PATH": "/usr/bin:/bin", "HOME": str(home)}


def require_tool(name: str) -> None:
    """Skip, saying why, where the X server tool `name` is not installed."""
    if shutil.which(name) is None:
        print(f"\nskipped: {name} not found: install xvfb")
        pytest.skip(f"{name} not found: install xvfb")


def test_the_real_window_under_xvfb_writes_a_screenshot(tmp_path: Path) -> None:
    require_adapter()
    require_tool("xvfb-run")
    out = tmp_path / "editor.png"
    result = edit(str(write_scene(tmp_path)), "--screenshot", str(out),
                  under=("xvfb-run", "-a", "-s", "-screen 0 1400x900x24"))
    assert result.returncode == 0, result.stderr
    image = np.asarray(PilImage.open(out))
    assert image.shape == (760, 1280, 4)
    # The viewport shows both boxes' colors; the panels are drawn around it.
    rgb = image[..., :3].astype(int)
    assert ((rgb[..., 0] > 180) & (rgb[..., 1] < 80)).sum() > 500  # the red box
    assert ((rgb[..., 1] > 150) & (rgb[..., 0] < 60)).sum() > 500  # the green box
    assert len(np.unique(rgb.reshape(-1, 3), axis=0)) > 30  # text and widgets too


def test_a_screenshot_needs_no_display_of_the_users(tmp_path: Path) -> None:
    """Without DISPLAY, --screenshot starts an Xvfb server of its own (and stops it)."""
    require_adapter()
    require_tool("Xvfb")
    out = tmp_path / "shot.png"
    result = edit(str(write_scene(tmp_path)), "--screenshot", str(out),
                  env=no_display(tmp_path))
    assert result.returncode == 0, result.stderr
    assert np.asarray(PilImage.open(out)).shape == (760, 1280, 4)


def test_edit_without_a_display_says_so(tmp_path: Path) -> None:
    result = edit(str(write_scene(tmp_path)), env=no_display(tmp_path), timeout=120)
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert "cannot open a window: no display" in result.stderr

