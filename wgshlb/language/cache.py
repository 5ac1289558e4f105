"""A cache of checked .shlb files keyed by their content (and the wgshlb version, the front
end's sources, the stored classes' fields and the checker's rules): a FileChecker for
`load_library` (language/library.py). An entry is data, never code: a JSON header line,
then the result, each field checked against its annotation on load; whatever else is at
an entry's path is a miss. The folder is kept under `max_bytes` (README, "Skipping what
a scene does not need")."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import re
import stat
import tempfile
import time
import types
import typing
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

from wgshlb import files
from wgshlb.diagnostics import Diagnostic, SourceFile
from wgshlb.language.library import FileResult, check_file
from wgshlb.language.model import (
    Binary,
    Bound,
    Call,
    Function,
    Negate,
    Number,
    Parameter,
    Property,
    Range,
    Reference,
    Shader,
    Text,
    TextureProperty,
)
from wgshlb.language.rules import NO_TARGET, LanguageRules
from wgshlb.language.types import PropertyType, TextureType, ValueType
from wgshlb.version import __version__

_PACKAGE = Path(__file__).resolve().parent.parent
_FRONT_END = ("diagnostics.py", "language/*.py", "language/*.lark", "language/*.txt")

FORMAT = "wgshlb-parse-cache"
FORMAT_VERSION = 1
ENTRY_SUFFIX = ".json"
DEFAULT_MAX_BYTES = 64 * 1024 * 1024  # the whole folder; evicted down to 3/4 of it
MAX_ENTRY_BYTES = 16 * 1024 * 1024  # a larger file at an entry's path is not read
SCAN_EVERY = 100  # stores between scans of the folder (other processes write too)
STALE_TEMPORARY_SECONDS = 3600  # a temporary file this old was left by a killed writer

_SUBFOLDER = re.compile(r"[0-9a-f]{2}")
_ENTRY = re.compile(r"[0-9a-f]{64}\.json")
_LEGACY = re.compile(r"[0-9a-f]{64}\.pickle")  # written by earlier versions; never read
_TEMPORARY = re.compile(r"\.tmp-[A-Za-z0-9_]+\.json")
_TEMPORARY_PREFIX = ".tmp-"
_OURS = re.compile("|".join(p.pattern for p in (_ENTRY, _LEGACY, _TEMPORARY)))

_UTIME_FOLLOWS = os.utime not in os.supports_follow_symlinks

# The only classes an entry may name. Nothing named by an entry is imported or evaluated.
_CLASSES: dict[str, type] = {cls.__name__: cls for cls in (
    FileResult, Shader, Property, Function, Parameter, Range, Bound, Number, Reference,
    Call, Negate, Binary, Text, PropertyType, ValueType, TextureProperty, TextureType,
    Diagnostic,
)}


@cache
def front_end_version() -> str:
    digest = hashlib.sha256(__version__.encode())
    for pattern in _FRONT_END:
        for path in sorted(_PACKAGE.glob(pattern)):
            digest.update(path.name.encode() + b"\0" + path.read_bytes())
    digest.update(f"{FORMAT} {FORMAT_VERSION}\n{schema()}".encode())
    return digest.hexdigest()


def default_cache_dir() -> Path | None:
    """WGSHLB_CACHE_DIR ("off" disables), else $XDG_CACHE_HOME/wgshlb or ~/.cache/wgshlb."""
    setting = os.environ.get("WGSHLB_CACHE_DIR")
    if setting == "off":
        return None
    if setting:
        return Path(setting)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "wgshlb"


# --- encoding: a result as JSON values, each object tagged with its class name ---


def _init_fields(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls) if f.init)


_FIELDS = {name: _init_fields(cls) for name, cls in _CLASSES.items()}
_SOURCE = "SourceFile"  # {"SourceFile": null} stands for the caller's source


def encode(value: object, source: SourceFile) -> Any:
    """`value` as JSON values: a list or tuple is an array, a dict (of str keys) an object,
    a dataclass of `_CLASSES` {"Name": [its init fields in order]}, and `source` (the
    file's own text, which the key already stands for) {"SourceFile": null}. Anything else
    is a TypeError: such a result is not stored."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, list | tuple):
        return [encode(item, source) for item in value]
    if isinstance(value, dict):
        if not all(isinstance(key, str) for key in value):
            raise TypeError("only dicts with str keys can be stored")
        return {key: encode(item, source) for key, item in value.items()}
    if isinstance(value, SourceFile):
        if value is not source and value != source:
            raise TypeError("a result may only refer to its own source file")
        return {_SOURCE: None}
    name = type(value).__name__
    if _CLASSES.get(name) is not type(value):
        raise TypeError(f"{type(value).__qualname__} cannot be stored")
    return {name: [encode(getattr(value, field), source) for field in _FIELDS[name]]}


@cache
def schema() -> str:
    """The classes an entry may hold, with their fields and annotations: part of the key,
    so an entry written for other fields is never decoded by position."""
    lines = []
    for name, cls in sorted(_CLASSES.items()):
        hints = typing.get_type_hints(cls)
        lines.append(f"{name}(" + ", ".join(f"{f}: {hints[f]}" for f in _FIELDS[name]) + ")")
    return "\n".join(lines)


# --- decoding: driven by the annotations of `_CLASSES`, so every value is checked ---


class InvalidEntry(ValueError):
    """An entry that is not what this version stores."""


Decoder = Callable[[Any, SourceFile], Any]


def _tagged(data: Any, tag: str) -> Any:
    if type(data) is not dict or len(data) != 1 or tag not in data:
        raise InvalidEntry(f"expected a {tag}")
    return data[tag]


def _shape(data: Any) -> str:
    """What a JSON value is, as the arms of a union are told apart."""
    if type(data) is dict:
        return next(iter(data)) if len(data) == 1 else "dict"
    return type(data).__name__


def _hint_shape(hint: Any) -> str:
    origin = typing.get_origin(hint)
    if origin in (list, tuple, dict):
        return "dict" if origin is dict else "list"
    if hint is SourceFile:
        return _SOURCE
    if hint in (bool, int, float, str, type(None)) or _CLASSES.get(hint.__name__) is hint:
        return hint.__name__
    raise TypeError(f"the parse cache cannot store a {hint!r}")


@cache
def decoder(hint: Any) -> Decoder:
    """A function that rebuilds a value of type `hint` from `encode`'s output, or raises
    InvalidEntry: each value must have the annotated type, and only classes of `_CLASSES`
    are built. A hint the model does not use is a TypeError."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint in (bool, int, float, str, type(None)):
        # An int is a float to typing (Property.default holds the ints of an int property);
        # a bool is neither. JSON keeps 1 and 1.0 apart, so each comes back as stored.
        accepted = (float, int) if hint is float else (hint,)
        def scalar(data: Any, source: SourceFile) -> Any:
            if type(data) not in accepted:
                raise InvalidEntry(f"expected {hint.__name__}")
            return data
        return scalar
    if hint is SourceFile:
        def source_file(data: Any, source: SourceFile) -> Any:
            if _tagged(data, _SOURCE) is not None:
                raise InvalidEntry("a source marker holds null")
            return source
        return source_file
    if origin is list or (origin is tuple and len(args) == 2 and args[1] is Ellipsis):
        item, build = decoder(args[0]), origin
        def sequence(data: Any, source: SourceFile) -> Any:
            if type(data) is not list:
                raise InvalidEntry("expected an array")
            return build([item(value, source) for value in data])
        return sequence
    if origin is tuple:
        items = [decoder(arg) for arg in args]
        def fixed_tuple(data: Any, source: SourceFile) -> Any:
            if type(data) is not list or len(data) != len(items):
                raise InvalidEntry(f"expected an array of {len(items)}")
            return tuple([d(value, source) for d, value in zip(items, data, strict=True)])
        return fixed_tuple
    if origin is dict and args[0] is str:
        value_decoder = decoder(args[1])
        def mapping(data: Any, source: SourceFile) -> Any:
            if type(data) is not dict:
                raise InvalidEntry("expected an object")
            return {key: value_decoder(value, source) for key, value in data.items()}
        return mapping
    if origin in (typing.Union, types.UnionType):
        arms = {_hint_shape(arm): decoder(arm) for arm in args}
        if len(arms) != len(args) or "dict" in arms and len(arms) > 1:
            raise TypeError(f"the parse cache cannot tell the arms of {hint!r} apart")
        def union(data: Any, source: SourceFile) -> Any:
            arm = arms.get(_shape(data))
            if arm is None:
                raise InvalidEntry(f"expected one of {', '.join(arms)}")
            return arm(data, source)
        return union
    if isinstance(hint, type) and _CLASSES.get(hint.__name__) is hint:
        return _instance_decoder(hint)
    raise TypeError(f"the parse cache cannot store a {hint!r}")


def _instance_decoder(cls: type) -> Decoder:
    name = cls.__name__
    fields: list[Decoder] = []  # made at first use: the model's types refer to each other

    def instance(data: Any, source: SourceFile) -> Any:
        if not fields:
            hints = typing.get_type_hints(cls)
            fields.extend(decoder(hints[field]) for field in _FIELDS[name])
        values = _tagged(data, name)
        if type(values) is not list or len(values) != len(fields):
            raise InvalidEntry(f"wrong fields for {name}")
        return cls(*[d(value, source) for d, value in zip(fields, values)])  # noqa: B905
    return instance


# --- entries: a header line, then the payload ---


def entry_header(key: str, payload: bytes) -> bytes:
    header = {"format": FORMAT, "version": FORMAT_VERSION, "key": key,
              "sha256": hashlib.sha256(payload).hexdigest()}
    return json.dumps(header, separators=(",", ":")).encode("ascii") + b"\n"


def entry_bytes(key: str, result: FileResult, source: SourceFile) -> bytes:
    payload = json.dumps(encode(result, source), separators=(",", ":"),
                         ensure_ascii=True).encode("ascii")
    return entry_header(key, payload) + payload


def parse_entry(data: bytes, key: str, source: SourceFile) -> FileResult:
    """The result an entry holds, or InvalidEntry (or another error of a bad value)."""
    head, newline, payload = data.partition(b"\n")
    if not newline or head + newline != entry_header(key, payload):
        raise InvalidEntry("not an entry of this format, version and key, or damaged")
    result = decoder(FileResult)(json.loads(payload), source)
    if type(result) is not FileResult:
        raise InvalidEntry("not a FileResult")
    return result


def _replace(temporary: str, entry: Path) -> None:
    try:
        os.replace(temporary, entry)  # atomic: a reader never sees half a file
    except IsADirectoryError:
        os.rmdir(entry)  # an empty directory in the way; a full one stays, and a miss
        os.replace(temporary, entry)


class ParseCache:
    def __init__(self, folder: Path, max_bytes: int = DEFAULT_MAX_BYTES) -> None:
        self.folder = folder
        self.max_bytes = max_bytes
        self.hits = 0
        self.misses = 0
        self._stores = 0
        self._estimate: int | None = None  # bytes of entries; None until a scan

    def key(self, source: SourceFile, rules: LanguageRules = NO_TARGET) -> str:
        parts = (front_end_version(), rules.fingerprint, source.path, source.text)
        return hashlib.sha256("\0".join(parts).encode("utf-8", "surrogatepass")).hexdigest()

    def entry_path(self, key: str) -> Path:
        return self.folder / key[:2] / f"{key}{ENTRY_SUFFIX}"

    def check_file(self, source: SourceFile, rules: LanguageRules = NO_TARGET) -> FileResult:
        key = self.key(source, rules)
        entry = self.entry_path(key)
        result = self._load(entry, key, source)
        if result is not None:
            self.hits += 1
            with contextlib.suppress(OSError):
                os.utime(entry, follow_symlinks=_UTIME_FOLLOWS)  # recently used
            return result
        self.misses += 1
        result = check_file(source, rules)
        self._store(entry, key, result, source)
        return result

    def _load(self, entry: Path, key: str, source: SourceFile) -> FileResult | None:
        """The entry's result, or None for whatever cannot be one: absent, unreadable,
        not a regular file, too large, damaged, another key's, of another format or
        version, or not a FileResult of the annotated types."""
        try:
            data = files.read_input(entry, MAX_ENTRY_BYTES, follow_links=False)
            return parse_entry(data, key, source)
        except (files.ReadError, OSError, ValueError, KeyError, TypeError, IndexError,
                AttributeError, RecursionError):
            return None  # ValueError covers InvalidEntry, JSON and Unicode errors

    def _store(self, entry: Path, key: str, result: FileResult, source: SourceFile) -> None:
        """Write the entry atomically; a result that cannot be stored, or a folder that
        cannot be written, costs only speed."""
        try:
            data = entry_bytes(key, result, source)
        except (TypeError, ValueError, RecursionError):
            return
        if len(data) > MAX_ENTRY_BYTES:
            return
        try:
            entry.parent.mkdir(parents=True, exist_ok=True)
            fd, temporary = tempfile.mkstemp(ENTRY_SUFFIX, _TEMPORARY_PREFIX, entry.parent)
            try:
                with os.fdopen(fd, "wb") as file:
                    file.write(data)
                _replace(temporary, entry)
            except BaseException:
                _unlink(temporary)
                raise
        except OSError:
            return
        self._stores += 1
        if self._estimate is not None:
            self._estimate += len(data)
        if (self._estimate is None or self._estimate > self.max_bytes
                or self._stores % SCAN_EVERY == 0):
            self._evict()

    def _evict(self) -> None:
        """Delete the least recently used entries while the folder holds more than
        max_bytes, down to 3/4 of it. Only files named like entries (in folders named like
        theirs) are counted or deleted; old pickle entries and stale temporary files go."""
        entries: list[tuple[int, int, str]] = []  # (mtime ns, size, path)
        now = time.time_ns()
        for path, name, info in _scan(self.folder, _OURS):
            if _ENTRY.fullmatch(name):
                entries.append((info.st_mtime_ns, info.st_size, path))
            elif _LEGACY.fullmatch(name) or (
                    _TEMPORARY.fullmatch(name)
                    and now - info.st_mtime_ns > STALE_TEMPORARY_SECONDS * 10**9):
                _unlink(path)
        total = sum(size for _, size, _ in entries)
        if total > self.max_bytes:
            entries.sort()
            for _, size, path in entries:
                if total <= self.max_bytes * 3 // 4:
                    break
                if _unlink(path):
                    total -= size
        self._estimate = total

    def report(self) -> str:
        return f"parse cache: {self.hits} hit(s), {self.misses} miss(es)"


def _scan(folder: Path, names: re.Pattern[str]) -> list[tuple[str, str, os.stat_result]]:
    """(path, name, stat) of the regular files matching `names` in the folder's
    two-hex-digit subfolders; symbolic links, and whatever vanishes meanwhile, are skipped."""
    found = []
    try:
        with os.scandir(folder) as subfolders:
            for subfolder in subfolders:
                if not (_SUBFOLDER.fullmatch(subfolder.name)
                        and subfolder.is_dir(follow_symlinks=False)):
                    continue
                try:
                    with os.scandir(subfolder.path) as files:
                        for file in files:
                            if not names.fullmatch(file.name):
                                continue
                            try:
                                info = file.stat(follow_symlinks=False)
                            except OSError:
                                continue
                            if stat.S_ISREG(info.st_mode):
                                found.append((file.path, file.name, info))
                except OSError:
                    continue
    except OSError:
        pass
    return found


def _unlink(path: str) -> bool:
    try:
        os.unlink(path)
        return True
    except OSError:
        return False


def default_cache() -> ParseCache | None:
    folder = default_cache_dir()
    return None if folder is None else ParseCache(folder)
