"""`wgshlb.open`: a scene file as a Session, the package's one-call entry (README, "The
Session"). Apart from the package's __init__, which imports nothing before it is asked,
so that `python -m wgshlb` starts (and a Ctrl-C then ends it) quietly."""

from __future__ import annotations

from pathlib import Path

from wgshlb.budget import DEFAULT_BUDGET
from wgshlb.language.cache import default_cache
from wgshlb.session import Session, SessionError


def open(path: Path | str, *, root: Path | str | None = None,
         memory_budget: int | None = None) -> Session:
    """Load a scene file (raises DiagnosticError listing every problem at its line) as a
    Session, through the parse cache `wgshlb render` uses. With a root, every path the
    scene names must resolve inside it; `memory_budget` is in bytes (default 2 GiB, as
    the command line's). Use it in a `with` block, or call `close()`, to release the
    renderers `render` makes."""
    if root is not None and not Path(root).is_dir():
        raise SessionError(f"root {root}: not a folder")
    return Session.open(Path(path), default_cache(),
                        None if root is None else Path(root).resolve(),
                        DEFAULT_BUDGET if memory_budget is None else memory_budget)
