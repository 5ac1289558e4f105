"""The editor's state without a window or a GPU: File > Open keeps the session's parse
cache (and its root and memory budget) and refuses a broken scene at its line, dialogs
are types that finish through the Session, a drag is one undo step, and quitting with
unsaved changes asks first."""

from __future__ import annotations

from pathlib import Path

import pytest

from wgshlb.editor.state import EditorState, RenameActor, RenameMaterial, UnsavedChanges
from wgshlb.language.cache import ParseCache
from wgshlb.session import Session

FLAT = """Shader Flat
{
    Property { float gain {1} (0, 1) }
    Method { color MainShader() { return vec4(material.gain); } }
}
"""
SCENE = """shaders = ["shaders"]

[materials.red]
shader = "Flat"

[materials.green]
shader = "Flat"
gain = 0.5

[[actors]]
name = "box"
mesh = "box"
material = "green"
"""
BUDGET = 64 * 1024 * 1024


def write_scene(folder: Path, text: str = SCENE) -> Path:
    (folder / "shaders").mkdir(exist_ok=True)
    (folder / "shaders" / "flat.shlb").write_text(FLAT)
    path = folder / "scene.toml"
    path.write_text(text)
    return path


def editor_state(session: Session) -> tuple[EditorState, list[int]]:
    """A state over `session`, with no shader errors, and the list its change calls
    append to."""
    changes: list[int] = []
    return EditorState(session, dict, lambda: changes.append(1)), changes


def test_file_open_keeps_the_parse_cache_root_and_budget(tmp_path: Path) -> None:
    cache = ParseCache(tmp_path / "cache")
    scene = write_scene(tmp_path)
    state, changes = editor_state(Session.open(scene, cache=cache, root=tmp_path,
                                               memory_budget=BUDGET))
    misses = cache.misses
    assert misses > 0 and cache.hits == 0  # the first open parsed the shader file
    state.open_scene(str(scene))
    # The reopened scene's shaders came from the same cache, with nothing parsed again.
    assert cache.hits == misses and cache.misses == misses
    assert state.session.cache is cache
    assert (state.session.root, state.session.memory_budget) == (tmp_path, BUDGET)
    assert changes and not state.messages


def test_file_open_of_a_broken_scene_keeps_the_current_one(tmp_path: Path) -> None:
    session = Session.open(write_scene(tmp_path))
    state, _ = editor_state(session)
    broken_text = SCENE.replace('shader = "Flat"\ngain', 'shader = "Nope"\ngain')
    broken = tmp_path / "broken.toml"
    broken.write_text(broken_text)
    line = broken_text.splitlines().index('shader = "Nope"') + 1
    state.open_scene(str(broken))
    assert state.session is session
    assert len(state.messages) == 1
    message = state.messages[0]
    assert message.startswith(f"{broken}:{line}:") and ": error: " in message
    assert "Nope" in message
    assert "Traceback" not in message and "internal error" not in message


def test_dialogs_finish_through_the_session(tmp_path: Path) -> None:
    pytest.importorskip("imgui_bundle", reason="the editor's imgui-bundle is not installed")
    from wgshlb.editor.panels import finish_dialog

    state, _ = editor_state(Session.open(write_scene(tmp_path)))
    session = state.session
    steps = len(session.undo_labels)
    finish_dialog(state, RenameMaterial("green", "lime"))
    assert list(session.materials) == ["red", "lime"]
    assert session.material_name(0) == "lime"
    finish_dialog(state, RenameActor(0, "crate"))
    assert session.actors[0].name == "crate" and session.scene.actors[0].name == "crate"
    assert len(session.undo_labels) == steps + 2
    # A refused rename changes nothing and says why, under the edit's label.
    finish_dialog(state, RenameMaterial("lime", "red"))
    assert list(session.materials) == ["red", "lime"]
    assert len(session.undo_labels) == steps + 2
    assert len(state.messages) == 1 and state.messages[0].startswith("rename lime: ")
    assert "red" in state.messages[0].removeprefix("rename lime: ")
    assert "Traceback" not in state.messages[0]


def test_a_grouped_drag_is_one_undo_step(tmp_path: Path) -> None:
    state, _ = editor_state(Session.open(write_scene(tmp_path)))
    session = state.session
    steps = len(session.undo_labels)
    for gain in (0.2, 0.4, 0.6):
        assert state.apply("drag gain", lambda g=gain: session.set_value("red", "gain", g),
                           grouped=True)
    state.undo()  # ignored while the drag is still going on
    assert float(session.materials["red"]["gain"]) == pytest.approx(0.6)
    state.end_group()
    assert session.undo_labels[steps:] == ["drag gain"]
    state.undo()
    assert float(session.materials["red"]["gain"]) == 1.0


def test_quit_asks_first_only_with_unsaved_changes(tmp_path: Path) -> None:
    state, _ = editor_state(Session.open(write_scene(tmp_path)))
    state.request_quit()
    assert state.quit_requested and state.dialog is None
    state, _ = editor_state(Session.open(write_scene(tmp_path)))
    assert state.apply("set gain", lambda: state.session.set_value("red", "gain", 0.3))
    state.request_quit()
    assert not state.quit_requested and isinstance(state.dialog, UnsavedChanges)
