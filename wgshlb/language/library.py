"""Loading .shlb files and folders into a library of checked shaders."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from wgshlb.diagnostics import Diagnostic, SourceFile, at
from wgshlb.language.model import Shader
from wgshlb.language.parser import parse
from wgshlb.language.semantics import check_shader

SHLB_SUFFIX = ".shlb"


@dataclass
class Library:
    shaders: dict[str, Shader] = field(default_factory=dict)
    diagnostics: list[Diagnostic] = field(default_factory=list)
    files: list[str] = field(default_factory=list)


def read_source(path: Path) -> SourceFile | Diagnostic:
    """The file's text, or a diagnostic at the first byte that is not UTF-8."""
    try:
        data = path.read_bytes()
    except OSError as error:
        return Diagnostic(str(path), 1, 1, f"cannot read file: {error.strerror}")
    try:
        return SourceFile(str(path), data.decode("utf-8"))
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        line_start = data.rfind(b"\n", 0, error.start) + 1
        col = len(data[line_start : error.start].decode("utf-8", "replace")) + 1
        return Diagnostic(
            str(path), line, col,
            f"file is not UTF-8 text (byte 0x{data[error.start]:02x} cannot be decoded)",
        )


def parse_source(
    source: SourceFile, declared: dict[str, str] | None = None
) -> tuple[list[Shader], list[Diagnostic]]:
    """Parse and check every shader of one file.

    `declared` maps the shader names met so far (in earlier files too) to where they
    were declared; a name seen again is an error even where the first shader had errors.
    """
    declared = {} if declared is None else declared
    decls, diagnostics = parse(source)
    shaders: list[Shader] = []
    for decl in decls:
        if decl.name in declared:
            diagnostics.append(at(source, decl.offset, f"duplicate shader name '{decl.name}' "
                                                       f"(first defined at {declared[decl.name]})"))
            continue
        line, col = source.position(decl.offset)
        declared[decl.name] = f"{source.path}:{line}:{col}"
        shader, errors = check_shader(source, decl)
        diagnostics += errors
        if shader is not None:
            shaders.append(shader)
    return shaders, diagnostics


def shlb_files(paths: list[Path]) -> tuple[list[Path], list[Diagnostic]]:
    """The .shlb files named or found (recursively, sorted) under the given paths."""
    files: list[Path] = []
    missing: list[Diagnostic] = []
    for path in paths:
        if path.is_dir():
            files += sorted(p for p in path.rglob(f"*{SHLB_SUFFIX}") if p.is_file())
        elif path.is_file():
            files.append(path)
        else:
            missing.append(Diagnostic(str(path), 1, 1, "no such file or folder"))
    return files, missing


def load_library(paths: list[Path]) -> Library:
    """Load shaders from files and folders; shader names must be unique across them."""
    files, diagnostics = shlb_files(paths)
    library = Library(diagnostics=diagnostics, files=[str(f) for f in files])
    declared: dict[str, str] = {}
    for path in files:
        source = read_source(path)
        if isinstance(source, Diagnostic):
            library.diagnostics.append(source)
            continue
        shaders, errors = parse_source(source, declared)
        library.diagnostics += errors
        library.shaders.update((shader.name, shader) for shader in shaders)
    return library
