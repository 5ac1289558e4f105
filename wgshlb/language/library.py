"""Loading .shlb files and folders into a library of checked shaders."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from wgshlb import files
from wgshlb.diagnostics import Diagnostic, SourceFile, at
from wgshlb.language.model import Shader
from wgshlb.language.parser import parse
from wgshlb.language.rules import NO_TARGET, LanguageRules
from wgshlb.language.semantics import check_shader

if TYPE_CHECKING:
    from wgshlb.language.cache import ParseCache


@dataclass
class Library:
    shaders: dict[str, Shader] = field(default_factory=dict)
    diagnostics: list[Diagnostic] = field(default_factory=list)
    files: list[str] = field(default_factory=list)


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
            line, col = source.position(first[decl.name])
            diagnostics.append(at(source, decl.offset, f"duplicate shader name '{decl.name}' "
                                                       f"(first defined at {source.path}:"
                                                       f"{line}:{col})"))
            continue
        first[decl.name] = decl.offset
        result.declared.append((decl.name, decl.offset))
        shader, errors = check_shader(source, decl, rules)
        diagnostics += errors
        if shader is not None:
            result.shaders.append(shader)
    return result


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


def load_library(paths: list[Path], cache: ParseCache | None = None,
                 rules: LanguageRules = NO_TARGET) -> Library:
    """Load shaders from files and folders; shader names must be unique across them.

    With a cache, a file whose content was checked before (under the same rules) is not
    parsed again. A target's `rules` (`Target.language_rules`) reserve its templates' names.
    """
    found, diagnostics = shlb_files(paths)
    library = Library(diagnostics=diagnostics, files=[str(f) for f in found])
    declared: dict[str, str] = {}  # shader name -> where it was first declared
    for path in found:
        source = read_source(path)
        if isinstance(source, Diagnostic):
            library.diagnostics.append(source)
            continue
        result = cache.check_file(source, rules) if cache else check_file(source, rules)
        library.diagnostics += result.diagnostics
        duplicates = set()
        for name, offset in result.declared:
            if name in declared:
                duplicates.add(name)
                library.diagnostics.append(at(source, offset, (
                    f"duplicate shader name '{name}' (first defined at {declared[name]})")))
            else:
                line, col = source.position(offset)
                declared[name] = f"{source.path}:{line}:{col}"
        library.shaders.update((s.name, s) for s in result.shaders if s.name not in duplicates)
    return library
