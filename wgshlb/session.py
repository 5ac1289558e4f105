"""A Session: the live state an editor edits, and that the command line can use too.

It owns the shader library, the scene model (`scene`), the scene's Materials by name
(`materials`) and the actors the renderer draws (`actors`, in the scene's order). It has
no user interface. It keeps the model and the drawn state in step, so `save` writes what
is drawn.

Edits (`set_value`, `set_shader`, `assign`, `add_material`, `remove_material`,
`rename_material`, `add_actor`, `remove_actor`, `rename_actor`, `move_actor`, `set_mesh`,
`set_visible`, `set_camera`, `set_light`, `add_light`, `remove_light`):
- A refused edit raises and changes nothing. An unknown name is a KeyError. A value a
  property does not take is a MaterialValueError (MaterialValuesError for
  `add_material`'s values). Any other refusal (a name in use, a material still used, a
  bad mesh or vector, a camera or light value, no actor or light at an index: indices
  run from 0, none from the end, a shader whose default image cannot be used) is a
  SessionError. Under a root, no file outside it is opened, whatever edit names it.
- Each completed edit that changed something is one undo step. An edit that changed
  nothing, such as a value written again or a refused edit, adds no step.
- `with session.edit("drag Shine"):` makes every edit inside one step, so a slider drag
  is one step and not hundreds. Groups nest into the outermost one. If an exception
  leaves the block, what was done before it stays, as that one step.
- `undo()` and `redo()` return whether they did anything. A new step clears the redo
  list. Undo puts back exactly the state before the step: the bytes and parked values of
  every Material, its shader object, the scene model's fields, the order and names of
  materials and actors. The objects themselves stay the same too: a Material or
  RenderActor is changed in place, and a removed one comes back as the same object.
  The renderer keys its GPU objects by Material identity and uploads by
  `Material.version`, so it needs no change. Versions only grow, so undone bytes are
  uploaded again.

The camera and the lights: `set_camera`, `set_light` and `add_light` take fields by the
rules of a scene file's [camera] and [[lights]] tables: both read through
`scene_file.read_camera` and `read_light`, so a refusal is a SessionError with the
message the scene file gives for that value, naming the field (`camera.fov: ...`,
`lights[1].color: ...`; every problem of the call, joined by "; "). A field not given
keeps its value, and the checks across fields judge the camera that results. The
Camera and each Light are changed in place: undo writes the earlier values back into
the same objects, and a removed light comes back as the same object at its index. The
scene may hold any number of lights, on or off; the renderer sends the first MAX_LIGHTS
that are on (`frame_data.lights_sent`). A scene without lights is lit by Ds's default,
a white point light at the camera: adding a light replaces that default and removing
the last one brings it back, while a scene whose lights are all off gets no light but
the ambient.

Values in the scene model: each material's `MaterialSpec.values` is rewritten after an
edit of that material. It is written in declaration order and in the natural TOML form
of its type (`scene_file.toml_value`). It holds:
- every value that differs from the shader's default;
- every value the user set through the session, even one set back to its default;
- the keys the scene file already gave, while their values are kept (a shader switch
  drops the key of a value it did not keep).
Values equal to their default are otherwise left out, which keeps files small. Loading
the file gives the same bytes either way. A material that is never edited keeps its
values as the file wrote them. A texture value is its file relative to the scene file,
with the settings that differ from a file's defaults (`scene_file.texture_toml`); so the
session takes texture values as the scene file does (`scene_file.scene_texture`: paths
relative to it, inside the root; no arrays, which a scene file could not save).

`reload(path)` checks a changed `.shlb` file again (parse, semantics, names unique
across the library, and the session's `checker` when one is given, such as a GLSL
compile). Nothing of the file is used unless all of it passes. On failure the last good
shaders stay in use with their values, and the diagnostics are returned (and kept in
`broken` until the file reloads cleanly). On success:
- Every material on one of the file's shaders (any earlier version, by name and file)
  moves to the new version by `Material.switch_shader`. Values are kept by name and
  type; values of properties that disappeared are parked and come back when the
  property returns.
- A shader whose text did not change is not replaced.
- A shader no longer in the file leaves the library, and materials on it keep drawing
  its last good version (`ReloadResult.kept_old`).
- A reload is not an undo step: the file changed outside the session. The undo history
  is moved to the new versions by the same rule, so an undo after a reload never brings
  back a stale shader.

`save(path=None)` writes the scene model with `scene_file.save_scene`, atomically.
Relative shader, mesh and texture paths are rebased when the file moves to another
folder.
Parked values are not written: they are not properties of the current shader.
`has_unsaved_changes` is true after any edit or value-changing reload. It is false after
`save`, and again after undoing or redoing back to the saved step.
"""

from __future__ import annotations

import copy
import itertools
import os
import weakref
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TypeVar

import numpy as np

