"""The editor's app: an EditorState (editor/state.py) shown in a rendercanvas canvas with
wgpu's imgui renderer. It owns the window's surface, the GPU (the Renderer) and the
viewport, builds the panels every frame and renders the viewport after them, so an edit
reaches the picture in the frame that made it; it draws only when something asks.
See README, "The editor".
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import numpy as np
from imgui_bundle import imgui
from wgpu.utils.imgui import ImguiRenderer

from wgshlb.editor import inspector, navigation, panels
from wgshlb.editor.layout import Layout, begin, mark
from wgshlb.editor.picking import pick
from wgshlb.editor.state import EditorState, Selection
from wgshlb.editor.viewport import Surface, Viewport
from wgshlb.render.renderer import Renderer
from wgshlb.scene.model import Camera
from wgshlb.session import Session

WATCH_SECONDS = 0.25  # between polls of the shader files
CLICK_PIXELS = 3.0  # a press and release closer than this is a click, not a drag
_NAVIGATED = ("position", "target", "up", "height", "near", "far")  # what navigation moves
# No background under the viewport's image: on a software rasterizer filling it again
# costs a quarter of the UI's frame (measured 18 -> 13 ms on lavapipe).
_VIEWPORT_FLAGS = (imgui.WindowFlags_.no_scrollbar | imgui.WindowFlags_.no_scroll_with_mouse
                   | imgui.WindowFlags_.no_background)


def _plain(value: object) -> float | tuple[float, ...]:
    """Python floats: the value rule takes no numpy float32 scalars."""
    if isinstance(value, tuple | list | np.ndarray):
        return tuple(float(v) for v in value)
    return float(value)  # type: ignore[arg-type]


class DrawErrors(logging.Handler):
    """rendercanvas only logs an exception raised while drawing: keep them in `messages`
    for the Errors panel."""

    def __init__(self, messages: list[str]) -> None:
        super().__init__(logging.ERROR)
        self.messages = messages

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage()
        if record.exc_info and record.exc_info[1] is not None:
            text += f": {record.exc_info[1]}"
        self.messages.append(text)


class Editor:
    """The editor over `session`, drawing into `canvas` (a rendercanvas canvas)."""

    def __init__(self, session: Session, canvas: object, renderer: Renderer | None = None,
                 ) -> None:
        self.canvas = canvas
        self.renderer = renderer or Renderer(background=True)
        self.surface = Surface(canvas, self.renderer.device)
        self.gui = ImguiRenderer(self.renderer.device, canvas)
        self.gui.set_gui(self._build_ui)
        imgui.get_io().set_ini_filename("")  # the layout is the editor's, not a saved one
        self.viewport = Viewport(self.renderer, self.gui)
        self.state = EditorState(session, lambda: self.renderer.shader_errors, self.changed)
        self.draw_errors = DrawErrors(self.state.draw_errors)
        logging.getLogger("rendercanvas").addHandler(self.draw_errors)
        self._watched_at = time.perf_counter()
        self._press: tuple[float, float] | None = None  # where a viewport click began
        self.closed = False
        self.title = ""
        self.frames = 0
        self.frames_requested = 0
        self.last_frame: np.ndarray | None = None  # the window's pixels, when captured
        self._capture = False
        for event in ("pointer_down", "pointer_up", "pointer_move", "wheel", "key_down",
                      "key_up", "char", "resize"):
            canvas.add_event_handler(self._on_input, event)  # type: ignore[attr-defined]
        canvas.request_draw(self.draw_frame)  # type: ignore[attr-defined]

    @property
    def session(self) -> Session:
        """The Session edited now (File > Open replaces it)."""
        return self.state.session

    def changed(self) -> None:
        """Something the viewport or the panels show changed: draw again."""
        self.viewport.dirty = True
        self.request_frame()

    def request_frame(self) -> None:
        """Ask the canvas for a frame (counted in `frames_requested`: a test sees what a
        window's loop would draw)."""
        self.frames_requested += 1
        self.canvas.request_draw()  # type: ignore[attr-defined]

    # --- the frame ---

    def _on_input(self, event: dict) -> None:
        self.request_frame()

    def poll_files(self) -> None:
        """Reload the shader files changed since the last poll, at most every
        WATCH_SECONDS. The window's loop calls it on a timer, so an idle editor sees a
        save without drawing frames; every frame calls it too."""
        now = time.perf_counter()
        if now - self._watched_at < WATCH_SECONDS:
            return
        self._watched_at = now
        self.state.reload_changed_files()

    def layout(self) -> Layout:
        width, height = self.canvas.get_logical_size()  # type: ignore[attr-defined]
        return Layout(width, height, imgui.get_frame_height())

    def draw_frame(self) -> None:
        """rendercanvas's draw callback: the UI and the viewport into the surface."""
        self.poll_files()
        texture = self.surface.begin_frame()
        self.gui.render()
        self.frames += 1
        # A compile still to come, submitted by this frame's viewport or before: its
        # answer is collected, and shown, by a frame, so frames go on until it arrives.
        if self.renderer.gpu_object_counts()["compiles_pending"]:
            self.changed()
        if self._capture:
            self.last_frame = self.surface.read(texture)
        self._update_title()
        if self.state.quit_requested:
            self.canvas.close()  # type: ignore[attr-defined]

    def ask_to_quit(self) -> None:
        """The window's close button: quit, or ask first with unsaved changes."""
        self.state.request_quit()
        self.request_frame()

    def _build_ui(self) -> None:
        layout = self.layout()
        panels.menu_bar(self.state)
        panels.hierarchy(self.state, layout)
        panels.assets(self.state, layout)
        inspector.inspector(self.state, layout)
        self._viewport_panel(layout)
        panels.errors(self.state, layout)
        panels.dialogs(self.state)
        self._shortcuts()
        if not imgui.is_any_item_active():  # a drag is over: its undo step closes
            self.state.end_group()

    def _shortcuts(self) -> None:
        if imgui.get_io().want_text_input:
            return
        ctrl, shift = imgui.Key.mod_ctrl, imgui.Key.mod_shift
        if imgui.is_key_chord_pressed(ctrl | shift | imgui.Key.z):
            self.state.redo()
        elif imgui.is_key_chord_pressed(ctrl | imgui.Key.z):
            self.state.undo()
        elif imgui.is_key_chord_pressed(ctrl | imgui.Key.s):
            self.state.save()
        elif imgui.is_key_pressed(imgui.Key.f, repeat=False):
            self.frame_selection()

    def _update_title(self) -> None:
        """The scene's path in the title, marked with * while there are unsaved changes."""
        mark_unsaved = " *" if self.session.has_unsaved_changes else ""
        title = f"wgshlb - {self.session.path}{mark_unsaved}"
        if title != self.title:
            self.title = title
            self.canvas.set_title(title)  # type: ignore[attr-defined]

    # --- the viewport ---

    def _viewport_panel(self, layout: Layout) -> None:
        begin("Viewport", layout, _VIEWPORT_FLAGS)
        available = imgui.get_content_region_avail()
        width, height = max(int(available.x), 1), max(int(available.y), 1)
        imgui.image(self.viewport.resize(width, height), (width, height))
        mark(self.state.rects, "viewport")
        self._viewport_input(width, height)
        imgui.end()
        self.viewport.draw(self.session.scene, self.session.actors)

    def _viewport_input(self, width: int, height: int) -> None:
        """Left drag orbits, right or middle drag pans, the wheel zooms, a click picks."""
        io = imgui.get_io()
        origin = imgui.get_item_rect_min()
        local = (io.mouse_pos.x - origin.x, io.mouse_pos.y - origin.y)
        if imgui.is_item_hovered():
            if io.mouse_wheel:
                self.move_camera("zoom", lambda c: navigation.zoom(c, io.mouse_wheel))
            if imgui.is_mouse_clicked(0):
                self._press = local
        if self._press is not None and imgui.is_mouse_down(0):
            dx, dy = io.mouse_delta.x, io.mouse_delta.y
            if (dx or dy) and not self._is_click(local):
                self.move_camera("orbit", lambda c: navigation.orbit(c, dx, dy), grouped=True)
        if self._press is not None and imgui.is_mouse_released(0):
            if self._is_click(local) and 0 <= local[0] < width and 0 <= local[1] < height:
                self.select_at(local[0], local[1], width, height)
            self._press = None
        if imgui.is_item_hovered() and (imgui.is_mouse_dragging(1) or imgui.is_mouse_dragging(2)):
            dx, dy = io.mouse_delta.x, io.mouse_delta.y
            self.move_camera("pan", lambda c: navigation.pan(c, dx, dy, height), grouped=True)

    def _is_click(self, local: tuple[float, float]) -> bool:
        assert self._press is not None
        return abs(local[0] - self._press[0]) + abs(local[1] - self._press[1]) < CLICK_PIXELS

    def move_camera(self, label: str, move: Callable[[Camera], Camera],
                    grouped: bool = False) -> None:
        """Navigation: the camera `move` makes, written through the Session."""
        camera = move(self.session.scene.camera)
        self.state.apply(label, lambda: self.session.set_camera(
            **{name: _plain(getattr(camera, name)) for name in _NAVIGATED}), grouped)

    def select_at(self, x: float, y: float, width: int, height: int) -> None:
        hit = pick(self.viewport.camera(self.session.scene), self.session.actors, x, y, width,
                   height)
        if hit is not None:
            self.state.selection = Selection("actor", hit)

    def frame_selection(self) -> None:
        """F: the selected actor (or the whole scene) fills the view."""
        actors = [a for a in self.session.actors if a.visible]
        selection = self.state.selection
        if selection.kind == "actor" and selection.index < len(self.session.actors):
            actors = [self.session.actors[selection.index]]
        target = self.viewport.target
        if not actors or target is None:
            return
        bounds = [navigation.world_bounds(a) for a in actors]
        low = np.min([c - r for c, r in bounds], axis=0)
        high = np.max([c + r for c, r in bounds], axis=0)
        center, radius = (low + high) / 2, float(np.linalg.norm(high - low) / 2)
        aspect = target.width / target.height
        self.move_camera("frame", lambda c: navigation.frame(c, center, radius, aspect))

    # --- screenshots and the end ---

    def screenshot(self, settle_frames: int = 3, timeout: float = 120.0) -> np.ndarray:
        """Draw until the scene's shaders have compiled and the panels have settled (a new
        imgui window is hidden on its first frame), then the window's pixels."""
        deadline = time.perf_counter() + timeout
        self.renderer.wait_for_shaders(timeout)
        for _ in range(settle_frames):
            self.changed()
            self.canvas.force_draw()  # type: ignore[attr-defined]
        while self.renderer.gpu_object_counts()["compiles_pending"] and \
                time.perf_counter() < deadline:
            self.renderer.wait_for_shaders(1.0)
            self.changed()
            self.canvas.force_draw()  # type: ignore[attr-defined]
        self._capture = True
        self.changed()
        self.canvas.force_draw()  # type: ignore[attr-defined]
        self._capture = False
        assert self.last_frame is not None
        return self.last_frame

    def close(self) -> None:
        self.state.end_group()
        logging.getLogger("rendercanvas").removeHandler(self.draw_errors)
        self.renderer.close()
        self.closed = True
