"""The editor's desktop window: a rendercanvas glfw canvas, its event loop, the question
before closing with unsaved changes, and `--screenshot` (on a machine without a display,
in a private Xvfb server of its own when Xvfb is installed)."""

from __future__ import annotations

import contextlib
import logging
import os
import select
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

# imgui_bundle first: it points pyGLFW at its own libglfw, which rendercanvas then uses.
from imgui_bundle import imgui  # noqa: F401  (imported for that side effect)

from wgshlb.editor.app import WATCH_SECONDS, Editor
from wgshlb.render.output import write_png
from wgshlb.session import Session

WINDOW_SIZE = (1280, 760)


class WindowError(RuntimeError):
    """No window can be opened here; the message says why and what to do."""


def _canvas_class() -> type:
    try:
        import glfw
        from rendercanvas.glfw import RenderCanvas
    except Exception as error:  # no libglfw, or no usable glfw build
        raise WindowError(f"cannot open a window: glfw is not usable ({error})") from None

    class EditorWindow(RenderCanvas):
        """Closing asks first while there are unsaved changes (EditorState.request_quit)."""

        editor: Editor | None = None

        def _on_want_close(self, *args: object) -> None:  # rendercanvas's close hook
            if self.editor is not None and not self.editor.state.quit_requested:
                glfw.set_window_should_close(self._window, 0)
                self.editor.ask_to_quit()

    return EditorWindow


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


@contextlib.contextmanager
def private_display(seconds: float = 10.0) -> Iterator[None]:
    """An Xvfb server of our own for the time of the block (DISPLAY set to it): a
    screenshot needs no display of the user's. Xvfb picks a free display number and
    writes it to the pipe (-displayfd)."""
    server = shutil.which("Xvfb")
    if server is None:
        raise WindowError("cannot open a window: no display (DISPLAY is not set) and no "
                          "Xvfb to make one (Debian: apt-get install xvfb)")
    read, write = os.pipe()
    process = subprocess.Popen(
        [server, "-displayfd", str(write), "-screen", "0", "1400x900x24", "-nolisten",
         "tcp"], pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    try:
        ready, _, _ = select.select([read], [], [], seconds)
        number = os.read(read, 64).decode().strip() if ready else ""
        if not number.isdigit():
            raise WindowError("cannot open a window: Xvfb did not start")
        os.environ["DISPLAY"] = f":{number}"
        yield
    finally:
        os.close(read)
        os.environ.pop("DISPLAY", None)
        process.terminate()
        process.wait(seconds)


def open_window(title: str) -> object:
    """A glfw window; WindowError where there is no display to open one on."""
    if not has_display():
        raise WindowError("cannot open a window: no display (DISPLAY is not set); on a "
                          "server, run it under xvfb-run")
    canvas_class = _canvas_class()
    logger = logging.getLogger("rendercanvas")
    level = logger.level
    logger.setLevel(logging.CRITICAL)  # its own warning would repeat ours
    try:
        return canvas_class(size=WINDOW_SIZE, title=title, update_mode="ondemand",
                            max_fps=60)
    except Exception as error:  # glfw reports a failed init or window as RuntimeError
        raise WindowError(f"cannot open a window: {error}") from None
    finally:
        logger.setLevel(level)


def run_editor(session: Session, screenshot: Path | None = None) -> None:
    """Show the editor until it is closed; with `screenshot`, draw the scene and panels
    once settled, write the window's pixels there and close."""
    if screenshot is not None and not has_display():
        with private_display():
            try:
                _run(session, screenshot)
            finally:  # glfw lets go of the server before it stops, or Xlib aborts
                import glfw

                glfw.terminate()
    else:
        _run(session, screenshot)


def _run(session: Session, screenshot: Path | None) -> None:
    from rendercanvas.glfw import loop

    canvas = open_window(f"wgshlb - {session.path}")
    editor = Editor(session, canvas)
    canvas.editor = editor  # type: ignore[attr-defined]
    if editor.session.actors:
        editor.state.select("actor", 0)
    failures: list[BaseException] = []

    def capture() -> None:
        # Inside the loop, which has applied the window's size by now.
        try:
            write_png(screenshot, editor.screenshot() / 255.0)
        except BaseException as error:  # re-raised once the loop is done
            failures.append(error)
        finally:
            editor.state.quit_requested = True
            canvas.close()  # type: ignore[attr-defined]

    def watch() -> None:
        if not editor.closed and not canvas.get_closed():  # type: ignore[attr-defined]
            editor.poll_files()
            loop.call_later(WATCH_SECONDS, watch)

    loop.call_later(WATCH_SECONDS, watch)
    if screenshot is not None:
        loop.call_later(0.5, capture)
    try:
        loop.run()
    finally:
        editor.close()
    if failures:
        raise failures[0]
