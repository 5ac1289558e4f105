"""The Session: the live state of one scene that an editor, the command line or a script
edits, with undo, hot reload, save and render (rendering.py); no user interface. Its
rules are in the README ("The Session") and in each edit's docstring."""

from __future__ import annotations

import copy
import os
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import TypeVar

import numpy as np

from wgshlb import files
from wgshlb.budget import DEFAULT_BUDGET, MemoryBudget
from wgshlb.language.cache import ParseCache
from wgshlb.language.library import UNCACHED
from wgshlb.language.types import TYPES, PropertyType
from wgshlb.language.values import ValueRuleError, coerce
from wgshlb.material import Material, ShaderSwitch
from wgshlb.scene.build import BuiltScene, RenderActor, build_scene, lod_kind, render_actor
from wgshlb.scene.model import Actor, Camera, Light, MaterialSpec
from wgshlb.scene.rebase import Rebase, rebased_mesh, rebased_scene, rebased_textures, rebaser
from wgshlb.scene.scene_file import Report, load_scene, read_camera, read_light, save_scene
from wgshlb.session.history import History, same
from wgshlb.session.live import ActorRef, SessionError
from wgshlb.session.records import (
    ActorRecord,
    MaterialRecord,
    Structure,
    field_values,
    scene_actor,
    set_field_values,
)
from wgshlb.session.reload import (
    Newer,
    ReloadResult,
    checked_file,
    migrated,
    of_file,
    replace_shaders,
)
from wgshlb.session.rendering import RenderingScene

Vec3 = tuple[float, float, float]
_Read = TypeVar("_Read")

_VEC3 = PropertyType(TYPES["vec3"])
# A material name is a TOML table key ([materials.NAME]): these characters would need
# quoting or escapes, which the scene file's key locator does not follow for errors.
_NAME_REFUSED = set('.[]"\\')


def _checked(read: Callable[[Report], _Read]) -> _Read:
    """What `read` makes, or a SessionError with every problem it reported."""
    problems: list[str] = []
    made = read(lambda path, message: problems.append(message))
    if problems:
        raise SessionError("; ".join(problems))
    return made


def _vector(owner: str, key: str, value: object) -> Vec3:
    try:
        x, y, z = coerce(_VEC3, value)
    except ValueRuleError as error:
        raise SessionError(f"{owner}.{key}: {error}") from None
    return (float(x), float(y), float(z))


def _check_visible(owner: str, visible: object) -> None:
    if not isinstance(visible, bool):
        raise SessionError(f"actor '{owner}'.visible: expected true or false, "
                           f"got {visible!r}")


def _check_material_name(name: object, taken: Iterable[str]) -> None:
    if not isinstance(name, str) or not name.strip():
        raise SessionError(f"a material name must be a non-empty string, got {name!r}")
    if any(c in _NAME_REFUSED or not c.isprintable() for c in name):
        raise SessionError(f"material name {name!r}: use no '.', '[', ']', '\"', '\\' "
                           f"or control characters")
    if name in taken:
        raise SessionError(f"there is already a material '{name}'")


def _check_actor_name(name: object, actors: Iterable[RenderActor]) -> None:
    # An empty name would load back as "actor{index}"; a taken one makes names ambiguous.
    if not isinstance(name, str) or not name:
        raise SessionError(f"an actor name must be a non-empty string, got {name!r}")
    if any(a.name == name for a in actors):
        raise SessionError(f"there is already an actor named '{name}'")


