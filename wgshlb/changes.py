"""Change stamps: a count of the changes made to the objects of one kind, each change
stamping its object with the count reached. A consumer that remembers the count it last
saw knows in one comparison that nothing changed since, and which objects did when
something has (their stamps are larger). The frame planner keeps materials and actors
as arrays this way, without asking each one every frame."""

from __future__ import annotations


class ChangeCounter:
    __slots__ = ("count",)

    def __init__(self) -> None:
        self.count = 0

    def stamp(self) -> int:
        """Count one change; its stamp."""
        self.count += 1
        return self.count
