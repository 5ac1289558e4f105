"""The relative paths of a scene (shader entries, OBJ meshes, texture files) read again
from another folder, for saving a scene somewhere else (README, "The Session")."""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path

from wgshlb.language.model import Shader
from wgshlb.scene.meshes import BUILTIN_MESHES
from wgshlb.scene.model import Scene

Rebase = Callable[[str], str]


def rebaser(old: Path, new: Path) -> Rebase | None:
    """How a path relative to folder `old` reads from folder `new`; None if they are the
    same. Absolute paths stay as they are."""
    if new == old:
        return None

    def rebase(entry: str) -> str:
        if os.path.isabs(entry):
            return entry
        return Path(os.path.relpath(os.path.normpath(old / entry), new)).as_posix()

    return rebase


def rebased_mesh(mesh: str, rebase: Rebase) -> str:
    """An actor's mesh: a built-in name stays, an OBJ path is rebased."""
    return mesh if mesh in BUILTIN_MESHES else rebase(mesh)


def rebased_textures(values: Mapping[str, object], shader: Shader, rebase: Rebase) -> dict:
    """Spec values with the file of each texture value (of `shader`) rebased."""
    rebased = dict(values)
    for prop in shader.textures:
        value = rebased.get(prop.name)
        if isinstance(value, str):
            rebased[prop.name] = rebase(value)
        elif isinstance(value, dict) and isinstance(value.get("file"), str):
            rebased[prop.name] = {**value, "file": rebase(value["file"])}
    return rebased


def rebased_scene(scene: Scene, shaders: Mapping[str, Shader], rebase: Rebase) -> Scene:
    """A copy of `scene` with every relative path rebased; `shaders` gives each material's
    shader (what says which of its values are textures)."""
    return replace(
        scene, shaders=[rebase(s) for s in scene.shaders],
        materials={name: replace(spec, values=rebased_textures(spec.values, shaders[name],
                                                                rebase))
                   for name, spec in scene.materials.items()},
        actors=[replace(a, mesh=rebased_mesh(a.mesh, rebase)) for a in scene.actors])
