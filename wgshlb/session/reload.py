"""Hot reload of one .shlb file for the Session: the file checked as a whole (by the
library's rules), its shaders put in the library in place of their earlier versions, and
an undo record moved to the new version (README, "The Session")."""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from wgshlb.diagnostics import Diagnostic
from wgshlb.language.library import (
    FileChecker,
    FileResult,
    Library,
    defined_at,
    duplicate_names,
    is_shipped,
    read_source,
)
from wgshlb.language.model import Shader
from wgshlb.material import Material, ShaderSwitch
from wgshlb.scene.build import SCENE_RULES
from wgshlb.scene.values import only
from wgshlb.session.records import MaterialRecord
from wgshlb.texture.texture import default_problems

Newer = Callable[[Shader], Shader | None]  # the new version of a shader, if it has one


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


def of_file(shader: Shader, target: str) -> bool:
    """Whether `shader` was read from the file whose real path is `target`."""
    return os.path.realpath(shader.source.path) == target


def checked_file(path: Path, target: str, library: Library, checker: FileChecker,
                 root: Path | None) -> tuple[FileResult | None, list[Diagnostic]]:
    """The file checked as a whole: its result, and every problem that keeps it from
    being used (unreadable, not UTF-8, parse and semantic errors, a name another file of
    the library declares, a default image that cannot be used)."""
    source = read_source(path)
    if isinstance(source, Diagnostic):
        return None, [source]
    checked = checker.check_file(source, SCENE_RULES)
    others = {name: defined_at(shader.source, shader.offset)  # a shipped one is overridden
              for name, shader in library.shaders.items()
              if not of_file(shader, target) and not is_shipped(shader.source.path)}
    diagnostics = [*checked.diagnostics, *duplicate_names(source, checked.declared, others)]
    for shader in checked.shaders:
        diagnostics += default_problems(shader, root)
    return checked, diagnostics


def replace_shaders(library: Library, target: str, shaders: list[Shader],
                    result: ReloadResult) -> Newer:
    """Put the file's `shaders` in the library, where their earlier versions stood (a
    shader whose text did not change keeps its object; one no longer in the file leaves);
    returns how to find the new version of any earlier one."""
    old = {n: s for n, s in library.shaders.items() if of_file(s, target)}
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
    kept: dict[str, Shader] = {}
    for name, shader in library.shaders.items():
        if name in new:
            kept[name] = new[name]
        elif name not in old:
            kept[name] = shader
    kept.update((n, s) for n, s in new.items() if n not in kept)
    library.shaders.clear()
    library.shaders.update(kept)

    def newer(shader: Shader) -> Shader | None:
        if shader.name in new and shader is not new[shader.name] and of_file(shader, target):
            return new[shader.name]
        return None

    return newer


def migrated(record: object, newer: Newer, root: Path | None,
             spec_values: Callable[[Material, Mapping[str, object]], dict]) -> object:
    """A material record of the history moved to the new version of its shader by the
    rule live materials follow, so undo never brings back a stale version; any other
    record as it is. `spec_values` writes a material's spec values from earlier ones."""
    if not isinstance(record, MaterialRecord):
        return record
    version = newer(record.state.shader)
    if version is None:
        return record
    scratch = Material(record.state.shader, root)
    scratch.restore(record.state)
    switch = scratch.switch_shader(version)
    return MaterialRecord(scratch.snapshot(), version.name,
                          spec_values(scratch, only(record.values, switch.kept)))
