"""The editor's panels but the inspector: the menu bar, Hierarchy (actors, lights,
camera), Assets (materials and shaders with their status), Errors, and the dialogs. Each
is built every frame from an EditorState (editor/state.py). See README, "The editor"."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from imgui_bundle import imgui

from wgshlb.editor.layout import Layout, begin, mark
from wgshlb.editor.state import (
    AddObj,
    EditorState,
    OpenScene,
    RenameActor,
    RenameMaterial,
    SaveAs,
    TextDialog,
    UnsavedChanges,
)
from wgshlb.scene.meshes import BUILTIN_MESHES

MATERIAL_PAYLOAD = "wgshlb-material"  # drag and drop of a material, by its index


# --- the menu bar and the dialogs ---


def menu_bar(state: EditorState) -> None:
    if not imgui.begin_main_menu_bar():
        return
    if imgui.begin_menu("File"):
        if imgui.menu_item("Open...", "", False)[0]:
            state.dialog = OpenScene(str(state.session.path))
        if imgui.menu_item("Save", "Ctrl+S", False)[0]:
            state.save()
        if imgui.menu_item("Save As...", "", False)[0]:
            state.dialog = SaveAs(str(state.session.path))
        imgui.separator()
        if imgui.menu_item("Quit", "", False)[0]:
            state.request_quit()
        imgui.end_menu()
    if imgui.begin_menu("Edit"):
        undo, redo = state.session.undo_labels, state.session.redo_labels
        if imgui.menu_item(f"Undo {undo[-1] if undo else ''}", "Ctrl+Z", False,
                           bool(undo))[0]:
            state.undo()
        if imgui.menu_item(f"Redo {redo[-1] if redo else ''}", "Ctrl+Shift+Z", False,
                           bool(redo))[0]:
            state.redo()
        imgui.end_menu()
    imgui.end_main_menu_bar()


def dialogs(state: EditorState) -> None:
    """The one dialog open, if any: a path to open or save to, a new name, or the
    question before quitting with unsaved changes."""
    dialog = state.dialog
    if dialog is None:
        return
    title = f"{dialog.title}###dialog"
    imgui.open_popup(title)
    center = imgui.get_main_viewport().get_center()
    imgui.set_next_window_pos(center, imgui.Cond_.always, (0.5, 0.5))
    if not imgui.begin_popup_modal(title, None, imgui.WindowFlags_.always_auto_resize)[0]:
        return
    if isinstance(dialog, UnsavedChanges):
        imgui.text(f"{state.session.path} has unsaved changes.")
        if imgui.button("Save and quit") and state.save():
            state.quit_requested = True
        imgui.same_line()
        if imgui.button("Quit without saving"):
            state.quit_requested = True
        imgui.same_line()
        if imgui.button("Cancel"):
            state.dialog = None
    else:
        imgui.set_next_item_width(420)
        if imgui.is_window_appearing():
            imgui.set_keyboard_focus_here()
        entered, dialog.text = imgui.input_text("##text", dialog.text,
                                                imgui.InputTextFlags_.enter_returns_true)
        if imgui.button("OK") or entered:
            state.dialog = None
            finish_dialog(state, dialog)
        imgui.same_line()
        if imgui.button("Cancel"):
            state.dialog = None
    if state.dialog is None or state.quit_requested:
        imgui.close_current_popup()
    imgui.end_popup()


def finish_dialog(state: EditorState, dialog: TextDialog) -> None:
    """Do what the dialog asked for, with the text entered."""
    session, text = state.session, dialog.text
    match dialog:
        case OpenScene():
            state.open_scene(text)
        case SaveAs():
            state.save(text)
        case RenameMaterial(old=old):
            state.apply(f"rename {old}", lambda: session.rename_material(old, text))
        case RenameActor(index=index):
            state.apply("rename actor", lambda: session.rename_actor(index, text))
        case AddObj():
            add_actor(state, text)


# --- hierarchy ---


def unique(name: str, taken: set[str]) -> str:
    """`name`, or `name 2`, `name 3`... whichever is free."""
    if name not in taken:
        return name
    number = 2
    while f"{name} {number}" in taken:
        number += 1
    return f"{name} {number}"


def add_actor(state: EditorState, mesh: str) -> None:
    session = state.session
    if not session.materials:
        state.messages.append("add actor: the scene has no material to give it")
        return
    material = next(iter(session.materials))
    if state.selected_actor() is not None:
        material = session.material_name(state.selection.index)
    name = unique(Path(mesh).stem, {a.name for a in session.actors})
    if state.apply(f"add {name}", lambda: session.add_actor(name, mesh, material)):
        state.select("actor", len(session.actors) - 1)


def material_target(state: EditorState, actor: int) -> None:
    """Make the last item accept a material dragged from the Assets panel."""
    if imgui.begin_drag_drop_target():
        payload = imgui.accept_drag_drop_payload_py_id(MATERIAL_PAYLOAD)
        if payload is not None:
            names = list(state.session.materials)
            name = names[payload.data_id]
            state.apply(f"assign {name}", lambda: state.session.assign(actor, name))
        imgui.end_drag_drop_target()


def visible_rows(count: int) -> Iterator[int]:
    """The rows of a long list that the window shows now, to be drawn as they come
    (imgui's list clipper measures the first): a scene of thousands of actors costs the
    rows on screen, not all of them."""
    clipper = imgui.ListClipper()
    clipper.begin(count)
    while clipper.step():
        yield from range(clipper.display_start, clipper.display_end)


def hierarchy(state: EditorState, layout: Layout) -> None:
    session = state.session
    begin("Hierarchy", layout)
    imgui.separator_text("Actors")
    actors = list(session.actors)
    for index in visible_rows(len(actors)):
        actor = actors[index]
        imgui.push_id(f"actor{index}")
        changed, visible = imgui.checkbox("##visible", actor.visible)
        mark(state.rects, f"visible:{actor.name}")
        if changed:
            state.apply("show/hide", lambda i=index, v=visible: session.set_visible(i, v))
        imgui.same_line()
        selected = state.selection.kind == "actor" and state.selection.index == index
        if imgui.selectable(actor.name, selected)[0]:
            state.select("actor", index)
        mark(state.rects, f"actor:{actor.name}")
        material_target(state, index)
        if imgui.begin_popup_context_item():
            if imgui.menu_item("Rename...", "", False)[0]:
                state.dialog = RenameActor(index, actor.name)
            if imgui.menu_item("Delete", "", False)[0]:
                state.apply(f"delete {actor.name}", lambda i=index: session.remove_actor(i))
            imgui.end_popup()
        imgui.pop_id()
    if imgui.button("Add actor"):
        imgui.open_popup("add actor")
    if imgui.begin_popup("add actor"):
        for mesh in BUILTIN_MESHES:
            if imgui.menu_item(mesh, "", False)[0]:
                add_actor(state, mesh)
        if imgui.menu_item("OBJ file...", "", False)[0]:
            state.dialog = AddObj("")
        imgui.end_popup()
    imgui.same_line()
    if imgui.button("Delete actor") and state.selected_actor() is not None:
        index = state.selection.index
        state.apply("delete actor", lambda: session.remove_actor(index))
    imgui.separator_text("Lights")
    for index, light in enumerate(list(session.scene.lights)):
        imgui.push_id(f"light{index}")
        changed, on = imgui.checkbox("##on", light.on)
        mark(state.rects, f"light on:{index}")
        if changed:
            state.apply("light on/off", lambda i=index, v=on: session.set_light(i, on=v))
        imgui.same_line()
        selected = state.selection.kind == "light" and state.selection.index == index
        if imgui.selectable(f"Light {index} ({light.type})", selected)[0]:
            state.select("light", index)
        imgui.pop_id()
    if imgui.button("Add light") and state.apply("add light",
                                                 lambda: session.add_light("point")):
        state.select("light", len(session.scene.lights) - 1)
    imgui.same_line()
    if imgui.button("Delete light") and state.selection.kind == "light":
        index = state.selection.index
        state.apply("delete light", lambda: session.remove_light(index))
    imgui.separator_text("Camera")
    if imgui.selectable("Camera", state.selection.kind == "camera")[0]:
        state.select("camera", 0)
    imgui.end()


# --- assets ---


def assets(state: EditorState, layout: Layout) -> None:
    session = state.session
    begin("Assets", layout)
    imgui.separator_text("Materials")
    names = list(session.materials)
    for index in visible_rows(len(names)):
        name = names[index]
        chosen = state.material_name() == name
        if imgui.selectable(f"{name}  ({session.materials[name].shader.name})", chosen)[0]:
            state.chosen_material = name
        mark(state.rects, f"material:{name}")
        if imgui.begin_drag_drop_source():
            imgui.set_drag_drop_payload_py_id(MATERIAL_PAYLOAD, index)
            imgui.text(name)
            imgui.end_drag_drop_source()
    shaders = sorted(session.library.shaders)
    if imgui.button("New") and shaders:
        name = unique("material", set(names))
        if state.apply(f"new {name}", lambda: session.add_material(name, shaders[0])):
            state.chosen_material = name
    current = state.material_name()
    if current is not None:
        imgui.same_line()
        if imgui.button("Duplicate"):
            copy = unique(f"{current} copy", set(names))
            material = session.materials[current]
            values = {p.name: material[p.name] for p in material.shader.declarations()}
            if state.apply(f"duplicate {current}", lambda: session.add_material(
                    copy, material.shader.name, values)):
                state.chosen_material = copy
        imgui.same_line()
        if imgui.button("Rename"):
            state.dialog = RenameMaterial(current, current)
        imgui.same_line()
        if imgui.button("Delete"):
            state.apply(f"delete {current}", lambda: session.remove_material(current))
    imgui.separator_text("Shaders")
    failed = {d.path for found in state.session.broken.values() for d in found}
    for name in shaders:
        shader = session.library.shaders[name]
        errors = state.shader_errors().get(name)
        if errors:
            status = f"error: {errors[0].message}"
        elif shader.source.path in failed:
            status = "reload failed (see Errors)"
        else:
            status = "ok"
        imgui.text(f"{name}: {status}")
    imgui.end()


# --- errors ---


def errors(state: EditorState, layout: Layout) -> None:
    begin("Errors", layout)
    lines = [d.format().splitlines()[0] for d in state.diagnostics()]
    lines += state.draw_errors + state.messages
    if not lines:
        imgui.text_disabled("no errors")
    for line in lines:
        imgui.text_wrapped(line)
    if state.messages and imgui.button("Clear messages"):
        state.clear_messages()
    imgui.end()
