"""The parse cache: unchanged files are served from it, changed ones are checked again,
and what it serves equals a fresh check."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from wgshlb.language.cache import ParseCache
from wgshlb.language.library import load_library

ROOT = Path(__file__).resolve().parent.parent


def test_unchanged_files_hit_and_changed_files_miss(tmp_path: Path) -> None:
    shaders = tmp_path / "shaders"
    shutil.copytree(ROOT / "assets/shaders", shaders)
    (shaders / "broken.shlb").write_text("Shader Broken { Property { vec5 v } }\n")
    cache = ParseCache(tmp_path / "cache")
    first = load_library([shaders], cache)
    assert (cache.hits, cache.misses) == (0, 4)
    cached = ParseCache(tmp_path / "cache")
    second = load_library([shaders], cached)
    assert (cached.hits, cached.misses) == (4, 0)
    assert [d.format() for d in second.diagnostics] == [d.format() for d in first.diagnostics]
    for name, shader in first.shaders.items():
        again = second.shaders[name]
        assert [(p.name, p.type, p.default) for p in again.properties] == \
            [(p.name, p.type, p.default) for p in shader.properties]
        assert again.source.text == shader.source.text
    toon = shaders / "toon.shlb"
    toon.write_text(toon.read_text().replace("{0.5}", "{0.25}"))
    changed = ParseCache(tmp_path / "cache")
    third = load_library([shaders], changed)
    assert (changed.hits, changed.misses) == (3, 1)
    assert third.shaders["Toon"].property("partialIntensity").default == (0.25,)


def test_cross_file_duplicates_are_found_on_cache_hits(tmp_path: Path) -> None:
    main = "Method { color MainShader() { return vec4(1.0); } }"
    (tmp_path / "a.shlb").write_text(f"Shader Same {{ {main} }}\n")
    (tmp_path / "b.shlb").write_text(f"Shader Same {{ {main} }}\n")
    for _ in range(2):  # a miss, then a hit
        library = load_library([tmp_path], ParseCache(tmp_path / "cache"))
        (diagnostic,) = library.diagnostics
        assert "duplicate shader name 'Same'" in diagnostic.message


def test_check_reports_hits_and_misses(tmp_path: Path) -> None:
    env = {"WGSHLB_CACHE_DIR": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin"}
    lines = []
    for _ in range(2):
        result = subprocess.run([sys.executable, "-m", "wgshlb.cli", "check"], cwd=ROOT,
                                capture_output=True, text=True, timeout=120, env=env)
        assert result.returncode == 0, result.stderr
        lines.append(result.stdout.splitlines()[-1])
    assert lines == ["parse cache: 0 hit(s), 3 miss(es)", "parse cache: 3 hit(s), 0 miss(es)"]
