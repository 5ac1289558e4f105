"""What an undo step keeps of the Session's state: records made from the dataclasses' own
fields, compared exactly (history.same), put back into the same objects."""

from __future__ import annotations

import copy
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING

from wgshlb.material import Material, MaterialState
from wgshlb.scene.build import RenderActor
from wgshlb.scene.model import Actor, MaterialSpec
from wgshlb.scene.rebase import Rebase, rebased_mesh, rebased_textures
from wgshlb.session.history import Record, same

if TYPE_CHECKING:
    from _typeshed import DataclassInstance


def field_values(model: DataclassInstance) -> tuple:
    """A dataclass's field values, in order. The Session's models hold strings, numbers,
    tuples and objects replaced rather than changed in place, so this is a record as is."""
    return tuple(getattr(model, f.name) for f in fields(model))


def set_field_values(model: DataclassInstance, values: tuple) -> None:
    for f, value in zip(fields(model), values, strict=True):
        setattr(model, f.name, value)


def scene_actor(drawn: RenderActor) -> Actor:
    """The scene actor a Session's RenderActor is drawn from."""
    assert drawn.model is not None, "a Session's actors come from its scene"
    return drawn.model


@dataclass(frozen=True, eq=False)
class MaterialRecord(Record):
    """A Material's state and its spec in the scene model."""

    state: MaterialState
    shader_name: str
    values: dict

    @classmethod
    def of(cls, material: Material, spec: MaterialSpec) -> MaterialRecord:
        return cls(material.snapshot(), spec.shader, copy.deepcopy(spec.values))

    def apply(self, material: Material, spec: MaterialSpec) -> None:
        material.restore(self.state)
        spec.shader = self.shader_name
        spec.values = copy.deepcopy(self.values)

    def same_as(self, other: Record) -> bool:
        assert isinstance(other, MaterialRecord)
        return (self.state == other.state and self.shader_name == other.shader_name
                and same(self.values, other.values))

    def rebased(self, rebase: Rebase) -> MaterialRecord:
        return replace(self, values=rebased_textures(self.values, self.state.shader, rebase))


@dataclass(frozen=True, eq=False)
class ActorRecord(Record):
    """The fields of a drawn actor and of the scene actor it is drawn from."""

    model: tuple
    drawn: tuple

    @classmethod
    def of(cls, drawn: RenderActor) -> ActorRecord:
        return cls(field_values(scene_actor(drawn)), field_values(drawn))

    def apply(self, drawn: RenderActor) -> None:
        set_field_values(scene_actor(drawn), self.model)
        set_field_values(drawn, self.drawn)

    def same_as(self, other: Record) -> bool:
        assert isinstance(other, ActorRecord)
        return same(self.model, other.model) and same(self.drawn, other.drawn)

    def rebased(self, rebase: Rebase) -> ActorRecord:
        model = Actor(*self.model)
        return replace(self, model=field_values(
            replace(model, mesh=rebased_mesh(model.mesh, rebase))))


@dataclass(frozen=True, eq=False)
class Structure(Record):
    """Which materials (name, Material, spec) and actors the scene has, in order, by
    object."""

    materials: tuple[tuple[str, Material, MaterialSpec], ...]
    actors: tuple[RenderActor, ...]

    def same_as(self, other: Record) -> bool:
        assert isinstance(other, Structure)
        return same(self.materials, other.materials) and same(self.actors, other.actors)