class Session(RenderingScene):
    """The live state of one scene, and every change to it: edits (each an undo step, or
    one step per `edit` group), hot reload of a shader file, save; `render` draws it (a
    context manager: `close` releases the renderers). A refused edit raises and changes
    nothing: a KeyError for an unknown name, a MaterialValueError (MaterialValuesError
    for `set_values` and `add_material`) for a value a property does not take, a
    SessionError for any other refusal. Undo and redo put back the same objects."""

    def __init__(self, built: BuiltScene, path: Path, cache: ParseCache | None = None,
                 root: Path | None = None, memory_budget: int = DEFAULT_BUDGET) -> None:
        super().__init__(built, path, cache, root, memory_budget)
        self.history = History()
        self._changed_outside = False  # a reload changed what save would write

    @classmethod
    def open(cls, path: Path, cache: ParseCache | None = None, root: Path | None = None,
             memory_budget: int = DEFAULT_BUDGET) -> Session:
        """Load and build a scene file (raises DiagnosticError listing every problem).
        With a root, every path the scene names must resolve inside it; what it loads must
        fit `memory_budget` bytes (wgshlb.budget)."""
        with MemoryBudget(memory_budget).active():
            built = build_scene(load_scene(Path(path), root), cache, root)
        return cls(built, Path(path), cache, root, memory_budget)

    # --- history ---

    @property
    def has_unsaved_changes(self) -> bool:
        """True after any edit or value-changing reload; false after `save`, and after
        undoing or redoing back to the saved step."""
        return self._changed_outside or not self.history.at_saved

    @property
    def undo_labels(self) -> list[str]:
        return self.history.undo_labels

    @property
    def redo_labels(self) -> list[str]:
        return self.history.redo_labels

    @contextmanager
    def edit(self, label: str) -> Iterator[None]:
        """Group every edit inside into one undo step named `label` (a slider drag)."""
        with self.history.group(label):
            yield

    def undo(self) -> bool:
        """Go back one step; False when there is none."""
        return self.history.undo()

    def redo(self) -> bool:
        """Go forward one undone step; False when there is none."""
        return self.history.redo()

    def _touch_material(self, material: Material) -> None:
        spec = self._specs[material]
        self.history.touch(("material", id(material)), lambda: MaterialRecord.of(material, spec),
                           lambda record: record.apply(material, spec))

    def _touch_actor(self, drawn: RenderActor) -> None:
        self.history.touch(("actor", id(drawn)), lambda: ActorRecord.of(drawn),
                           lambda record: record.apply(drawn))

    def _touch_structure(self) -> None:
        self.history.touch(("structure",), self._structure, self._apply_structure)

    def _structure(self) -> Structure:
        return Structure(
            tuple((n, m, self.scene.materials[n]) for n, m in self.materials.items()),
            tuple(self.actors))

    def _apply_structure(self, record: Structure) -> None:
        # In place: whoever holds `materials`, `actors` or the scene's lists sees the change.
        self.materials.clear()
        self.scene.materials.clear()
        for name, material, spec in record.materials:
            self.materials[name] = material
            self.scene.materials[name] = spec
        self.actors[:] = record.actors
        self.scene.actors[:] = [scene_actor(drawn) for drawn in record.actors]

    def _touch_fields(self, model: Camera | Light) -> None:
        self.history.touch(("fields", id(model)), lambda: field_values(model),
                           lambda record: set_field_values(model, record))

    def _touch_lights(self) -> None:
        def apply(record: tuple[Light, ...]) -> None:
            self.scene.lights[:] = record  # in place: whoever holds the list sees it

        self.history.touch(("lights",), lambda: tuple(self.scene.lights), apply)

    # --- material edits ---

    def set_value(self, material: str, name: str, value: object) -> dict[str, np.ndarray]:
        """Write one value (Material.set); returns the dependents it clamped. Undo puts
        back the value and every clamped dependent. A texture value is taken as a scene
        file takes it (`scene_file.scene_texture`)."""
        target = self.material(material)
        if name in target.textures:
            value = self._scene_texture(target, name, value)
        with self.edit(f"set {material}.{name}"):
            self._touch_material(target)
            clamped = target.set(name, value)
            self._write_spec(target, changed={name, *clamped}, written={name})
        return clamped

    def set_values(self, material: str, values: Mapping[str, object]) -> None:
        """Write several values, checked as a whole as a scene file's are (Material.update:
        in any order, nothing clamped; MaterialValuesError names every problem and
        nothing is written); one undo step."""
        target = self.material(material)
        given = self._scene_values(target, values)
        with self.edit(f"set {material}.{', '.join(values)}"):
            self._touch_material(target)
            target.update(given)
            self._write_spec(target, changed=set(values), written=set(values))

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
        _check_material_name(name, self.materials)
        material = Material(self._shader(shader), self.root)
        if values:
            material.update(self._scene_values(material, values))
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
        _check_material_name(new_name, self.materials)
        with self.edit(f"rename material {name} to {new_name}"):
            self._touch_structure()
            for drawn in self.actors:
                if drawn.material is material:
                    self._touch_actor(drawn)
                    scene_actor(drawn).material = new_name
            pairs = [(new_name if n == name else n, m, self.scene.materials[n])
                     for n, m in self.materials.items()]
            self.materials.clear()
            self.scene.materials.clear()
            for n, m, spec in pairs:
                self.materials[n] = m
                self.scene.materials[n] = spec

    # --- actor edits ---

    def assign(self, actor: ActorRef, material: str) -> None:
        """Draw an actor with another material."""
        drawn = self.actor(actor)
        target = self.material(material)
        with self.edit(f"material of {drawn.name}: {material}"):
            self._touch_actor(drawn)
            drawn.material = target
            scene_actor(drawn).material = material

    def add_actor(self, name: str, mesh: str, material: str, *,
                  position: object = (0.0, 0.0, 0.0), rotation: object = (0.0, 0.0, 0.0),
                  scale: object = (1.0, 1.0, 1.0), visible: bool = True,
                  tessellation: int | None = None, index: int | None = None) -> RenderActor:
        """A new actor, at the end or before `index`. The mesh is a built-in name or an
        .obj path relative to the scene file, as in a scene file; the vectors follow the
        scene file's rule (float32 numbers; one number fills all three)."""
        _check_actor_name(name, self.actors)
        target = self.material(material)
        vectors = [_vector(f"actor '{name}'", key, value) for key, value in
                   (("position", position), ("rotation", rotation), ("scale", scale))]
        _check_visible(name, visible)
        key, data = self._load_mesh(name, mesh, tessellation)
        at_index = len(self.actors) if index is None else index
        if isinstance(at_index, bool) or not isinstance(at_index, int) \
                or not 0 <= at_index <= len(self.actors):
            raise SessionError(f"actor index {index!r} is not within 0..{len(self.actors)}")
        model = Actor(name, mesh, material, *vectors, visible=visible,
                      tessellation=tessellation)
        drawn = render_actor(model, key, data, target)
        with self.edit(f"add actor {name}"):
            self._touch_structure()
            self.actors.insert(at_index, drawn)
            self.scene.actors.insert(at_index, model)
        return drawn

    def set_mesh(self, actor: ActorRef, mesh: str, tessellation: int | None = None) -> None:
        """Give an actor another mesh: a built-in name (with its tessellation) or an .obj
        path relative to the scene file."""
        drawn = self.actor(actor)
        key, data = self._load_mesh(drawn.name, mesh, tessellation)
        with self.edit(f"mesh of {drawn.name}: {mesh}"):
            self._touch_actor(drawn)
            model = scene_actor(drawn)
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
        _check_actor_name(new_name, self.actors)
        with self.edit(f"rename actor {drawn.name} to {new_name}"):
            self._touch_actor(drawn)
            drawn.name = scene_actor(drawn).name = new_name

    def move_actor(self, actor: ActorRef, position: object = None, rotation: object = None,
                   scale: object = None) -> None:
        """Set any of an actor's position, rotation (degrees about X, then Y, then Z) and
        scale; each is checked before any is written."""
        drawn = self.actor(actor)
        given = {key: _vector(f"actor '{drawn.name}'", key, value) for key, value in
                 (("position", position), ("rotation", rotation), ("scale", scale))
                 if value is not None}
        with self.edit(f"move {drawn.name}"):
            self._touch_actor(drawn)
            for key, value in given.items():
                setattr(drawn, key, value)
                setattr(scene_actor(drawn), key, value)

    def set_visible(self, actor: ActorRef, visible: bool) -> None:
        drawn = self.actor(actor)
        _check_visible(drawn.name, visible)
        with self.edit(f"{'show' if visible else 'hide'} {drawn.name}"):
            self._touch_actor(drawn)
            drawn.visible = scene_actor(drawn).visible = visible

    # --- camera and light edits ---

    def set_camera(self, **changes: object) -> None:
        """Set any of the camera's fields (projection, fov, height, position, target, up,
        near, far) by the scene file's [camera] rule (a refusal names the field as the
        scene file would); each is checked before any is written."""
        camera = self.scene.camera
        checked = _checked(lambda report: read_camera(changes, report, camera))
        with self.edit(f"set camera {', '.join(changes)}"):
            self._touch_fields(camera)
            set_field_values(camera, field_values(checked))

    def set_light(self, index: int, **changes: object) -> None:
        """Set any of a light's fields (type, color, position, direction, falloff, range,
        angle, on) by the scene file's [[lights]] rule; each is checked before any is
        written."""
        light = self.light(index)
        checked = _checked(lambda report: read_light(changes, report, index, light))
        with self.edit(f"set light {index} {', '.join(changes)}"):
            self._touch_fields(light)
            set_field_values(light, field_values(checked))

    def add_light(self, type: str = "point", **changes: object) -> int:
        """A new light at the end, from Light()'s defaults and the fields given (the
        scene file's rule); returns its index. Any number may be added: the renderer
        sends the first MAX_LIGHTS that are on."""
        index = len(self.scene.lights)
        light = _checked(lambda report: read_light({"type": type, **changes}, report, index))
        with self.edit(f"add {type} light"):
            self._touch_lights()
            self.scene.lights.append(light)
        return index

    def remove_light(self, index: int) -> None:
        self.light(index)
        with self.edit(f"remove light {index}"):
            self._touch_lights()
            del self.scene.lights[index]

    # --- reloading shader files ---

    def reload(self, path: Path | str) -> ReloadResult:
        """Check one of the scene's `.shlb` files again and move the materials on its
        shaders to the new versions; on errors, change nothing and return them (kept in
        `broken` until the file reloads cleanly). Not an undo step: the history moves to
        the new versions too. Refused inside an open edit (a drag): reload after it. A
        file the scene loaded that is gone now is one of its files still: its diagnostics
        say it cannot be read."""
        self.history.require_closed("reload")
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
        checked, diagnostics = checked_file(scene_files[0], target, self.library,
                                            UNCACHED if self.cache is None else self.cache,
                                            self.root)
        result = ReloadResult(shown, diagnostics)
        if checked is None or diagnostics:
            self.broken[shown] = diagnostics
            return result
        self.broken.pop(shown, None)
        newer = replace_shaders(self.library, target, checked.shaders, result)
        self._move_materials(target, newer, result)
        self.history.map_records(lambda record: migrated(record, newer, self.root,
                                                         self._spec_values))
        if not any(os.path.realpath(f) == target for f in self.library.files):
            self.library.files.append(shown)
        return result

    def _move_materials(self, target: str, newer: Newer,
                        result: ReloadResult) -> None:
        """Every Material, live or held by the history, on an earlier version of a shader
        moved to its new one (Material.switch_shader); the live ones reported."""
        moved: dict[Material, tuple[ShaderSwitch, bool]] = {}
        for material in list(self._specs.keys()):
            version = newer(material.shader)
            if version is None:
                continue
            spec = self._specs[material]
            before = (spec.shader, copy.deepcopy(spec.values))
            switch = material.switch_shader(version)
            self._write_spec(material, kept=switch.kept)
            moved[material] = switch, not same(before, (spec.shader, spec.values))
        for name, material in self.materials.items():
            if material in moved:
                result.moved[name], changed = moved[material]
                self._changed_outside |= changed
            elif material.shader.name in result.removed and of_file(material.shader, target):
                result.kept_old[name] = material.shader.name

    # --- saving ---

    def save(self, path: Path | str | None = None) -> Path:
        """Write the scene model to `path` (default: where it was loaded or last saved),
        atomically, relative paths rebased when the folder changes; the session then
        belongs to that file. Parked values are not written. Raises files.WriteError."""
        self.history.require_closed("save")
        target = Path(path) if path is not None else self.path
        folder = target.resolve().parent
        rebase = rebaser(self.folder, folder)
        if rebase is None:
            save_scene(self.scene, target)
        else:
            save_scene(rebased_scene(self.scene, {n: m.shader for n, m in
                                                  self.materials.items()}, rebase), target)
            self._rebase(rebase)
        self.path = target
        self.folder = folder
        self.history.mark_saved()
        self._changed_outside = False
        return target

    def _rebase(self, rebase: Rebase) -> None:
        """Rebase every relative path the scene and the history hold, so an undone
        removal or edit has the new paths too."""
        self.scene.shaders[:] = [rebase(s) for s in self.scene.shaders]
        models = {id(a): a for a in self.scene.actors}  # each rebased once

        def rebased(record: object) -> object:
            if isinstance(record, Structure):
                models.update((id(a), a) for a in map(scene_actor, record.actors))
            if isinstance(record, MaterialRecord | ActorRecord):
                return record.rebased(rebase)
            return record

        self.history.map_records(rebased)
        for model in models.values():
            model.mesh = rebased_mesh(model.mesh, rebase)
        for material, spec in self._specs.items():
            spec.values = rebased_textures(spec.values, material.shader, rebase)
