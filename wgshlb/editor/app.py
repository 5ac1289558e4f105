"""The editor: a Session shown in a window (rendercanvas + wgpu's imgui renderer), its
scene drawn by the same Renderer into a viewport texture, its panels built each frame.

A frame: collect shader file changes (stat polling) and finished background compiles,
lay the panels out for the window's size, build the UI (every edit goes through the
Session, one undo step per completed interaction), render the viewport if anything it
shows changed, then let imgui draw. The viewport is rendered after the UI, so an edit
reaches the picture in the frame that made it. Nothing is drawn while nothing happens:
the canvas updates on demand, and input or a changed file requests a frame.

The host is any rendercanvas canvas: `rendercanvas.glfw` for the window, and
`rendercanvas.offscreen` for tests, which feed input through imgui's io.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack
from dataclasses import dataclass

import numpy as np
import wgpu
from imgui_bundle import imgui
from wgpu.utils.imgui import ImguiRenderer

from wgshlb import files
from wgshlb.diagnostics import Diagnostic
from wgshlb.editor import inspector, navigation, panels
from wgshlb.editor.picking import pick
from wgshlb.editor.watch import ShaderWatcher
from wgshlb.material import Material, MaterialValueError, MaterialValuesError
from wgshlb.render.renderer import FrameTarget, Renderer
from wgshlb.render.targets import read_image
from wgshlb.scene.build import RenderActor
from wgshlb.scene.model import Camera
from wgshlb.session import Session, SessionError

# The viewport's texture: filterable (imgui samples it), and wider than 8 bits.
VIEWPORT_FORMAT = "rgba16float"
WATCH_SECONDS = 0.25  # between polls of the shader files
LEFT_WIDTH, RIGHT_WIDTH, BOTTOM_HEIGHT = 250, 360, 130  # the panels around the viewport
CLICK_PIXELS = 3.0  # a press and release closer than this is a click, not a drag
_NAVIGATED = ("position", "target", "up", "height", "near", "far")  # what navigation moves


def _plain(value: object) -> float | tuple[float, ...]:
    """Python floats: the value rule takes no numpy float32 scalars."""
    if isinstance(value, tuple | list | np.ndarray):
        return tuple(float(v) for v in value)
    return float(value)  # type: ignore[arg-type]


@dataclass
class Selection:
    kind: str = "actor"  # actor | light | camera
    index: int = 0


@dataclass(frozen=True)
class Layout:
    """Where each panel is, for a window of `width` x `height` logical pixels."""

    width: float
    height: float
    top: float  # below the menu bar

    def rect(self, panel: str) -> tuple[float, float, float, float]:
        """(x, y, w, h) of a panel: hierarchy and assets on the left, the inspector on the
        right, errors below the viewport."""
        middle = self.height - self.top
        center = self.width - LEFT_WIDTH - RIGHT_WIDTH
        return {
            "Hierarchy": (0, self.top, LEFT_WIDTH, middle * 0.55),
            "Assets": (0, self.top + middle * 0.55, LEFT_WIDTH, middle * 0.45),
            "Inspector": (self.width - RIGHT_WIDTH, self.top, RIGHT_WIDTH, middle),
            "Viewport": (LEFT_WIDTH, self.top, center, middle - BOTTOM_HEIGHT),
            "Errors": (LEFT_WIDTH, self.height - BOTTOM_HEIGHT, center, BOTTOM_HEIGHT),
        }[panel]


class DrawErrors(logging.Handler):
    """rendercanvas only logs an exception raised while drawing: keep them for the Errors
    panel."""

    def __init__(self) -> None:
        super().__init__(logging.ERROR)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage()
        if record.exc_info and record.exc_info[1] is not None:
            text += f": {record.exc_info[1]}"
        self.messages.append(text)


def surface_format(context: object, adapter: wgpu.GPUAdapter) -> str:
    """The canvas's preferred format without sRGB: on an -srgb surface imgui's backend
    would apply gamma to everything, the scene included."""
    return context.get_preferred_format(adapter).removesuffix("-srgb")  # type: ignore[attr-defined]


class Editor:
    """The editor over `session`, drawing into `canvas` (a rendercanvas canvas)."""

    def __init__(self, session: Session, canvas: object, renderer: Renderer | None = None,
                 ) -> None:
        self.session = session
        self.canvas = canvas
        self.renderer = renderer or Renderer(background=True)
        device = self.renderer.device
        self.context = canvas.get_wgpu_context()  # type: ignore[attr-defined]
        self.format = surface_format(self.context, device.adapter)
        self.context.configure(device=device, format=self.format,
                               usage=wgpu.TextureUsage.RENDER_ATTACHMENT
                               | wgpu.TextureUsage.COPY_SRC)
        self.gui = ImguiRenderer(device, canvas)
        self.gui.set_gui(self._build_ui)
        imgui.get_io().set_ini_filename("")  # the layout is the editor's, not a saved one
        self.selection = Selection()
        self.chosen_material: str | None = None  # picked in Assets; else the actor's
        self.dialog: tuple[str, str] | None = None  # (what it asks, its text) when open
        self.messages: list[str] = []  # refused edits, failed saves: the Errors panel's
        self.draw_errors = DrawErrors()
        logging.getLogger("rendercanvas").addHandler(self.draw_errors)
        self.watcher = ShaderWatcher(session.shader_files)
        self._watched_at = time.perf_counter()
        self._group: ExitStack | None = None  # the open undo step of a drag, across frames
        self._dirty = True  # the viewport shows something that changed
        self._viewport: FrameTarget | None = None
        self._viewport_ref: imgui.ImTextureRef | None = None
        self._press: tuple[float, float] | None = None  # where a viewport click began
        self.quit_requested = False
        self.closed = False
        self.title = ""
        self.frames = 0
        self.frames_requested = 0
        self.last_frame: np.ndarray | None = None  # the window's pixels, when captured
        # Where named widgets were drawn in the last frame (x0, y0, x1, y1): for tests
        # and UI automation, which click them.
        self.rects: dict[str, tuple[float, float, float, float]] = {}
        self._capture = False
        for event in ("pointer_down", "pointer_up", "pointer_move", "wheel", "key_down",
                      "key_up", "char", "resize"):
            canvas.add_event_handler(self._on_input, event)  # type: ignore[attr-defined]
        canvas.request_draw(self.draw_frame)  # type: ignore[attr-defined]

    # --- edits: every change goes through the Session, refusals are shown ---

    def apply(self, label: str, change: Callable[[], object], grouped: bool = False) -> bool:
        """Run one Session edit; a refusal is shown in the Errors panel, not raised. A
        `grouped` edit (a drag) joins the undo step open since the widget became active,
        which closes when no widget is active any more."""
        try:
            if grouped and self._group is None:
                self._group = ExitStack()
                self._group.enter_context(self.session.edit(label))
            change()
        except (SessionError, MaterialValueError, MaterialValuesError, KeyError,
                files.FileError) as error:
            reason = error.args[0] if isinstance(error, KeyError) else error
            self.messages.append(f"{label}: {reason}")
            return False
        self.changed()
        return True

    def replace_session(self, session: Session) -> None:
        """Edit another scene (File > Open): the renderer and the window stay."""
        if self._group is not None:
            self._group.close()
            self._group = None
        self.session = session
        self.watcher = ShaderWatcher(session.shader_files)
        self.selection, self.chosen_material = Selection(), None
        self.changed()

    # --- what the panels show ---

    def select(self, kind: str, index: int) -> None:
        self.selection = Selection(kind, index)
        self.chosen_material = None

    def selected_actor(self) -> RenderActor | None:
        index = self.selection.index
        if self.selection.kind == "actor" and 0 <= index < len(self.session.actors):
            return self.session.actors[index]
        return None

    def material_name(self) -> str | None:
        """The material the inspector shows: the one chosen in Assets, else the selected
        actor's."""
        materials = self.session.materials
        if self.chosen_material in materials:
            return self.chosen_material
        actor = self.selected_actor()
        if actor is None:
            return None
        return next((n for n, m in materials.items() if m is actor.material), None)

    @staticmethod
    def default_value(material: Material, name: str) -> object:
        """A property's default, for its reset button."""
        return Material(material.shader, material.root)[name]

    def mark(self, key: str) -> None:
        """Remember where the last widget was drawn, under `key`."""
        low, high = imgui.get_item_rect_min(), imgui.get_item_rect_max()
        self.rects[key] = (low.x, low.y, high.x, high.y)

    def _close_group(self) -> None:
        if self._group is not None and not imgui.is_any_item_active():
            group, self._group = self._group, None
            group.close()

    def changed(self) -> None:
        """Something the viewport or the panels show changed: draw again."""
        self._dirty = True
        self.request_frame()

    def request_frame(self) -> None:
        """Ask the canvas for a frame (counted in `frames_requested`: a test sees what a
        window's loop would draw)."""
        self.frames_requested += 1
        self.canvas.request_draw()  # type: ignore[attr-defined]

    def undo(self) -> None:
        if self._group is None and self.session.undo():
            self.changed()

    def redo(self) -> None:
        if self._group is None and self.session.redo():
            self.changed()

    # --- the frame ---

    def _on_input(self, event: dict) -> None:
        self.request_frame()

    def poll_files(self) -> None:
        """Reload the shader files changed since the last poll (at most every
        WATCH_SECONDS) through the Session: on failure the last good version keeps
        drawing, and the Errors panel shows why. The window's loop calls it on a timer,
        so an idle editor sees a save without drawing frames; every frame calls it too."""
        now = time.perf_counter()
        if now - self._watched_at < WATCH_SECONDS:
            return
        self._watched_at = now
        for path in self.watcher.changed():
            self.session.reload(path)
            self.changed()

    def layout(self) -> Layout:
        width, height = self.canvas.get_logical_size()  # type: ignore[attr-defined]
        return Layout(width, height, imgui.get_frame_height())

    def draw_frame(self) -> None:
        """rendercanvas's draw callback: the UI and the viewport into the surface."""
        self.poll_files()
        texture = self.context.get_current_texture()
        encoder = self.renderer.device.create_command_encoder()
        # imgui's pass loads what is there: clear the surface first.
        encoder.begin_render_pass(color_attachments=[{
            "view": texture.create_view(), "clear_value": (0.1, 0.1, 0.12, 1.0),
            "load_op": "clear", "store_op": "store"}]).end()
        self.renderer.device.queue.submit([encoder.finish()])
        self.gui.render()
        self.frames += 1
        # A compile still to come, submitted by this frame's viewport or before: its
        # answer is collected, and shown, by a frame, so frames go on until it arrives.
        if self.renderer.gpu_object_counts()["compiles_pending"]:
            self._dirty = True
            self.request_frame()
        if self._capture:
            # The window's pixels, as the 8-bit surface holds them.
            self.last_frame = np.round(read_image(self.renderer.device, texture) * 255
                                       ).astype(np.uint8)
        self._update_title()
        if self.quit_requested:
            self.canvas.close()  # type: ignore[attr-defined]

    def ask_to_quit(self) -> None:
        """The window's close button: quit, or ask first with unsaved changes."""
        panels.request_quit(self)
        self.request_frame()

    def _build_ui(self) -> None:
        layout = self.layout()
        panels.menu_bar(self)
        panels.hierarchy(self, layout)
        panels.assets(self, layout)
        inspector.inspector(self, layout)
        self._viewport_panel(layout)
        panels.errors(self, layout)
        panels.dialogs(self)
        self._shortcuts()
        self._close_group()

    def _shortcuts(self) -> None:
        if imgui.get_io().want_text_input:
            return
        ctrl, shift = imgui.Key.mod_ctrl, imgui.Key.mod_shift
        if imgui.is_key_chord_pressed(ctrl | shift | imgui.Key.z):
            self.redo()
        elif imgui.is_key_chord_pressed(ctrl | imgui.Key.z):
            self.undo()
        elif imgui.is_key_chord_pressed(ctrl | imgui.Key.s):
            panels.save(self)
        elif imgui.is_key_pressed(imgui.Key.f, repeat=False):
            self.frame_selection()

    def _update_title(self) -> None:
        """The scene's path in the title, marked with * while there are unsaved changes."""
        mark = " *" if self.session.has_unsaved_changes else ""
        title = f"wgshlb - {self.session.path}{mark}"
        if title != self.title:
            self.title = title
            self.canvas.set_title(title)  # type: ignore[attr-defined]

    # --- the viewport ---

    def viewport_target(self, width: int, height: int) -> FrameTarget:
        """The viewport's texture, made again only when its size changes."""
        target = self._viewport
        if target is None or (target.width, target.height) != (width, height):
            texture = self.renderer.device.create_texture(
                size=(width, height, 1), format=VIEWPORT_FORMAT,
                usage=wgpu.TextureUsage.RENDER_ATTACHMENT | wgpu.TextureUsage.TEXTURE_BINDING
                | wgpu.TextureUsage.COPY_SRC)
            if self._viewport_ref is not None:
                self.gui.backend.unregister_texture(self._viewport_ref)
            target = self._viewport = FrameTarget.of_texture(texture)
            self._viewport_ref = self.gui.backend.register_texture(target.view)
            self._dirty = True
        return target

    def _viewport_panel(self, layout: Layout) -> None:
        x, y, w, h = layout.rect("Viewport")
        panels.place(x, y, w, h)
        # No background under the image: on a software rasterizer filling it again costs
        # a quarter of the UI's frame (measured 18 -> 13 ms on lavapipe).
        flags = (imgui.WindowFlags_.no_scrollbar | imgui.WindowFlags_.no_scroll_with_mouse
                 | imgui.WindowFlags_.no_background)
        imgui.begin("Viewport", None, panels.FIXED | flags)
        available = imgui.get_content_region_avail()
        width, height = max(int(available.x), 1), max(int(available.y), 1)
        target = self.viewport_target(width, height)
        imgui.image(self._viewport_ref, (width, height))
        self.mark("viewport")
        self._viewport_input(width, height)
        imgui.end()
        if self._dirty:
            self._dirty = False
            plan = self.renderer.prepare(self.session.scene, self.session.actors, width, height)
            self.renderer.execute(plan, target)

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
        self.apply(label, lambda: self.session.set_camera(
            **{name: _plain(getattr(camera, name)) for name in _NAVIGATED}), grouped)

    def select_at(self, x: float, y: float, width: int, height: int) -> None:
        hit = pick(self.session.scene.camera, self.session.actors, x, y, width, height)
        if hit is not None:
            self.selection = Selection("actor", hit)

    def frame_selection(self) -> None:
        """F: the selected actor (or the whole scene) fills the view."""
        actors = [a for a in self.session.actors if a.visible]
        if self.selection.kind == "actor" and self.selection.index < len(self.session.actors):
            actors = [self.session.actors[self.selection.index]]
        if not actors or self._viewport is None:
            return
        bounds = [navigation.world_bounds(a) for a in actors]
        low = np.min([c - r for c, r in bounds], axis=0)
        high = np.max([c + r for c, r in bounds], axis=0)
        center, radius = (low + high) / 2, float(np.linalg.norm(high - low) / 2)
        aspect = self._viewport.width / self._viewport.height
        self.move_camera("frame", lambda c: navigation.frame(c, center, radius, aspect))

    # --- screenshots and the loop ---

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
        if self._group is not None:
            self._group.close()
            self._group = None
        logging.getLogger("rendercanvas").removeHandler(self.draw_errors)
        self.renderer.close()
        self.closed = True

    def diagnostics(self) -> Iterator[Diagnostic]:
        """Every problem the Errors panel lists that has a file position: reloads that
        failed (the last good version is drawing), then shaders that failed to compile."""
        for found in self.session.broken.values():
            yield from found
        for found in self.renderer.shader_errors.values():
            yield from found
