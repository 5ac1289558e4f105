"""Undo and redo for the Session: edit groups made one step, their labels, the saved
mark, and a way to move every record to new terms (a reload, a save elsewhere) without
reaching into the steps (README, "The Session")."""

from __future__ import annotations

import itertools
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, TypeVar

R = TypeVar("R")  # a record


class Record(ABC):
    """A record of some state that `same` compares by its own rule."""

    @abstractmethod
    def same_as(self, other: Record) -> bool: ...


def same(a: object, b: object) -> bool:
    """Exact equality of records: floats by their bits (-0.0 is not 0.0), containers item
    by item, Records by their own rule, any other object by identity."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return a.hex() == b.hex()  # type: ignore[union-attr]
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(map(same, a, b))  # type: ignore[arg-type]
    if isinstance(a, dict):
        return list(a) == list(b) and all(same(a[k], b[k]) for k in a)  # type: ignore[index]
    if isinstance(a, Record):
        return a.same_as(b)  # type: ignore[arg-type]
    if isinstance(a, str | int | bool | type(None)):
        return a == b
    return a is b


@dataclass
class _Part:
    """One piece of state a step changed, with how to capture and put it back."""

    capture: Callable[[], Any]
    apply: Callable[[Any], None]
    before: object
    after: object = None


@dataclass
class _Step:
    label: str
    number: int
    # Keyed by what the part is of; a part holds its object, so an id() in a key stays
    # that object's while the step lives.
    parts: dict[tuple, _Part] = field(default_factory=dict)


class History:
    """The undo and redo steps. Each `group` is one step of everything `touch`ed inside
    it, kept only if something differs (`same`) from before."""

    def __init__(self) -> None:
        self._undo: list[_Step] = []
        self._redo: list[_Step] = []
        self._open: _Step | None = None
        self._numbers = itertools.count(1)
        self._saved = 0  # the number of the step on top of the undo list when saved

    @property
    def undo_labels(self) -> list[str]:
        """The labels of the steps undo would go back through, oldest first."""
        return [step.label for step in self._undo]

    @property
    def redo_labels(self) -> list[str]:
        """The labels of the steps redo would go forward through, next first."""
        return [step.label for step in reversed(self._redo)]

    @property
    def at_saved(self) -> bool:
        """Whether the state is the one `mark_saved` marked."""
        return self._top() == self._saved

    def mark_saved(self) -> None:
        self._saved = self._top()

    def _top(self) -> int:
        return self._undo[-1].number if self._undo else 0

    @contextmanager
    def group(self, label: str) -> Iterator[None]:
        """Make everything touched inside one step named `label`; groups nest into the
        outermost one. What was done before an exception stays, as that step."""
        if self._open is not None:
            yield
            return
        self._open = _Step(label, next(self._numbers))
        try:
            yield
        finally:
            self._close()

    def _close(self) -> None:
        step, self._open = self._open, None
        assert step is not None
        for part in step.parts.values():
            part.after = part.capture()
        step.parts = {k: p for k, p in step.parts.items() if not same(p.before, p.after)}
        if step.parts:
            self._undo.append(step)
            self._redo.clear()

    def require_closed(self, what: str) -> None:
        """Refuse `what` (a RuntimeError) inside an open group."""
        if self._open is not None:
            raise RuntimeError(f"cannot {what} inside the edit '{self._open.label}'")

    def touch(self, key: tuple, capture: Callable[[], R], apply: Callable[[R], None]) -> None:
        """Capture a piece of state before the open group first changes it."""
        assert self._open is not None, "edits happen inside a group"
        if key not in self._open.parts:
            self._open.parts[key] = _Part(capture, apply, capture())

    def undo(self) -> bool:
        """Go back one step; False when there is none."""
        self.require_closed("undo")
        if not self._undo:
            return False
        step = self._undo.pop()
        for part in reversed(step.parts.values()):
            part.apply(part.before)
        self._redo.append(step)
        return True

    def redo(self) -> bool:
        """Go forward one undone step; False when there is none."""
        self.require_closed("redo")
        if not self._redo:
            return False
        step = self._redo.pop()
        for part in step.parts.values():
            part.apply(part.after)
        self._undo.append(step)
        return True

    def map_records(self, change: Callable[[object], object]) -> None:
        """Replace every record of every step, before and after, by `change(record)`."""
        for step in self._undo + self._redo:
            for part in step.parts.values():
                part.before = change(part.before)
                part.after = change(part.after)
