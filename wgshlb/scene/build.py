"""From a loaded scene file to what the renderer draws: Materials bound to shaders of the
library, meshes, and actors; every error at its scene-file key. `load_mesh` and
`render_actor` also build the one actor a Session adds."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from wgshlb import files
from wgshlb.changes import ChangeCounter
from wgshlb.glsl.targets import DEFAULT_TARGET
from wgshlb.language.cache import ParseCache
from wgshlb.language.library import Library, load_library, shipped_beneath
from wgshlb.language.model import Shader
from wgshlb.language.types import SAMPLING_FUNCTIONS
from wgshlb.material import Material, MaterialValueError, MaterialValuesError
from wgshlb.scene.meshes import (
    BUILTIN_MESHES,
    DEFAULT_TESSELLATION,
    MeshData,
    MeshError,
    builtin_mesh,
    load_obj,
)
from wgshlb.scene.model import Actor
from wgshlb.scene.scene_file import SceneFile, scene_texture
from wgshlb.texture.texture import TextureValueError, default_problems

# Scenes are drawn through the default (vulkan) target: its template names are reserved.
SCENE_RULES = DEFAULT_TARGET.language_rules


# Every change to any RenderActor: its `stamp` is the count at its last change.
ACTOR_CHANGES = ChangeCounter()


@dataclass
class RenderActor:
    """An actor ready to draw: its mesh, its Material and its transform. Each assignment
    stamps it (wgshlb.changes): the frame planner keeps the actors as arrays and reads
    again only those whose stamp moved. Values are replaced, never mutated in place."""

    name: str
    mesh: MeshData
    mesh_key: str  # actors with equal keys share one GPU mesh
    material: Material
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    visible: bool = True
    lod: str | None = None  # a built-in mesh kind drawn at the level its size needs
    # The scene actor this one is drawn from (what a Session edits and saves); None for
    # one made without a scene file.
    model: Actor | None = None

    def __setattr__(self, name: str, value: object) -> None:
        object.__setattr__(self, name, value)
        object.__setattr__(self, "stamp", ACTOR_CHANGES.stamp())


@dataclass
class BuiltScene:
    file: SceneFile
    library: Library
    materials: dict[str, Material]
    actors: list[RenderActor]


def scene_library(file: SceneFile, cache: ParseCache | None = None,
                  root: Path | None = None) -> Library:
    """The shaders the scene's `shaders` paths name, relative to the scene file, over the
    shipped ones (which they override by name); a path the policy refuses
    (files.shader_files) is an error at the `shaders` key, unread."""
    paths: list[Path] = []
    for entry in file.scene.shaders:
        try:
            paths += files.shader_files(file.folder / entry, root, shown=entry)
        except files.PathRefused as error:
            file.error(("shaders",), f"shaders: {error}")
    library = load_library(paths, cache, SCENE_RULES)
    # As the scene names them, relative to its file.
    library.searched = [f"shaders = {json.dumps(file.scene.shaders)}"] if paths else []
    library.shaders.update((s.name, s) for s in shipped_beneath(library, cache, SCENE_RULES))
    for diagnostic in library.diagnostics:
        file.diagnostics.append(diagnostic)
    return library


def build_materials(file: SceneFile, library: Library,
                    root: Path | None = None) -> dict[str, Material]:
    """The scene's materials. A shader's default image that cannot be used is an error at
    its .shlb line; a scene's texture values are taken relative to the scene file."""
    materials: dict[str, Material] = {}
    checked: set[str] = set()
    for name, spec in file.scene.materials.items():
        shader = library.shaders.get(spec.shader)
        if shader is None:
            file.error(("materials", name, "shader"),
                       f"materials.{name}.shader: {library.unknown_shader(spec.shader)}")
            continue
        if shader.name not in checked:
            checked.add(shader.name)
            file.diagnostics += default_problems(shader, root)
        try:
            material = Material(shader, root)
        except MaterialValueError:  # a default image: reported at its .shlb line above
            continue
        values = dict(spec.values)
        for key, texture in material.textures.items():
            if key in values:
                try:
                    values[key] = scene_texture(values[key], texture, file.folder, root)
                except TextureValueError as error:
                    file.error(("materials", name, key), f"materials.{name}.{key}: {error}")
                    del values[key]
        try:
            material.update(values)  # as a whole: any key order, defaults included
        except MaterialValuesError as error:
            for key, problem in error.errors.items():
                reason = problem.args[0] if isinstance(problem, KeyError) else problem.reason
                file.error(("materials", name, key), f"materials.{name}.{key}: {reason}")
        materials[name] = material
    return materials