from wgshlb import files
from wgshlb.budget import DEFAULT_BUDGET, MemoryBudget
from wgshlb.diagnostics import Diagnostic, at
from wgshlb.language.cache import ParseCache
from wgshlb.language.library import FileResult, Library, check_file, read_source
from wgshlb.language.model import Shader
from wgshlb.language.types import TYPES, PropertyType
from wgshlb.language.values import ValueRuleError, coerce
from wgshlb.material import Material, MaterialState, MaterialValueError, ShaderSwitch
from wgshlb.scene.build import (
    SCENE_RULES,
    BuiltScene,
    RenderActor,
    build_scene,
    load_mesh,
    lod_kind,
    render_actor,
)
from wgshlb.scene.meshes import BUILTIN_MESHES, MeshData, MeshError, mesh_bytes
from wgshlb.scene.model import Actor, Camera, Light, MaterialSpec, Scene
from wgshlb.scene.scene_file import (
    Report,
    load_scene,
    read_camera,
    read_light,
    save_scene,
    scene_texture,
    texture_toml,
    toml_value,
)
from wgshlb.texture.texture import (
    Texture,
    TextureValueError,
    budget_key,
    default_problems,
    texture_bytes,
)

ShaderCheck = Callable[[Shader], list[Diagnostic]]
ActorRef = int | str  # an index into `actors`, or an actor's name
Vec3 = tuple[float, float, float]
_Read = TypeVar("_Read")

_VEC3 = PropertyType(TYPES["vec3"])
# A material name is a TOML table key ([materials.NAME]): these characters would need
# quoting or escapes, which the scene file's key locator does not follow for errors.
_NAME_REFUSED = set('.[]"\\')


class SessionError(ValueError):
    """An edit the session refuses; nothing was changed."""


class NoSuchIndex(SessionError, IndexError):
    """An actor or light index outside the scene's (negative ones too): a SessionError
    like every refused edit, and the IndexError a sequence gives."""


@dataclass
class ReloadResult:
    """What `reload` did. `ok` is false when the file had errors: then nothing changed."""

    path: str
    diagnostics: list[Diagnostic] = field(default_factory=list)
    updated: list[str] = field(default_factory=list)  # shaders now at their new version
    added: list[str] = field(default_factory=list)  # new shaders of the file
    unchanged: list[str] = field(default_factory=list)  # same text: the same object kept
    removed: list[str] = field(default_factory=list)  # no longer in the file or library
    moved: dict[str, ShaderSwitch] = field(default_factory=dict)  # material -> its values
    kept_old: dict[str, str] = field(default_factory=dict)  # material -> removed shader

    @property
    def ok(self) -> bool:
        return not self.diagnostics


# --- undo records: what a step changed, captured before and after ---


@dataclass(frozen=True, eq=False)
class _MaterialRecord:
    state: MaterialState
    shader_name: str
    values: dict


@dataclass(frozen=True, eq=False)
class _Structure:
    """Which materials and actors the scene has, in order, by object."""

    materials: tuple[tuple[str, Material, MaterialSpec], ...]
    actors: tuple[tuple[Actor, RenderActor], ...]


