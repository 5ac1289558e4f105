"""A cache of checked .shlb files keyed by their content, so unchanged files are not
parsed again. The key also covers the wgshlb version and the front end's own sources
(grammar, checks, templates), so a changed wgshlb never reads stale results."""

from __future__ import annotations

import hashlib
import os
import pickle
import tempfile
from functools import cache
from pathlib import Path

from wgshlb import __version__
from wgshlb.diagnostics import SourceFile
from wgshlb.language.library import FileResult, check_file

_PACKAGE = Path(__file__).resolve().parent.parent
_FRONT_END = ("language/*.py", "language/*.lark", "language/*.txt", "shaders/*.glsl")


@cache
def front_end_version() -> str:
    digest = hashlib.sha256(__version__.encode())
    for pattern in _FRONT_END:
        for path in sorted(_PACKAGE.glob(pattern)):
            digest.update(path.name.encode() + b"\0" + path.read_bytes())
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


class ParseCache:
    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.hits = 0
        self.misses = 0

    def _entry(self, source: SourceFile) -> Path:
        key = hashlib.sha256("\0".join((front_end_version(), source.path, source.text))
                             .encode("utf-8", "surrogatepass")).hexdigest()
        return self.folder / key[:2] / f"{key}.pickle"

    def check_file(self, source: SourceFile) -> FileResult:
        entry = self._entry(source)
        try:
            result = pickle.loads(entry.read_bytes())
            if isinstance(result, FileResult):
                self.hits += 1
                return result
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError):
            pass  # absent, or unreadable: check the file again
        self.misses += 1
        result = check_file(source)
        try:
            data = pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL)
            entry.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=entry.parent, delete=False) as temporary:
                temporary.write(data)
            os.replace(temporary.name, entry)  # atomic: a reader never sees half a file
        except (OSError, RecursionError):
            pass  # a read-only cache folder, or a result too deep to store, costs only speed
        return result

    def report(self) -> str:
        return f"parse cache: {self.hits} hit(s), {self.misses} miss(es)"


def default_cache() -> ParseCache | None:
    folder = default_cache_dir()
    return None if folder is None else ParseCache(folder)
