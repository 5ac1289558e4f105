"""What the Session keeps does not grow with edits: 1,000 actors and 1,000 materials added
and removed leave no entry for them in any table of the Session, its History or the
objects it holds, and nothing keeps them alive, once the history can no longer bring them
back; undo and redo still work after."""

from __future__ import annotations

import gc
import weakref
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
from conftest import ROOT

from wgshlb.session import Session

COUNT = 1000
TABLES = (dict, list, set, weakref.WeakKeyDictionary, weakref.WeakValueDictionary,
          weakref.WeakSet)


def holders(session: Session) -> dict[str, object]:
    """The Session, its History and each wgshlb object the Session holds directly."""
    found: dict[str, object] = {"session": session, "history": session.history}
    for name, value in vars(session).items():
        if type(value).__module__.startswith("wgshlb.") and hasattr(value, "__dict__"):
            found.setdefault(name, value)
    return found


def table_sizes(session: Session) -> dict[str, int]:
    """The size of every table (dict, list, set, weak mapping) the holders keep."""
    gc.collect()  # weak tables drop what nothing else holds
    return {f"{owner}.{name}": len(value)  # type: ignore[arg-type]
            for owner, holder in holders(session).items()
            for name, value in vars(holder).items() if isinstance(value, TABLES)}


@contextmanager
def all_gone(session: Session) -> Iterator[list[weakref.ref]]:
    """Refs to fill with what the block adds; afterwards none may be alive, and every
    table must be back to its size before."""
    before = table_sizes(session)
    refs: list[weakref.ref] = []
    yield refs
    assert len(refs) >= COUNT
    assert table_sizes(session) == before
    assert [ref for ref in refs if ref() is not None] == []


def add_and_remove_actors(session: Session, refs: list[weakref.ref]) -> None:
    """Add COUNT actors on a mesh the scene does not use (so the mesh cache would grow
    too), then remove them."""
    for index in range(COUNT):
        drawn = session.add_actor(f"extra {index}", "torus", "toon", tessellation=7,
                                  position=(index * 0.01, 0.0, 0.0))
        refs += [weakref.ref(drawn), weakref.ref(drawn.mesh)]
        assert drawn.model is session.scene.actors[-1]
        refs.append(weakref.ref(drawn.model))
        assert session.material_name(drawn) == "toon"
    for index in range(COUNT):
        session.remove_actor(f"extra {index}")


def add_and_remove_materials(session: Session, refs: list[weakref.ref],
                             count: int = COUNT) -> None:
    for index in range(count):
        refs.append(weakref.ref(session.add_material(f"extra{index}", "Toon",
                                                     {"fullThreshold": 0.5})))
    for index in range(count):
        session.remove_material(f"extra{index}")


@pytest.fixture
def demo() -> Session:
    session = Session.open(ROOT / "assets/scenes/demo.toml")
    # What grows with the library, not with edits, made once: a shader's default values.
    with session.edit("warm up"):
        add_and_remove_materials(session, [], count=1)
    session.set_value("phong", "Shine", 37.5)  # a step to undo and redo afterwards
    return session


def assert_undo_and_redo_work(session: Session, names: list[str]) -> None:
    assert [a.name for a in session.actors] == names
    assert [a.name for a in session.scene.actors] == names
    assert all(d.model is m for d, m in zip(session.actors, session.scene.actors, strict=True))
    assert session.undo_labels == ["set phong.Shine"]
    assert session.undo() and session.materials["phong"]["Shine"] != 37.5
    assert session.redo() and session.materials["phong"]["Shine"] == 37.5
    session.rename_actor(0, "renamed")
    assert session.material_name("renamed") == session.scene.actors[0].material
    assert session.undo() and session.actors[0].name == names[0]
    assert session.scene.actors[0].name == names[0]


@pytest.mark.parametrize("edits", [add_and_remove_actors, add_and_remove_materials])
def test_edits_in_one_group_leave_no_entry(demo: Session, edits) -> None:
    """Added and removed inside one edit: no step is kept, so nothing may hold them."""
    names = [a.name for a in demo.actors]
    with all_gone(demo) as refs, demo.edit("many"):
        edits(demo, refs)
    assert_undo_and_redo_work(demo, names)


@pytest.mark.parametrize("edits", [add_and_remove_actors, add_and_remove_materials])
def test_edits_undone_and_replaced_leave_no_entry(demo: Session, edits) -> None:
    """Each edit its own step, all undone (the first step too), then that first edit
    made again clears the redo list: the history can no longer bring them back, so
    nothing may hold them."""
    names = [a.name for a in demo.actors]
    loaded = Session.open(ROOT / "assets/scenes/demo.toml").materials["phong"]["Shine"]
    with all_gone(demo) as refs:
        edits(demo, refs)
        assert len(demo.undo_labels) == 2 * COUNT + 1
        while demo.undo():
            pass
        assert demo.materials["phong"]["Shine"] == loaded and len(demo.actors) == len(names)
        demo.set_value("phong", "Shine", 37.5)
    assert_undo_and_redo_work(demo, names)