def _same(a: object, b: object) -> bool:
    """Exact equality of records: floats by their bits (-0.0 is not 0.0), objects by
    identity, MaterialStates by their own rule."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return a.hex() == b.hex()  # type: ignore[union-attr]
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(map(_same, a, b))  # type: ignore[arg-type]
    if isinstance(a, dict):
        return list(a) == list(b) and all(_same(a[k], b[k]) for k in a)  # type: ignore[index]
    if isinstance(a, _MaterialRecord):
        return (a.state == b.state and a.shader_name == b.shader_name  # type: ignore[union-attr]
                and _same(a.values, b.values))  # type: ignore[union-attr]
    if isinstance(a, _Structure):
        return _same(a.materials, b.materials) and _same(a.actors, b.actors)  # type: ignore[union-attr]
    if isinstance(a, str | int | bool | type(None)):
        return a == b
    return a is b


def _fields_of(model: Camera | Light) -> tuple:
    """A camera's or light's field values, in order. They are strings, numbers and tuples,
    none of them changed in place, so the tuple is a record without any copy."""
    return tuple(getattr(model, f.name) for f in fields(model))


def _set_fields(model: Camera | Light, record: object) -> None:
    assert isinstance(record, tuple)
    for f, value in zip(fields(model), record, strict=True):
        setattr(model, f.name, value)


def _rebased_textures(values: Mapping[str, object], shader: Shader,
                      rebase: Callable[[str], str]) -> dict:
    """Spec values with the file of each texture value read from another folder."""
    rebased = dict(values)
    for prop in shader.textures:
        value = rebased.get(prop.name)
        if isinstance(value, str):
            rebased[prop.name] = rebase(value)
        elif isinstance(value, dict) and isinstance(value.get("file"), str):
            rebased[prop.name] = {**value, "file": rebase(value["file"])}
    return rebased


def _scene_index(what: str, index: object, count: int) -> int:
    """`index` among `count` actors or lights: 0 up to count - 1, none counted from the
    end, so that a message names the thing as the scene file does (actors[2]); a
    SessionError otherwise."""
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < count:
        raise NoSuchIndex(f"no {what} {index!r} (the scene has {count})")
    return index


def _only(values: Mapping[str, object], names: Iterable[str]) -> dict:
    keep = set(names)
    return {k: v for k, v in values.items() if k in keep}


@dataclass
class _Part:
    """One piece of state a step changed, with how to capture and put it back."""

    capture: Callable[[], object]
    apply: Callable[[object], None]
    before: object
    after: object = None


@dataclass
class _Step:
    label: str
    number: int
    parts: dict[tuple, _Part] = field(default_factory=dict)


class Session:
    """The live state of one scene; see the module's docstring for the rules."""

    def __init__(self, built: BuiltScene, path: Path, cache: ParseCache | None = None,
                 root: Path | None = None, checker: ShaderCheck | None = None,
                 memory_budget: int = DEFAULT_BUDGET) -> None:
        self.library: Library = built.library
        self.file = built.file  # the scene file as loaded: reports errors at its keys
        self.scene: Scene = built.file.scene
        self.materials: dict[str, Material] = built.materials
        self.actors: list[RenderActor] = built.actors
        self.path = Path(path)
        self.folder = built.file.folder
        self.cache = cache
        self.root = root
        self.memory_budget = memory_budget  # bytes; see loading()
        self.checker = checker
        self.broken: dict[str, list[Diagnostic]] = {}  # file -> its last failed reload
        # Every Material the live scene or the history holds, with its spec. Weak: a
        # Material that nothing can bring back any more is forgotten.
        self._specs: weakref.WeakKeyDictionary[Material, MaterialSpec] = \
            weakref.WeakKeyDictionary(
                (self.materials[n], self.scene.materials[n]) for n in self.materials)
        self._models: dict[int, Actor] = {
            id(drawn): model for drawn, model in zip(self.actors, self.scene.actors,
                                                     strict=True)}
        self._meshes: dict[str, MeshData] = {a.mesh_key: a.mesh for a in self.actors}
        self._defaults: dict[int, tuple[Shader, Material]] = {}
        self._undo: list[_Step] = []
        self._redo: list[_Step] = []
        self._step: _Step | None = None
        self._numbers = itertools.count(1)
        self._saved = 0  # the number of the step on top of the undo list when saved
        self._changed_outside = False  # a reload changed what save would write

    @classmethod
    def open(cls, path: Path, cache: ParseCache | None = None, root: Path | None = None,
             checker: ShaderCheck | None = None,
             memory_budget: int = DEFAULT_BUDGET) -> Session:
        """Load and build a scene file (raises DiagnosticError listing every problem).
        With a root, every path the scene names must resolve inside it; what it loads must
        fit `memory_budget` bytes (wgshlb.budget)."""
        with MemoryBudget(memory_budget).active():
            built = build_scene(load_scene(Path(path), root), cache, root)
        return cls(built, Path(path), cache, root, checker, memory_budget)

    def loading(self) -> AbstractContextManager[MemoryBudget]:
        """The memory budget an edit or a render loads under, active for the block: the
        session's limit, with what the live scene holds already counted."""
        held = MemoryBudget(self.memory_budget)
        for actor in self.actors:
            mesh = actor.mesh
            held.hold(mesh, f"mesh {actor.mesh_key}",
                      mesh_bytes(mesh.vertex_count, mesh.indices.size // 3))
        for material in self.materials.values():
            for texture in material.textures.values():
                held.hold(budget_key(texture), f"image {texture.image.source}",
                          texture_bytes(texture))
        return held.active()

    # --- history ---

    @property
    def has_unsaved_changes(self) -> bool:
        return self._changed_outside or self._top() != self._saved

    @property
    def dirty(self) -> bool:
        return self.has_unsaved_changes

    @property
    def undo_labels(self) -> list[str]:
        """The labels of the steps undo would go back through, oldest first."""
        return [step.label for step in self._undo]

    @property
    def redo_labels(self) -> list[str]:
        """The labels of the steps redo would go forward through, next first."""
        return [step.label for step in reversed(self._redo)]

    def _top(self) -> int:
        return self._undo[-1].number if self._undo else 0

    @contextmanager
    def edit(self, label: str) -> Iterator[None]:
        """Group every edit inside into one undo step named `label`."""
        if self._step is not None:  # nested: part of the outer step
            yield
            return
        self._step = _Step(label, next(self._numbers))
        try:
            yield
        finally:
            self._commit()

    def _commit(self) -> None:
        step, self._step = self._step, None
        assert step is not None
        for part in step.parts.values():
            part.after = part.capture()
        step.parts = {k: p for k, p in step.parts.items() if not _same(p.before, p.after)}
        if step.parts:
            self._undo.append(step)
            self._redo.clear()

    def _outside_edit(self, what: str) -> None:
        if self._step is not None:
            raise RuntimeError(f"cannot {what} inside the edit '{self._step.label}'")

    def undo(self) -> bool:
        """Go back one step; False when there is none."""
        self._outside_edit("undo")
        if not self._undo:
            return False
        step = self._undo.pop()
        for part in reversed(step.parts.values()):
            part.apply(part.before)
        self._redo.append(step)
        return True

    def redo(self) -> bool:
        """Go forward one undone step; False when there is none."""
        self._outside_edit("redo")
        if not self._redo:
            return False
        step = self._redo.pop()
        for part in step.parts.values():
            part.apply(part.after)
        self._undo.append(step)
        return True

    def _touch(self, key: tuple, capture: Callable[[], object],
               apply: Callable[[object], None]) -> None:
        """Capture a piece of state before the open step first changes it."""
        assert self._step is not None, "edits happen inside self.edit()"
        if key not in self._step.parts:
            self._step.parts[key] = _Part(capture, apply, capture())

    def _touch_material(self, material: Material) -> None:
        spec = self._specs[material]
        self._touch(("material", id(material)), lambda: self._material_record(material),
                    lambda record: self._apply_material(material, spec, record))

    def _material_record(self, material: Material) -> _MaterialRecord:
        spec = self._specs[material]
        return _MaterialRecord(material.snapshot(), spec.shader, copy.deepcopy(spec.values))

    @staticmethod
    def _apply_material(material: Material, spec: MaterialSpec, record: object) -> None:
        assert isinstance(record, _MaterialRecord)
        material.restore(record.state)
        spec.shader = record.shader_name
        spec.values = copy.deepcopy(record.values)

    def _touch_actor(self, drawn: RenderActor) -> None:
        model = self._models[id(drawn)]

        def capture() -> tuple:
            return (model.name, model.material, model.position, model.rotation, model.scale,
                    model.visible, model.mesh, model.tessellation, drawn.name, drawn.material,
                    drawn.position, drawn.rotation, drawn.scale, drawn.visible, drawn.mesh,
                    drawn.mesh_key, drawn.lod)

        def apply(record: object) -> None:
            assert isinstance(record, tuple)
            (model.name, model.material, model.position, model.rotation, model.scale,
             model.visible, model.mesh, model.tessellation, drawn.name, drawn.material,
             drawn.position, drawn.rotation, drawn.scale, drawn.visible, drawn.mesh,
             drawn.mesh_key, drawn.lod) = record

        self._touch(("actor", id(drawn)), capture, apply)

    def _touch_structure(self) -> None:
        self._touch(("structure",), self._structure, self._apply_structure)

    def _structure(self) -> _Structure:
        return _Structure(
            tuple((n, m, self.scene.materials[n]) for n, m in self.materials.items()),
            tuple((self._models[id(a)], a) for a in self.actors))

    def _apply_structure(self, record: object) -> None:
        # In place: whoever holds `materials`, `actors` or the scene's lists sees the change.
        assert isinstance(record, _Structure)
        self.materials.clear()
        self.scene.materials.clear()
        for name, material, spec in record.materials:
            self.materials[name] = material
            self.scene.materials[name] = spec
        self.actors[:] = [drawn for _, drawn in record.actors]
        self.scene.actors[:] = [model for model, _ in record.actors]

    def _touch_fields(self, model: Camera | Light) -> None:
        self._touch(("fields", id(model)), lambda: _fields_of(model),
                    lambda record: _set_fields(model, record))

    def _touch_lights(self) -> None:
        def apply(record: object) -> None:
            assert isinstance(record, tuple)
            self.scene.lights[:] = record  # in place: whoever holds the list sees it

        self._touch(("lights",), lambda: tuple(self.scene.lights), apply)

    # --- looking things up ---

    def material(self, name: str) -> Material:
        try:
            return self.materials[name]
        except KeyError:
            known = ", ".join(self.materials) or "none"
            raise KeyError(f"no material '{name}' (the scene has: {known})") from None

    def _shader(self, name: str) -> Shader:
        """A library shader for a material to take. A shader the scene did not use when it
        was loaded had its default images checked by nobody: one that cannot be used (such
        as one outside the root, which is not opened) refuses it with a SessionError."""
        try:
            shader = self.library.shaders[name]
        except KeyError:
            known = ", ".join(sorted(self.library.shaders)) or "none"
            raise KeyError(f"unknown shader '{name}' (the library has: {known})") from None
        with self.loading():
            problems = default_problems(shader, self.root)
        if problems:
            raise SessionError(f"shader '{name}' cannot be used: " + "; ".join(
                f"{p.path}:{p.line}:{p.col}: {p.message}" for p in problems))
        return shader

    def actor_index(self, actor: ActorRef) -> int:
        """The index of an actor given by index (0 up to the count, none from the end) or
        by name (a name must be unique)."""
        if isinstance(actor, bool) or not isinstance(actor, int | str):
            raise TypeError(f"an actor is an index or a name, got {actor!r}")
        if isinstance(actor, int):
            return _scene_index("actor", actor, len(self.actors))
        found = [i for i, a in enumerate(self.actors) if a.name == actor]
        if not found:
            raise KeyError(f"no actor named '{actor}'")
        if len(found) > 1:
            raise KeyError(f"{len(found)} actors are named '{actor}' (at {found}): give "
                           f"the index")
        return found[0]

    def actor(self, actor: ActorRef) -> RenderActor:
        return self.actors[self.actor_index(actor)]

    # --- material edits ---

    def set_value(self, material: str, name: str, value: object) -> dict[str, np.ndarray]:
        """Write one value (Material.set); returns the dependents it clamped. Undo puts
        back the value and every clamped dependent."""
        target = self.material(material)
        if name in target.textures:
            value = self._scene_texture(target, name, value)
        with self.edit(f"set {material}.{name}"):
            self._touch_material(target)
            clamped = target.set(name, value)
            self._write_spec(target, changed={name, *clamped}, written={name})
        return clamped

    def set_shader(self, material: str, shader: str) -> ShaderSwitch:
        """Switch a material to another shader of the library (Material.switch_shader:
        values kept by name and type, the others parked)."""
        target = self.material(material)
        new = self._shader(shader)
        with self.edit(f"shader of {material}: {shader}"):
            self._touch_material(target)
            switch = target.switch_shader(new)
            self._write_spec(target, kept=switch.kept)
        return switch

    def add_material(self, name: str, shader: str,
                     values: Mapping[str, object] | None = None) -> Material:
        """A new material at the end, from the shader's defaults and `values` (checked as
        a whole, as a scene file's are: MaterialValuesError names every problem)."""
        self._check_material_name(name)
        material = Material(self._shader(shader), self.root)
        if values:
            material.update({k: self._scene_texture(material, k, v) if k in material.textures
                             else v for k, v in values.items()})
        self._specs[material] = MaterialSpec(shader)
        self._write_spec(material, written=set(values or ()))
        with self.edit(f"add material {name}"):
            self._touch_structure()
            self.materials[name] = material
            self.scene.materials[name] = self._specs[material]
        return material

    def remove_material(self, name: str) -> None:
        """Remove a material that no actor uses."""
        material = self.material(name)
        users = [a.name for a in self.actors if a.material is material]
        if users:
            raise SessionError(f"material '{name}' is used by {len(users)} actor(s): "
                               f"{', '.join(users[:5])}{', ...' if len(users) > 5 else ''}")
        with self.edit(f"remove material {name}"):
            self._touch_structure()
            del self.materials[name]
            del self.scene.materials[name]

    def rename_material(self, name: str, new_name: str) -> None:
        """Rename a material where it stands; the actors that use it follow."""
        material = self.material(name)
        if new_name == name:
            return
        self._check_material_name(new_name)
        with self.edit(f"rename material {name} to {new_name}"):
            self._touch_structure()
            for drawn in self.actors:
                if drawn.material is material:
                    self._touch_actor(drawn)
                    self._models[id(drawn)].material = new_name
            pairs = [(new_name if n == name else n, m) for n, m in self.materials.items()]
            specs = [self.scene.materials[n] for n in self.materials]
            self.materials.clear()
            self.scene.materials.clear()
            for (n, m), spec in zip(pairs, specs, strict=True):
                self.materials[n] = m
                self.scene.materials[n] = spec

    def _check_material_name(self, name: str) -> None:
        if not isinstance(name, str) or not name.strip():
            raise SessionError(f"a material name must be a non-empty string, got {name!r}")
        if any(c in _NAME_REFUSED or not c.isprintable() for c in name):
            raise SessionError(f"material name {name!r}: use no '.', '[', ']', '\"', '\\' "
                               f"or control characters")
        if name in self.materials:
            raise SessionError(f"there is already a material '{name}'")

    # --- actor edits ---

    def assign(self, actor: ActorRef, material: str) -> None:
        """Draw an actor with another material."""
        drawn = self.actor(actor)
        target = self.material(material)
        with self.edit(f"material of {drawn.name}: {material}"):
            self._touch_actor(drawn)
            drawn.material = target
            self._models[id(drawn)].material = material

    def add_actor(self, name: str, mesh: str, material: str, *,
                  position: object = (0.0, 0.0, 0.0), rotation: object = (0.0, 0.0, 0.0),
                  scale: object = (1.0, 1.0, 1.0), visible: bool = True,
                  tessellation: int | None = None, index: int | None = None) -> RenderActor:
        """A new actor, at the end or before `index`. The mesh is a built-in name or an
        .obj path relative to the scene file, as in a scene file; the vectors follow the
        scene file's rule (float32 numbers; one number fills all three)."""
        self._check_actor_name(name)
        target = self.material(material)
        vectors = [self._vector(f"actor '{name}'", key, value) for key, value in
                   (("position", position), ("rotation", rotation), ("scale", scale))]
        if not isinstance(visible, bool):
            raise SessionError(f"actor '{name}'.visible: expected true or false, "
                               f"got {visible!r}")
        key, data = self._load_mesh(name, mesh, tessellation)
        at_index = len(self.actors) if index is None else index
        if isinstance(at_index, bool) or not isinstance(at_index, int) \
                or not 0 <= at_index <= len(self.actors):
            raise SessionError(f"actor index {index!r} is not within 0..{len(self.actors)}")
        model = Actor(name, mesh, material, *vectors, visible=visible,
                      tessellation=tessellation)
        drawn = render_actor(model, key, data, target)
        self._models[id(drawn)] = model
        with self.edit(f"add actor {name}"):
            self._touch_structure()
            self.actors.insert(at_index, drawn)
            self.scene.actors.insert(at_index, model)
        return drawn

    def _load_mesh(self, name: str, mesh: object, tessellation: object,
                   ) -> tuple[str, MeshData]:
        """An actor's mesh as a scene file names it (SessionError if it cannot be used)."""
        if tessellation is not None and (isinstance(tessellation, bool)
                                         or not isinstance(tessellation, int)):
            raise SessionError(f"actor '{name}'.tessellation: expected an integer, "
                               f"got {tessellation!r}")
        if not isinstance(mesh, str):
            raise SessionError(f"actor '{name}'.mesh: expected a string, got {mesh!r}")
        try:
            with self.loading():
                return load_mesh(self.folder, mesh, tessellation, self._meshes, self.root)
        except MeshError as error:
            raise SessionError(f"actor '{name}'.mesh: {error}") from None

    def set_mesh(self, actor: ActorRef, mesh: str, tessellation: int | None = None) -> None:
        """Give an actor another mesh: a built-in name (with its tessellation) or an .obj
        path relative to the scene file."""
        drawn = self.actor(actor)
        key, data = self._load_mesh(drawn.name, mesh, tessellation)
        with self.edit(f"mesh of {drawn.name}: {mesh}"):
            self._touch_actor(drawn)
            model = self._models[id(drawn)]
            model.mesh, model.tessellation = mesh, tessellation
            drawn.mesh, drawn.mesh_key, drawn.lod = data, key, lod_kind(mesh, tessellation)

    def remove_actor(self, actor: ActorRef) -> None:
        index = self.actor_index(actor)
        with self.edit(f"remove actor {self.actors[index].name}"):
            self._touch_structure()
            del self.actors[index]
            del self.scene.actors[index]

    def rename_actor(self, actor: ActorRef, new_name: str) -> None:
        drawn = self.actor(actor)
        if new_name == drawn.name:
            return
        self._check_actor_name(new_name)
        with self.edit(f"rename actor {drawn.name} to {new_name}"):
            self._touch_actor(drawn)
            drawn.name = self._models[id(drawn)].name = new_name

    def move_actor(self, actor: ActorRef, position: object = None, rotation: object = None,
                   scale: object = None) -> None:
        """Set any of an actor's position, rotation (degrees about X, then Y, then Z) and
        scale; each is checked before any is written."""
        drawn = self.actor(actor)
        given = {key: self._vector(f"actor '{drawn.name}'", key, value) for key, value in
                 (("position", position), ("rotation", rotation), ("scale", scale))
                 if value is not None}
        with self.edit(f"move {drawn.name}"):
            self._touch_actor(drawn)
            model = self._models[id(drawn)]
            for key, value in given.items():
                setattr(drawn, key, value)
                setattr(model, key, value)

    def set_visible(self, actor: ActorRef, visible: bool) -> None:
        drawn = self.actor(actor)
        if not isinstance(visible, bool):
            raise SessionError(f"actor '{drawn.name}'.visible: expected true or false, "
                               f"got {visible!r}")
        with self.edit(f"{'show' if visible else 'hide'} {drawn.name}"):
            self._touch_actor(drawn)
            drawn.visible = self._models[id(drawn)].visible = visible

    def _check_actor_name(self, name: str) -> None:
        # An empty name would load back as "actor{index}"; a taken one makes names ambiguous.
        if not isinstance(name, str) or not name:
            raise SessionError(f"an actor name must be a non-empty string, got {name!r}")
        if any(a.name == name for a in self.actors):
            raise SessionError(f"there is already an actor named '{name}'")

    @staticmethod
    def _vector(owner: str, key: str, value: object) -> Vec3:
        try:
            x, y, z = coerce(_VEC3, value)
        except ValueRuleError as error:
            raise SessionError(f"{owner}.{key}: {error}") from None
        return (float(x), float(y), float(z))

    # --- camera and light edits ---

    def set_camera(self, **changes: object) -> None:
        """Set any of the camera's fields (projection, fov, height, position, target, up,
        near, far) by the scene file's [camera] rule; each is checked before any is
        written. Cheap enough to call on every step of an orbit inside one edit."""
        camera = self.scene.camera
        checked = self._checked(lambda report: read_camera(changes, report, camera))
        with self.edit(f"set camera {', '.join(changes)}"):
            self._touch_fields(camera)
            _set_fields(camera, _fields_of(checked))

    def set_light(self, index: int, **changes: object) -> None:
        """Set any of a light's fields (type, color, position, direction, falloff, range,
        angle, on) by the scene file's [[lights]] rule; each is checked before any is
        written."""
        light = self.light(index)
        checked = self._checked(lambda report: read_light(changes, report, index, light))
        with self.edit(f"set light {index} {', '.join(changes)}"):
            self._touch_fields(light)
            _set_fields(light, _fields_of(checked))

    def add_light(self, type: str = "point", **changes: object) -> int:
        """A new light at the end, from Light()'s defaults and the fields given (the
        scene file's rule); returns its index. Any number may be added: the renderer
        sends the first MAX_LIGHTS that are on."""
        index = len(self.scene.lights)
        light = self._checked(lambda report: read_light({"type": type, **changes}, report,
                                                        index))
        with self.edit(f"add {type} light"):
            self._touch_lights()
            self.scene.lights.append(light)
        return index

    def remove_light(self, index: int) -> None:
        self.light(index)
        with self.edit(f"remove light {index}"):
            self._touch_lights()
            del self.scene.lights[index]

    def light(self, index: int) -> Light:
        """The scene model's light at `index` (0 up to the count; no index from the end,
        so that messages name the light as the scene file does)."""
        return self.scene.lights[_scene_index("light", index, len(self.scene.lights))]

    @staticmethod
    def _checked(read: Callable[[Report], _Read]) -> _Read:
        """What `read` makes, or a SessionError with every problem it reported."""
        problems: list[str] = []
        made = read(lambda path, message: problems.append(message))
        if problems:
            raise SessionError("; ".join(problems))
        return made

    # --- the scene model's values ---

    def _scene_texture(self, material: Material, name: str, value: object) -> Texture:
        """A texture value as the scene file takes it: paths relative to the scene file,
        inside the root; from a file, so that saving can name it."""
        current = material[name]
        assert isinstance(current, Texture)
        try:
            with self.loading():
                texture = scene_texture(value, current, self.folder, self.root)
        except TextureValueError as error:
            raise MaterialValueError(name, str(error)) from None
        if texture.path is None and texture != self._default(material.shader)[name]:
            raise MaterialValueError(name, f"a scene's texture is an image file; "
                                           f"{texture.image.source} has none to save")
        return texture

    def _default(self, shader: Shader) -> Material:
        cached = self._defaults.get(id(shader))
        if cached is None or cached[0] is not shader:
            cached = self._defaults[id(shader)] = (shader, Material(shader, self.root))
        return cached[1]

    def _spec_values(self, material: Material, previous: Mapping[str, object],
                     changed: Iterable[str] | None = None,
                     written: Iterable[str] = ()) -> dict:
        """The spec values of `material` (see the module's docstring); only the names in
        `changed` are read again, when given."""
        again = None if changed is None else set(changed)
        written = set(written)
        defaults = self._default(material.shader)
        values: dict = {}
        for prop in material.shader.properties:
            name = prop.name
            if again is not None and name not in again:
                if name in previous:
                    values[name] = previous[name]
                continue
            current = material[name]
            if name in written or name in previous \
                    or current.tobytes() != defaults[name].tobytes():
                values[name] = toml_value(prop.type, current, material.current_range(name))
        for name, texture in material.textures.items():
            if again is not None and name not in again:
                if name in previous:
                    values[name] = previous[name]
            elif name in written or name in previous or texture != defaults[name]:
                values[name] = texture_toml(texture, self.folder)
        order = [p.name for p in material.shader.declarations() if p.name in values]
        return {name: values[name] for name in order}

    def _write_spec(self, material: Material, changed: Iterable[str] | None = None,
                    written: Iterable[str] = (), kept: Iterable[str] | None = None) -> None:
        """Rewrite the material's spec values. After a shader switch, `kept` names the
        values that stayed: only their keys are kept, since another property's key (one
        that changed type, say) would pin that property's new default into the file."""
        spec = self._specs[material]
        previous = spec.values if kept is None else _only(spec.values, kept)
        spec.values = self._spec_values(material, previous, changed, written)
        spec.shader = material.shader.name

    def reflectivity(self) -> dict[int, float]:
        """id(Material) -> its scene entry's `trace = { reflectivity = R }`, for the
        materials that reflect: what the ray tracer blends their mirror images by."""
        return {id(self.materials[name]): spec.reflectivity
                for name, spec in self.scene.materials.items()
                if name in self.materials and spec.reflectivity}

    # --- reloading shader files ---

    def shader_files(self) -> list[Path]:
        """The .shlb files the scene's `shaders` entries name now (what an editor
        watches); entries that cannot be read are left out."""
        found: list[Path] = []
        for entry in self.scene.shaders:
            try:
                found += files.shader_files(self.folder / entry, self.root, shown=entry)
            except files.PathRefused:
                continue  # was loadable when opened; now gone or refused: nothing to reload
        return found

    def _check_file(self, path: Path, target: str) -> tuple[FileResult | None, list[Diagnostic]]:
        """The file checked as a whole: its result, and every problem that keeps it from
        being used (unreadable, not UTF-8, parse and semantic errors, a name another file
        of the library declares, a default image that cannot be used, the checker's
        findings on each changed shader)."""
        source = read_source(path)
        if isinstance(source, Diagnostic):
            return None, [source]
        checked = (self.cache.check_file(source, SCENE_RULES) if self.cache
                   else check_file(source, SCENE_RULES))
        diagnostics = list(checked.diagnostics)
        for name, offset in checked.declared:
            other = self.library.shaders.get(name)
            if other is not None and os.path.realpath(other.source.path) != target:
                line, col = other.source.position(other.offset)
                diagnostics.append(at(source, offset, (
                    f"duplicate shader name '{name}' (first defined at "
                    f"{other.source.path}:{line}:{col})")))
        for shader in checked.shaders:
            diagnostics += default_problems(shader, self.root)
        if not diagnostics and self.checker is not None:
            for shader in checked.shaders:
                if shader != self.library.shaders.get(shader.name):  # unchanged: checked
                    diagnostics += self.checker(shader)
        return checked, diagnostics

    def reload(self, path: Path | str) -> ReloadResult:
        """Check one of the scene's `.shlb` files again and move the materials on its
        shaders to the new versions; on errors, change nothing and return them. Refused
        inside an open edit (a drag): reload after it. A file the scene loaded that is
        gone now is one of its files still: its diagnostics say it cannot be read."""
        self._outside_edit("reload")
        fault = files.path_fault(path)
        if fault is not None:
            raise KeyError(f"{files.shown_path(path)}: {fault}")
        target = os.path.realpath(path)
        scene_files = [f for f in [*self.shader_files(), *map(Path, self.library.files)]
                       if os.path.realpath(f) == target]
        if not scene_files:
            raise KeyError(f"{path} is not one of this scene's shader files (its shaders: "
                           f"{', '.join(self.scene.shaders)})")
        shown = str(scene_files[0])
        checked, diagnostics = self._check_file(scene_files[0], target)
        result = ReloadResult(shown, diagnostics)
        if checked is None or diagnostics:
            self.broken[shown] = diagnostics
            return result
        self.broken.pop(shown, None)
        self._apply_reload(target, checked.shaders, result)
        if not any(os.path.realpath(f) == target for f in self.library.files):
            self.library.files.append(shown)
        return result

    def _apply_reload(self, target: str, shaders: list[Shader], result: ReloadResult) -> None:
        def of_file(shader: Shader) -> bool:
            return os.path.realpath(shader.source.path) == target

        old = {n: s for n, s in self.library.shaders.items() if of_file(s)}
        new: dict[str, Shader] = {}
        for shader in shaders:
            previous = old.get(shader.name)
            if previous is not None and previous == shader:
                new[shader.name] = previous  # same text: nothing to move
                result.unchanged.append(shader.name)
            else:
                new[shader.name] = shader
                (result.updated if previous is not None else result.added).append(shader.name)
        result.removed = [n for n in old if n not in new]
        library: dict[str, Shader] = {}
        for name, shader in self.library.shaders.items():
            if name in new:
                library[name] = new[name]
            elif name not in old:
                library[name] = shader
        library.update((n, s) for n, s in new.items() if n not in library)
        self.library.shaders.clear()
        self.library.shaders.update(library)

        def newer(shader: Shader) -> Shader | None:
            """The new version of a shader of this file (any earlier version of it)."""
            if shader.name in new and shader is not new[shader.name] and of_file(shader):
                return new[shader.name]
            return None

        names = {id(m): n for n, m in self.materials.items()}
        for material in list(self._specs.keys()):  # live ones, and those history holds
            version = newer(material.shader)
            if version is None:
                continue
            spec_before = (self._specs[material].shader, copy.deepcopy(
                self._specs[material].values))
            switch = material.switch_shader(version)
            self._write_spec(material, kept=switch.kept)
            if id(material) in names:
                result.moved[names[id(material)]] = switch
                spec = self._specs[material]
                if not _same(spec_before, (spec.shader, spec.values)):
                    self._changed_outside = True
        for name, material in self.materials.items():
            if material.shader.name in result.removed and of_file(material.shader):
                result.kept_old[name] = material.shader.name
        for step in self._undo + self._redo:
            for part in step.parts.values():
                part.before = self._migrated(part.before, newer)
                part.after = self._migrated(part.after, newer)

    def _migrated(self, record: object, newer: Callable[[Shader], Shader | None]) -> object:
        """A material record of the history moved to the new version of its shader by the
        rule live materials follow, so undo never brings back a stale version."""
        if not isinstance(record, _MaterialRecord):
            return record
        version = newer(record.state.shader)
        if version is None:
            return record
        scratch = Material(record.state.shader, self.root)
        scratch.restore(record.state)
        switch = scratch.switch_shader(version)
        return _MaterialRecord(scratch.snapshot(), version.name,
                               self._spec_values(scratch, _only(record.values, switch.kept)))

    # --- saving ---

    def save(self, path: Path | str | None = None) -> Path:
        """Write the scene model to `path` (default: where it was loaded or last saved),
        atomically; the session then belongs to that file. Raises files.WriteError."""
        self._outside_edit("save")
        target = Path(path) if path is not None else self.path
        folder = target.resolve().parent
        rebase = self._rebaser(folder)
        if rebase is None:
            save_scene(self.scene, target)
        else:
            materials = {name: replace(spec, values=_rebased_textures(
                spec.values, self.materials[name].shader, rebase))
                for name, spec in self.scene.materials.items()}
            save_scene(replace(self.scene, shaders=[rebase(s) for s in self.scene.shaders],
                               materials=materials,
                               actors=[self._rebased_actor(a, rebase)
                                       for a in self.scene.actors]), target)
            self.scene.shaders[:] = [rebase(s) for s in self.scene.shaders]
            # Every actor and material value history can bring back, so an undone removal
            # or edit has the new paths.
            known = {id(a): a for a in self.scene.actors}
            values = [(spec.values, material.shader) for material, spec in self._specs.items()]
            for step in self._undo + self._redo:
                for part in step.parts.values():
                    for record in (part.before, part.after):
                        if isinstance(record, _Structure):
                            known.update((id(a), a) for a, _ in record.actors)
                        if isinstance(record, _MaterialRecord):
                            values.append((record.values, record.state.shader))
            for model in known.values():
                model.mesh = self._rebased_actor(model, rebase).mesh
            for held, shader in values:
                held.update(_rebased_textures(held, shader, rebase))
        self.path = target
        self.folder = folder
        self._saved = self._top()
        self._changed_outside = False
        return target

    def _rebaser(self, folder: Path) -> Callable[[str], str] | None:
        """How a relative path of the scene reads from `folder`; None if it is the same."""
        if folder == self.folder:
            return None
        old = self.folder

        def rebase(entry: str) -> str:
            if os.path.isabs(entry):
                return entry
            return Path(os.path.relpath(os.path.normpath(old / entry), folder)).as_posix()

        return rebase

    @staticmethod
    def _rebased_actor(actor: Actor, rebase: Callable[[str], str]) -> Actor:
        if actor.mesh in BUILTIN_MESHES:
            return actor
        return replace(actor, mesh=rebase(actor.mesh))
