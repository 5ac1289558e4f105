"""The memory budget of one load: what a scene's textures, meshes and BVHs may take
together, checked before each item's memory is taken (README, "Memory budget").

Each item is reserved under a key (items shared by several users are counted once) with
the bytes it keeps and, for the time it is being built, the bytes its building passes
through; an item that would take the total over the limit is refused with a message that
names the largest items. A load runs with its budget active (`with budget.active():`), so
the layers that take memory reserve it where they take it, without the budget passed
down through every call. The base layer: it imports nothing else of wgshlb.
"""

from __future__ import annotations

import contextlib
from collections.abc import Hashable, Iterator
from contextvars import ContextVar
from dataclasses import dataclass, field

MIB = 1024 * 1024
DEFAULT_BUDGET = 2048 * MIB  # far above the shipped scenes, under a small machine's memory
_LARGEST_SHOWN = 3


class BudgetError(Exception):
    """An item whose memory the budget cannot hold; nothing of it was taken."""


def mib(size: int) -> str:
    """Bytes as MiB for a message, at least one decimal place for small items."""
    if size == 0:
        return "0 MiB"
    return f"{size / MIB:.1f} MiB" if size < 100 * MIB else f"{round(size / MIB)} MiB"


@dataclass
class MemoryBudget:
    """The bytes a load may keep (`limit`), and what it keeps now, item by item."""

    limit: int = DEFAULT_BUDGET
    _items: dict[Hashable, tuple[str, int]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.limit <= 0:
            raise ValueError(f"a memory budget is a positive number of bytes, not {self.limit}")

    @property
    def held(self) -> int:
        return sum(size for _, size in self._items.values())

    def reserve(self, key: Hashable, name: str, kept: int, building: int = 0) -> None:
        """Count the item `name` (`kept` bytes, and `building` bytes more for the time it
        is built) under `key`, once; raises BudgetError when the total would pass the
        limit."""
        if key in self._items:
            return
        held = self.held
        if held + kept + building > self.limit:
            needs = mib(kept + building) + (f" ({mib(kept)} kept, {mib(building)} more while "
                                            f"it is built)" if building else "")
            items = sorted(self._items.values(), key=lambda item: -item[1])[:_LARGEST_SHOWN]
            largest = "; the largest: " + ", ".join(
                f"{item} ({mib(size)})" for item, size in items) if items else ""
            raise BudgetError(
                f"{name} needs {needs}, which would take this load past its memory budget "
                f"of {mib(self.limit)} ({mib(held)} already held{largest}); raise it with "
                f"--memory-budget MIB")
        self._items[key] = (name, kept)

    def hold(self, key: Hashable, name: str, kept: int) -> None:
        """Count an item the load already holds, unchecked (what was loaded before)."""
        self._items.setdefault(key, (name, kept))

    def settle(self, key: Hashable, kept: int) -> None:
        """Correct an item's estimate to the bytes it was found to keep once built."""
        if key in self._items:
            self._items[key] = (self._items[key][0], kept)

    @contextlib.contextmanager
    def active(self) -> Iterator[MemoryBudget]:
        """This budget is the one `reserve` charges, for the duration of the block."""
        token = _active.set(self)
        try:
            yield self
        finally:
            _active.reset(token)


_active: ContextVar[MemoryBudget | None] = ContextVar("wgshlb_budget", default=None)


def reserve(key: Hashable, name: str, kept: int, building: int = 0) -> None:
    """MemoryBudget.reserve on the active budget; without one (a program that made its
    own objects, not through a load), nothing is counted."""
    budget = _active.get()
    if budget is not None:
        budget.reserve(key, name, kept, building)


def settle(key: Hashable, kept: int) -> None:
    """MemoryBudget.settle on the active budget, if any."""
    budget = _active.get()
    if budget is not None:
        budget.settle(key, kept)
