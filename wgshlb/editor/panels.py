"""The editor's panels but the inspector: the menu bar, Hierarchy (actors, lights,
camera), Assets (materials and shaders with their status), Errors, and the dialogs (open,
save as, rename, quit with unsaved changes). Each is built every frame from the Session."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from imgui_bundle import imgui

from wgshlb import files
from wgshlb.diagnostics import DiagnosticError
from wgshlb.scene.meshes import BUILTIN_MESHES
from wgshlb.session import Session

if TYPE_CHECKING:
    from wgshlb.editor.app import Editor, Layout

# The panels stay where the layout puts them (Godot's docks, without dragging them).
FIXED = (imgui.WindowFlags_.no_move | imgui.WindowFlags_.no_resize
         | imgui.WindowFlags_.no_collapse)
MATERIAL_PAYLOAD = "wgshlb-material"  # drag and drop of a material, by its index
LIGHT_TYPES = ("directional", "point", "spot")


def place(x: float, y: float, w: float, h: float) -> None:
    imgui.set_next_window_pos((x, y))
    imgui.set_next_window_size((w, h))


def begin(name: str, layout: Layout) -> None:
    place(*layout.rect(name))
    imgui.begin(name, None, FIXED)


# --- the menu bar and file commands ---


def menu_bar(editor: Editor) -> None:
    if not imgui.begin_main_menu_bar():
        return
    if imgui.begin_menu("File"):
        if imgui.menu_item("Open...", "", False)[0]:
            editor.dialog = ("open", str(editor.session.path))
        if imgui.menu_item("Save", "Ctrl+S", False)[0]:
            save(editor)
        if imgui.menu_item("Save As...", "", False)[0]:
            editor.dialog = ("save as", str(editor.session.path))
        imgui.separator()
        if imgui.menu_item("Quit", "", False)[0]:
            request_quit(editor)
        imgui.end_menu()
    if imgui.begin_menu("Edit"):
        undo, redo = editor.session.undo_labels, editor.session.redo_labels
        if imgui.menu_item(f"Undo {undo[-1] if undo else ''}", "Ctrl+Z", False,
                           bool(undo))[0]:
            editor.undo()
        if imgui.menu_item(f"Redo {redo[-1] if redo else ''}", "Ctrl+Shift+Z", False,
                           bool(redo))[0]:
            editor.redo()
        imgui.end_menu()
    imgui.end_main_menu_bar()


def save(editor: Editor, path: str | None = None) -> bool:
    try:
        editor.session.save(path)
    except files.FileError as error:
        editor.messages.append(f"save: {error}")
        return False
    return True


def open_scene(editor: Editor, path: str) -> None:
    """Replace the session with the scene at `path`; a scene with errors is refused, its
    errors shown, and the current one kept."""
    try:
        session = Session.open(Path(path), root=editor.session.root)
    except DiagnosticError as error:
        editor.messages += [d.format().splitlines()[0] for d in error.diagnostics]
        return
    editor.replace_session(session)


def request_quit(editor: Editor) -> None:
    """Quit now, or ask first when there are unsaved changes."""
    if editor.session.has_unsaved_changes:
        editor.dialog = ("unsaved", "")
    else:
        editor.quit_requested = True


def dialogs(editor: Editor) -> None:
    """The one dialog open, if any: a path to open or save to, a new name, or the
    question before quitting with unsaved changes."""
    if editor.dialog is None:
        return
    kind, text = editor.dialog
    title = f"{kind.capitalize()}###dialog"
    imgui.open_popup(title)
    center = imgui.get_main_viewport().get_center()
    imgui.set_next_window_pos(center, imgui.Cond_.always, (0.5, 0.5))
    if not imgui.begin_popup_modal(title, None, imgui.WindowFlags_.always_auto_resize)[0]:
        return
    if kind == "unsaved":
        imgui.text(f"{editor.session.path} has unsaved changes.")
        if imgui.button("Save and quit") and save(editor):
            editor.quit_requested = True
        imgui.same_line()
        if imgui.button("Quit without saving"):
            editor.quit_requested = True
        imgui.same_line()
        if imgui.button("Cancel"):
            editor.dialog = None
    else:
        imgui.set_next_item_width(420)
        if imgui.is_window_appearing():
            imgui.set_keyboard_focus_here()
        entered, text = imgui.input_text("##text", text,
                                         imgui.InputTextFlags_.enter_returns_true)
        editor.dialog = (kind, text)
        if imgui.button("OK") or entered:
            editor.dialog = None
            finish_dialog(editor, kind, text)
        imgui.same_line()
        if imgui.button("Cancel"):
            editor.dialog = None
    if editor.dialog is None or editor.quit_requested:
        imgui.close_current_popup()
    imgui.end_popup()


def finish_dialog(editor: Editor, kind: str, text: str) -> None:
    session = editor.session
    if kind == "open":
        open_scene(editor, text)
    elif kind == "save as":
        save(editor, text)
    elif kind.startswith("rename material "):
        old = kind.removeprefix("rename material ")
        editor.apply(f"rename {old}", lambda: session.rename_material(old, text))
    elif kind.startswith("rename actor "):
        index = int(kind.removeprefix("rename actor "))
        editor.apply("rename actor", lambda: session.rename_actor(index, text))
    elif kind == "add obj":
        add_actor(editor, text)


# --- hierarchy ---


def unique(name: str, taken: set[str]) -> str:
    """`name`, or `name 2`, `name 3`... whichever is free."""
    if name not in taken:
        return name
    number = 2
    while f"{name} {number}" in taken:
        number += 1
    return f"{name} {number}"


def add_actor(editor: Editor, mesh: str) -> None:
    session = editor.session
    if not session.materials:
        editor.messages.append("add actor: the scene has no material to give it")
        return
    material = next(iter(session.materials))
    selected = editor.selected_actor()
    if selected is not None:
        material = next(n for n, m in session.materials.items() if m is selected.material)
    name = unique(Path(mesh).stem, {a.name for a in session.actors})
    if editor.apply(f"add {name}", lambda: session.add_actor(name, mesh, material)):
        editor.select("actor", len(session.actors) - 1)


def material_target(editor: Editor, actor: int) -> None:
    """Make the last item accept a material dragged from the Assets panel."""
    if imgui.begin_drag_drop_target():
        payload = imgui.accept_drag_drop_payload_py_id(MATERIAL_PAYLOAD)
        if payload is not None:
            names = list(editor.session.materials)
            name = names[payload.data_id]
            editor.apply(f"assign {name}", lambda: editor.session.assign(actor, name))
        imgui.end_drag_drop_target()


def visible_rows(count: int) -> Iterator[int]:
    """The rows of a long list that the window shows now, to be drawn as they come
    (imgui's list clipper measures the first): a scene of thousands of actors costs the
    rows on screen, not all of them."""
    clipper = imgui.ListClipper()
    clipper.begin(count)
    while clipper.step():
        yield from range(clipper.display_start, clipper.display_end)


def hierarchy(editor: Editor, layout: Layout) -> None:
    session = editor.session
    begin("Hierarchy", layout)
    imgui.separator_text("Actors")
    actors = list(session.actors)
    for index in visible_rows(len(actors)):
        actor = actors[index]
        imgui.push_id(f"actor{index}")
        changed, visible = imgui.checkbox("##visible", actor.visible)
        editor.mark(f"visible:{actor.name}")
        if changed:
            editor.apply("show/hide", lambda i=index, v=visible: session.set_visible(i, v))
        imgui.same_line()
        selected = editor.selection.kind == "actor" and editor.selection.index == index
        if imgui.selectable(actor.name, selected)[0]:
            editor.select("actor", index)
        editor.mark(f"actor:{actor.name}")
        material_target(editor, index)
        if imgui.begin_popup_context_item():
            if imgui.menu_item("Rename...", "", False)[0]:
                editor.dialog = (f"rename actor {index}", actor.name)
            if imgui.menu_item("Delete", "", False)[0]:
                editor.apply(f"delete {actor.name}", lambda i=index: session.remove_actor(i))
            imgui.end_popup()
        imgui.pop_id()
    if imgui.button("Add actor"):
        imgui.open_popup("add actor")
    if imgui.begin_popup("add actor"):
        for mesh in BUILTIN_MESHES:
            if imgui.menu_item(mesh, "", False)[0]:
                add_actor(editor, mesh)
        if imgui.menu_item("OBJ file...", "", False)[0]:
            editor.dialog = ("add obj", "")
        imgui.end_popup()
    imgui.same_line()
    if imgui.button("Delete actor") and editor.selected_actor() is not None:
        index = editor.selection.index
        editor.apply("delete actor", lambda: session.remove_actor(index))
    imgui.separator_text("Lights")
    for index, light in enumerate(list(session.scene.lights)):
        imgui.push_id(f"light{index}")
        changed, on = imgui.checkbox("##on", light.on)
        editor.mark(f"light on:{index}")
        if changed:
            editor.apply("light on/off", lambda i=index, v=on: session.set_light(i, on=v))
        imgui.same_line()
        selected = editor.selection.kind == "light" and editor.selection.index == index
        if imgui.selectable(f"Light {index} ({light.type})", selected)[0]:
            editor.select("light", index)
        imgui.pop_id()
    if imgui.button("Add light") and editor.apply("add light",
                                                  lambda: session.add_light("point")):
        editor.select("light", len(session.scene.lights) - 1)
    imgui.same_line()
    if imgui.button("Delete light") and editor.selection.kind == "light":
        index = editor.selection.index
        editor.apply("delete light", lambda: session.remove_light(index))
    imgui.separator_text("Camera")
    if imgui.selectable("Camera", editor.selection.kind == "camera")[0]:
        editor.select("camera", 0)
    imgui.end()


# --- assets ---


def assets(editor: Editor, layout: Layout) -> None:
    session = editor.session
    begin("Assets", layout)
    imgui.separator_text("Materials")
    names = list(session.materials)
    for index in visible_rows(len(names)):
        name = names[index]
        chosen = editor.material_name() == name
        if imgui.selectable(f"{name}  ({session.materials[name].shader.name})", chosen)[0]:
            editor.chosen_material = name
        editor.mark(f"material:{name}")
        if imgui.begin_drag_drop_source():
            imgui.set_drag_drop_payload_py_id(MATERIAL_PAYLOAD, index)
            imgui.text(name)
            imgui.end_drag_drop_source()
    shaders = sorted(session.library.shaders)
    if imgui.button("New") and shaders:
        name = unique("material", set(names))
        if editor.apply(f"new {name}", lambda: session.add_material(name, shaders[0])):
            editor.chosen_material = name
    current = editor.material_name()
    if current is not None:
        imgui.same_line()
        if imgui.button("Duplicate"):
            copy = unique(f"{current} copy", set(names))
            material = session.materials[current]
            values = {p.name: material[p.name] for p in material.shader.declarations()}
            if editor.apply(f"duplicate {current}", lambda: session.add_material(
                    copy, material.shader.name, values)):
                editor.chosen_material = copy
        imgui.same_line()
        if imgui.button("Rename"):
            editor.dialog = (f"rename material {current}", current)
        imgui.same_line()
        if imgui.button("Delete"):
            editor.apply(f"delete {current}", lambda: session.remove_material(current))
    imgui.separator_text("Shaders")
    failed = {d.path for found in editor.session.broken.values() for d in found}
    for name in shaders:
        shader = session.library.shaders[name]
        errors = editor.renderer.shader_errors.get(name)
        if errors:
            status = f"error: {errors[0].message}"
        elif shader.source.path in failed:
            status = "reload failed (see Errors)"
        else:
            status = "ok"
        imgui.text(f"{name}: {status}")
    imgui.end()


# --- errors ---


def errors(editor: Editor, layout: Layout) -> None:
    begin("Errors", layout)
    lines = [d.format().splitlines()[0] for d in editor.diagnostics()]
    lines += editor.draw_errors.messages + editor.messages
    if not lines:
        imgui.text_disabled("no errors")
    for line in lines:
        imgui.text_wrapped(line)
    if editor.messages and imgui.button("Clear messages"):
        editor.messages.clear()
        editor.draw_errors.messages.clear()
    imgui.end()
