"""Loading .shlb files and folders into a library of checked shaders: reading a file,
checking it (through a checker passed in, such as language/cache.py's ParseCache, or
none), and the one rule that shader names are unique across a library (README,
"Architecture"); the shipped shaders (package data) under every scene's."""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

from wgshlb import files
from wgshlb.diagnostics import Diagnostic, SourceFile, at
from wgshlb.language.model import Shader
from wgshlb.language.parser import parse
from wgshlb.language.rules import NO_TARGET, LanguageRules
from wgshlb.language.semantics import check_shader

# The shaders installed with the package, always available under their names.
SHIPPED_SHADERS = files.SHIPPED_SHADERS


@dataclass
class Library:
    shaders: dict[str, Shader] = field(default_factory=dict)
    diagnostics: list[Diagnostic] = field(default_factory=list)
    files: list[str] = field(default_factory=list)
    # Where its shaders were looked for, as given: what an unknown name's message lists.
    searched: list[str] = field(default_factory=list)
    # Shader name -> the file and offset where the library first declares it (valid or not).
    declared: dict[str, tuple[SourceFile, int]] = field(default_factory=dict)
    # Notes, not errors: each shipped shader a file of the library overrides.
    notes: list[Diagnostic] = field(default_factory=list)

    def unknown_shader(self, name: str) -> str:
        """The message for a shader name the library does not hold: what it searched and
        what it has."""
        known = ", ".join(sorted(self.shaders)) or "none"
        return (f"unknown shader '{name}' (searched {' and '.join(self.searched) or 'nothing'}; "
                f"found: {known})")


def read_source(path: Path) -> SourceFile | Diagnostic:
    """The file's text, or a diagnostic: at 1:1 when it cannot be read (not a regular
    file, over files.SHLB_LIMIT), else at the first byte that is not UTF-8."""
    try:
        data = files.read_input(path, files.SHLB_LIMIT)
    except files.ReadError as error:
        return Diagnostic(str(path), 1, 1, f"cannot read file: {error.reason}")
    try:
        # utf-8-sig: a byte-order mark, as some Windows editors write, is not part of the text.
        return SourceFile(str(path), data.decode("utf-8-sig"))
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        line_start = data.rfind(b"\n", 0, error.start) + 1
        col = len(data[line_start : error.start].decode("utf-8", "replace")) + 1
        return Diagnostic(
            str(path), line, col,
            f"file is not UTF-8 text (byte 0x{data[error.start]:02x} cannot be decoded)",
        )


@dataclass
class FileResult:
    """What one file holds: its valid shaders, its errors, and every shader it declares
    (valid or not, by name and offset) for the library's duplicate-name check."""

    shaders: list[Shader]
    diagnostics: list[Diagnostic]
    declared: list[tuple[str, int]]


def check_file(source: SourceFile, rules: LanguageRules = NO_TARGET) -> FileResult:
    """Parse and check every shader of one file under a target's `rules`."""
    decls, diagnostics = parse(source)
    result = FileResult([], diagnostics, [])
    first: dict[str, int] = {}
    for decl in decls:
        if decl.name in first:
            diagnostics.append(duplicate_name(source, decl.offset, decl.name,
                                              defined_at(source, first[decl.name])))
            continue
        first[decl.name] = decl.offset
        result.declared.append((decl.name, decl.offset))
        shader, errors = check_shader(source, decl, rules)
        diagnostics += errors
        if shader is not None:
            result.shaders.append(shader)
    return result


class FileChecker(Protocol):
    """What checks one file for a library: ParseCache (language/cache.py), or UNCACHED."""

    def check_file(self, source: SourceFile, rules: LanguageRules = NO_TARGET
                   ) -> FileResult: ...


class _Uncached:
    def check_file(self, source: SourceFile, rules: LanguageRules = NO_TARGET) -> FileResult:
        return check_file(source, rules)


UNCACHED: FileChecker = _Uncached()  # checks every file again


def defined_at(source: SourceFile, offset: int) -> str:
    """Where a declaration is, as a duplicate's message names it: path:line:col."""
    line, col = source.position(offset)
    return f"{source.path}:{line}:{col}"


def duplicate_name(source: SourceFile, offset: int, name: str, first: str) -> Diagnostic:
    return at(source, offset, f"duplicate shader name '{name}' (first defined at {first})")


