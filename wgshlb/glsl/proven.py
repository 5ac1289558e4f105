"""Shaders proven safe: the fragment stages naga has compiled without an error in the
compile worker, remembered on disk, so that a later run need not start a worker to check
them again (the worker costs a process with its own wgpu device: 0.8 s of the demo's
first picture on lavapipe).

An entry is an empty file named by the SHA-256 of the GLSL text and the wgpu version
(whose naga decides). Someone who can write the folder can forge an entry; all it can do
is have a shader compiled in the process without the worker's protection, so a renderer
for untrusted scenes (`--root`) does not read them. At most MAX_ENTRIES are kept; when
there are more, the oldest half goes.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import wgpu

from wgshlb.language.cache import default_cache_dir

MAX_ENTRIES = 10_000


class ProvenShaders:
    def __init__(self, folder: Path) -> None:
        self.folder = folder

    @classmethod
    def default(cls) -> ProvenShaders | None:
        """In the parse cache's folder (WGSHLB_CACHE_DIR=off turns both off)."""
        base = default_cache_dir()
        return None if base is None else cls(base / "proven")

    def _entry(self, glsl: str) -> Path:
        digest = hashlib.sha256(f"wgpu {wgpu.__version__}\n{glsl}".encode()).hexdigest()
        return self.folder / digest

    def __contains__(self, glsl: str) -> bool:
        return self._entry(glsl).is_file()

    def add(self, glsl: str) -> None:
        """Remember `glsl` as proven; a folder that cannot be written is left alone."""
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._entry(glsl).touch()
            entries = list(os.scandir(self.folder))
            if len(entries) > MAX_ENTRIES:
                entries.sort(key=lambda entry: entry.stat().st_mtime)
                for entry in entries[: len(entries) // 2]:
                    os.unlink(entry.path)
        except OSError:
            return