def load_mesh(folder: Path, kind: str, tessellation: int | None,
              cache: dict[str, MeshData], root: Path | None = None) -> tuple[str, MeshData]:
    """An actor's mesh and the key under which actors share it: a built-in mesh, or an
    .obj file relative to `folder` (inside `root` when one is given). Meshes already in
    `cache` are not built again; raises MeshError saying why there is none."""
    if kind in BUILTIN_MESHES:
        key = f"{kind}:{tessellation}"
    elif files.has_suffix(kind, files.OBJ_SUFFIX):
        try:
            key = str(files.mesh_file(folder / kind, root, shown=kind))
        except files.PathRefused as error:
            raise MeshError(str(error)) from None
    else:
        raise MeshError(f"unknown mesh '{kind}' (built-in: {', '.join(BUILTIN_MESHES)}; "
                        f"or a path to an .obj file)")
    if key not in cache:
        cache[key] = (builtin_mesh(kind, tessellation) if kind in BUILTIN_MESHES
                      else load_obj(Path(key)))
    return key, cache[key]


def _mesh(file: SceneFile, kind: str, tessellation: int | None, index: int,
          cache: dict[str, MeshData], root: Path | None = None) -> tuple[str, MeshData] | None:
    """The actor's mesh and its key, or None after an error at the actor's mesh key."""
    try:
        return load_mesh(file.folder, kind, tessellation, cache, root)
    except MeshError as error:
        file.error(("actors", index, "mesh"), f"actors[{index}].mesh: {error}")
        return None


def samples_texture(shader: Shader) -> bool:
    """Whether the shader's code samples one of its textures (the only use the checker
    lets code make of a texture): what a mesh's texture coordinates matter to."""
    return bool(shader.textures) and any(
        call[1] in SAMPLING_FUNCTIONS for function in shader.functions
        for call in function.calls(shader.source))


def render_actor(actor: Actor, mesh_key: str, mesh: MeshData, material: Material) -> RenderActor:
    """The RenderActor of a scene actor, with its mesh and its Material. A built-in mesh
    that takes a tessellation and is given none is drawn at the level of detail its size
    on screen needs (the renderer's choice); `mesh` is then its default level."""
    return RenderActor(actor.name, mesh, mesh_key, material, actor.position, actor.rotation,
                       actor.scale, actor.visible, lod_kind(actor.mesh, actor.tessellation),
                       actor)


def lod_kind(mesh: str, tessellation: int | None) -> str | None:
    """The kind a renderer chooses the level of: a built-in mesh that takes a
    tessellation and was given none ("auto")."""
    return mesh if tessellation is None and mesh in DEFAULT_TESSELLATION else None


def build_scene(file: SceneFile, cache: ParseCache | None = None,
                root: Path | None = None) -> BuiltScene:
    """Everything the renderer needs; raises DiagnosticError listing every problem. With
    a root, every path the scene names must resolve inside it."""
    library = scene_library(file, cache, root)
    materials = build_materials(file, library, root)
    meshes: dict[str, MeshData] = {}
    warned: set[str] = set()  # the meshes whose warnings were reported
    actors: list[RenderActor] = []
    for index, actor in enumerate(file.scene.actors):
        mesh = _mesh(file, actor.mesh, actor.tessellation, index, meshes, root)
        material = materials.get(actor.material)
        if mesh is None or material is None:
            continue
        # A mesh's warnings (an OBJ without texture coordinates) at the first actor that
        # samples a texture on it: elsewhere the coordinates are never read.
        if mesh[0] not in warned and samples_texture(material.shader):
            warned.add(mesh[0])
            for warning in mesh[1].warnings:
                file.warn(("actors", index, "mesh"), f"actors[{index}].mesh: {warning}")
        actors.append(render_actor(actor, mesh[0], mesh[1], material))
    file.raise_errors()
    return BuiltScene(file, library, materials, actors)
