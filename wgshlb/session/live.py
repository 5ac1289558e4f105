"""The live scene a Session edits: its objects (library, scene model, Materials, drawn
actors, each referring to its scene actor), how to look them up, the memory budget they
load under, and the rule that writes a material's values into the scene model (README,
"The Session")."""

from __future__ import annotations

import weakref
from collections.abc import Iterable, Mapping
from contextlib import AbstractContextManager
from pathlib import Path

from wgshlb import files
from wgshlb.budget import DEFAULT_BUDGET, MemoryBudget
from wgshlb.diagnostics import Diagnostic
from wgshlb.language.cache import ParseCache
from wgshlb.language.library import Library
from wgshlb.language.model import Shader
from wgshlb.material import Material, MaterialValueError
from wgshlb.scene.build import BuiltScene, RenderActor, load_mesh
from wgshlb.scene.meshes import MeshData, MeshError, mesh_bytes
from wgshlb.scene.model import Light, MaterialSpec, Scene
from wgshlb.scene.scene_file import scene_texture
from wgshlb.scene.values import SpecValues, only
from wgshlb.session.records import scene_actor
from wgshlb.texture.texture import (
    Texture,
    TextureValueError,
    budget_key,
    default_problems,
    texture_bytes,
)

ActorRef = int | str | RenderActor  # an index into `actors`, an actor's name, or the actor


class SessionError(ValueError):
    """An edit the session refuses; nothing was changed."""


class NoSuchIndex(SessionError, IndexError):
    """An actor or light index outside the scene's (negative ones too): a SessionError
    like every refused edit, and the IndexError a sequence gives."""


def _scene_index(what: str, index: object, count: int) -> int:
    """`index` among `count` actors or lights: 0 up to count - 1, none counted from the
    end, so that a message names the thing as the scene file does (actors[2]); a
    SessionError otherwise."""
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < count:
        raise NoSuchIndex(f"no {what} {index!r} (the scene has {count})")
    return index


class LiveScene:
    """The objects of one scene as drawn: `library`, the scene model (`scene`), its
    Materials by name (`materials`) and the actors drawn (`actors`, in the scene's order,
    each drawn from its scene actor, `model`). The Session changes them."""

    def __init__(self, built: BuiltScene, path: Path, cache: ParseCache | None = None,
                 root: Path | None = None, memory_budget: int = DEFAULT_BUDGET) -> None:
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
        self.broken: dict[str, list[Diagnostic]] = {}  # file -> its last failed reload
        # Every Material the live scene or the history holds, with its spec. Weak: a
        # Material that nothing can bring back any more is forgotten.
        self._specs: weakref.WeakKeyDictionary[Material, MaterialSpec] = \
            weakref.WeakKeyDictionary(
                (self.materials[n], self.scene.materials[n]) for n in self.materials)
        # Loaded meshes by key, so that actors with one key share one; weak: a mesh no
        # actor (live or in the history) draws is forgotten.
        self._meshes: weakref.WeakValueDictionary[str, MeshData] = \
            weakref.WeakValueDictionary((a.mesh_key, a.mesh) for a in self.actors)
        self._values = SpecValues(root)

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

    def material(self, name: str) -> Material:
        try:
            return self.materials[name]
        except KeyError:
            known = ", ".join(self.materials) or "none"
            raise KeyError(f"no material '{name}' (the scene has: {known})") from None

    def material_name(self, actor: ActorRef) -> str:
        """The name of the material an actor (index, name or drawn actor) is drawn with."""
        return scene_actor(self.actor(actor)).material

    def _shader(self, name: str) -> Shader:
        """A library shader for a material to take. A shader the scene did not use when it
        was loaded had its default images checked by nobody: one that cannot be used (such
        as one outside the root, which is not opened) refuses it with a SessionError."""
        try:
            shader = self.library.shaders[name]
        except KeyError:
            raise KeyError(self.library.unknown_shader(name)) from None
        with self.loading():
            problems = default_problems(shader, self.root)
        if problems:
            raise SessionError(f"shader '{name}' cannot be used: " + "; ".join(
                f"{p.path}:{p.line}:{p.col}: {p.message}" for p in problems))
        return shader

    def actor_index(self, actor: ActorRef) -> int:
        """The index of an actor given by index (0 up to the count, none from the end), by
        name (a name must be unique) or as one of `actors`."""
        if isinstance(actor, RenderActor):
            found = [i for i, a in enumerate(self.actors) if a is actor]
            if not found:
                raise KeyError(f"actor '{actor.name}' is not one of this scene's")
            return found[0]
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

    def light(self, index: int) -> Light:
        """The scene model's light at `index` (0 up to the count; no index from the end,
        so that messages name the light as the scene file does)."""
        return self.scene.lights[_scene_index("light", index, len(self.scene.lights))]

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
        if texture.path is None and texture != self._values.default(material.shader)[name]:
            raise MaterialValueError(name, f"a scene's texture is an image file; "
                                           f"{texture.image.source} has none to save")
        return texture

    def _scene_values(self, material: Material,
                      values: Mapping[str, object]) -> dict[str, object]:
        """Values as a scene file gives them: its textures taken as `_scene_texture` does."""
        return {name: self._scene_texture(material, name, value) if name in material.textures
                else value for name, value in values.items()}

    def _spec_values(self, material: Material, previous: Mapping[str, object],
                     changed: Iterable[str] | None = None, written: Iterable[str] = ()) -> dict:
        return self._values.of(material, previous, self.folder, changed, written)

    def _write_spec(self, material: Material, changed: Iterable[str] | None = None,
                    written: Iterable[str] = (), kept: Iterable[str] | None = None) -> None:
        """Rewrite the material's spec values. After a shader switch, `kept` names the
        values that stayed: only their keys are kept, since another property's key (one
        that changed type, say) would pin that property's new default into the file."""
        spec = self._specs[material]
        previous = spec.values if kept is None else only(spec.values, kept)
        spec.values = self._spec_values(material, previous, changed, written)
        spec.shader = material.shader.name

    def reflectivity(self) -> dict[int, float]:
        """id(Material) -> its scene entry's `trace = { reflectivity = R }`, for the
        materials that reflect: what the ray tracer blends their mirror images by."""
        return {id(self.materials[name]): spec.reflectivity
                for name, spec in self.scene.materials.items()
                if name in self.materials and spec.reflectivity}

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

    def _load_mesh(self, name: str, mesh: object, tessellation: object,
                   ) -> tuple[str, MeshData]:
        """An actor's mesh as a scene file names it (SessionError if it cannot be used)."""
        if tessellation is not None and (isinstance(tessellation, bool)
                                         or not isinstance(tessellation, int)):
            raise SessionError(f"actor '{name}'.tessellation: expected an integer, "
                               f"got {tessellation!r}")
        if not isinstance(mesh, str):
            raise SessionError(f"actor '{name}'.mesh: expected a string, got {mesh!r}")
        known = dict(self._meshes)  # held strongly while loading
        try:
            with self.loading():
                key, data = load_mesh(self.folder, mesh, tessellation, known, self.root)
        except MeshError as error:
            raise SessionError(f"actor '{name}'.mesh: {error}") from None
        self._meshes[key] = data
        return key, data