def duplicate_names(source: SourceFile, declared: list[tuple[str, int]],
                    first: Mapping[str, str]) -> list[Diagnostic]:
    """The rule that a library's shader names are unique: a diagnostic at each of the
    (name, offset) pairs `declared` in `source` whose name `first` holds (name -> where
    another file of the library declared it, as `defined_at` writes it)."""
    return [duplicate_name(source, offset, name, first[name])
            for name, offset in declared if name in first]


def parse_source(source: SourceFile, rules: LanguageRules = NO_TARGET,
                 ) -> tuple[list[Shader], list[Diagnostic]]:
    result = check_file(source, rules)
    return result.shaders, result.diagnostics


def shlb_files(paths: list[Path]) -> tuple[list[Path], list[Diagnostic]]:
    """The .shlb files named or found under the given paths (folders: files.scan_shlb).

    A file reached twice (named twice, named and inside a named folder, or through a
    symlink) is listed once, under the first path that reached it.
    """
    found: list[Path] = []
    problems: list[Diagnostic] = []
    for path in paths:
        if path.is_dir():
            try:
                found += files.scan_shlb(path)
            except files.PathRefused as error:
                problems.append(Diagnostic(str(path), 1, 1, str(error)))
        elif os.path.lexists(path):
            found.append(path)  # read_source refuses what is not a regular file
        else:
            problems.append(Diagnostic(str(path), 1, 1, "no such file or folder"))
    unique: list[Path] = []
    seen: set[str] = set()
    for path in found:
        resolved = os.path.realpath(path)
        if resolved not in seen:
            seen.add(resolved)
            unique.append(path)
    return unique, problems


def load_library(paths: list[Path], cache: FileChecker | None = None,
                 rules: LanguageRules = NO_TARGET) -> Library:
    """Load shaders from files and folders; shader names must be unique across them.

    With a cache (a FileChecker), a file whose content was checked before (under the same
    rules) is not parsed again. A target's `rules` (`Target.language_rules`) reserve its
    templates' names.
    """
    checker = UNCACHED if cache is None else cache
    found, diagnostics = shlb_files(paths)
    library = Library(diagnostics=diagnostics, files=[str(f) for f in found],
                      searched=[str(p) for p in paths])
    declared: dict[str, str] = {}  # shader name -> where it was first declared
    for path in found:
        source = read_source(path)
        if isinstance(source, Diagnostic):
            library.diagnostics.append(source)
            continue
        result = checker.check_file(source, rules)
        library.diagnostics += result.diagnostics
        library.diagnostics += duplicate_names(source, result.declared, declared)
        duplicates = {name for name, _ in result.declared if name in declared}
        for name, offset in result.declared:
            if name not in declared:
                declared[name] = defined_at(source, offset)
                library.declared[name] = (source, offset)
        library.shaders.update((s.name, s) for s in result.shaders if s.name not in duplicates)
    return library


def is_shipped(path: str | os.PathLike[str]) -> bool:
    """Whether a file is one of the package's own (its shipped shaders and their images)."""
    return Path(os.path.realpath(path)).is_relative_to(SHIPPED_SHADERS.parent)


def shipped_beneath(library: Library, cache: FileChecker | None = None,
                    rules: LanguageRules = NO_TARGET) -> list[Shader]:
    """The shipped shaders to add beneath `library`: those whose names no file of the
    library declares. A declaration that overrides a shipped shader gets a note in
    `library.notes`; shipped files the library loaded itself (named, or through a
    symlink) are its own already."""
    own = {os.path.realpath(f) for f in library.files}
    shipped_files, _ = shlb_files([SHIPPED_SHADERS])
    shipped = load_library([f for f in shipped_files if os.path.realpath(f) not in own],
                           cache, rules)
    library.searched.append(f"the shipped shaders ({SHIPPED_SHADERS})")
    beneath = []
    for shader in shipped.shaders.values():
        if shader.name in library.declared:
            note = at(*library.declared[shader.name], f"{shader.name} overrides the shipped "
                      f"{shader.name} ({shader.source.path})")
            library.notes.append(replace(note, severity="note"))
        else:
            beneath.append(shader)
    return beneath
