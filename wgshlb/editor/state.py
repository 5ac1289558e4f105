"""The editor's state, apart from its window and GPU: the Session being edited, the
selection, the open dialog, the messages of the Errors panel, the undo step a drag keeps
open, and the shader files watched for hot reload. The panels and the inspector take it;
the app (editor/app.py) owns it. No imgui and no wgpu here. See README, "The editor".
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from wgshlb import files
from wgshlb.diagnostics import Diagnostic, DiagnosticError
from wgshlb.editor.watch import ShaderWatcher
from wgshlb.material import MaterialValueError, MaterialValuesError
from wgshlb.scene.build import RenderActor
from wgshlb.session import Session, SessionError

ShaderErrors = Callable[[], Mapping[str, list[Diagnostic]]]  # shader name -> why it failed


@dataclass
class Selection:
    kind: str = "actor"  # actor | light | camera
    index: int = 0


# --- the dialogs: each asks for one line of text, but the question before quitting ---


@dataclass
class OpenScene:
    text: str  # the scene file to open
    title: ClassVar[str] = "Open"


@dataclass
class SaveAs:
    text: str  # the path to save to
    title: ClassVar[str] = "Save as"


@dataclass
class AddObj:
    text: str  # the OBJ file of the new actor
    title: ClassVar[str] = "Add obj"


@dataclass
class RenameActor:
    index: int
    text: str  # the new name
    title: ClassVar[str] = "Rename actor"


@dataclass
class RenameMaterial:
    old: str
    text: str  # the new name
    title: ClassVar[str] = "Rename material"


@dataclass
class UnsavedChanges:
    """Quitting with unsaved changes: save and quit, quit, or cancel."""

    title: ClassVar[str] = "Unsaved"


TextDialog = OpenScene | SaveAs | AddObj | RenameActor | RenameMaterial
Dialog = TextDialog | UnsavedChanges


class EditorState:
    """What the editor edits and shows over `session`. `shader_errors` gives the shaders
    that failed to compile now (the renderer's); `on_change` is called after anything the
    viewport or the panels show changed (the app draws again)."""

    def __init__(self, session: Session, shader_errors: ShaderErrors,
                 on_change: Callable[[], None]) -> None:
        self.session = session
        self.shader_errors = shader_errors
        self.on_change = on_change
        self.selection = Selection()
        self.chosen_material: str | None = None  # picked in Assets; else the actor's
        self.dialog: Dialog | None = None
        self.messages: list[str] = []  # refused edits, failed saves and opens
        self.draw_errors: list[str] = []  # errors raised while drawing a frame
        self.quit_requested = False
        # Where named widgets were drawn in the last frame (x0, y0, x1, y1): for tests
        # and UI automation, which click them.
        self.rects: dict[str, tuple[float, float, float, float]] = {}
        self.watcher = ShaderWatcher(session.shader_files)
        self._group: ExitStack | None = None  # the open undo step of a drag, across frames

    # --- edits: every change goes through the Session, refusals are shown ---

    def apply(self, label: str, change: Callable[[], object], grouped: bool = False) -> bool:
        """Run one Session edit; a refusal is shown in the Errors panel, not raised. A
        `grouped` edit (a drag) joins the undo step opened by the first one, which stays
        open until `end_group` (the app calls it once no widget is active)."""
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
        self.on_change()
        return True

    def end_group(self) -> None:
        """Close the undo step a drag keeps open, if one is."""
        if self._group is not None:
            group, self._group = self._group, None
            group.close()

    def undo(self) -> None:
        if self._group is None and self.session.undo():
            self.on_change()

    def redo(self) -> None:
        if self._group is None and self.session.redo():
            self.on_change()

    # --- files ---

    def save(self, path: str | None = None) -> bool:
        try:
            self.session.save(path)
        except files.FileError as error:
            self.messages.append(f"save: {error}")
            return False
        return True

    def open_scene(self, path: str) -> None:
        """Edit the scene at `path` with this session's parse cache, root and memory
        budget; a scene with errors is refused, its errors shown, and the current one
        kept."""
        current = self.session
        try:
            session = Session.open(Path(path), cache=current.cache, root=current.root,
                                   memory_budget=current.memory_budget)
        except DiagnosticError as error:
            self.messages += [d.format().splitlines()[0] for d in error.diagnostics]
            return
        self.replace_session(session)

    def replace_session(self, session: Session) -> None:
        """Edit another scene (File > Open): the window and the renderer stay."""
        self.end_group()
        self.session = session
        self.watcher = ShaderWatcher(session.shader_files)
        self.selection, self.chosen_material = Selection(), None
        self.on_change()

    def reload_changed_files(self) -> None:
        """Reload the shader files changed since the last call through the Session: on
        failure the last good version keeps drawing, and the Errors panel shows why."""
        for path in self.watcher.changed():
            self.session.reload(path)
            self.on_change()

    def request_quit(self) -> None:
        """Quit now, or ask first when there are unsaved changes."""
        if self.session.has_unsaved_changes:
            self.dialog = UnsavedChanges()
        else:
            self.quit_requested = True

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
        if self.chosen_material in self.session.materials:
            return self.chosen_material
        if self.selected_actor() is None:
            return None
        return self.session.material_name(self.selection.index)

    def diagnostics(self) -> Iterator[Diagnostic]:
        """Every problem the Errors panel lists that has a file position: reloads that
        failed (the last good version is drawing), then shaders that failed to compile."""
        for found in self.session.broken.values():
            yield from found
        for found in self.shader_errors().values():
            yield from found

    def clear_messages(self) -> None:
        self.messages.clear()
        self.draw_errors.clear()

