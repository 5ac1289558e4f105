"""The parse cache: unchanged files are served from it, changed ones are checked again,
and what it serves equals a fresh check."""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import os
import pickle
import re
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from conftest import SHIPPED_SHADERS, hang_guard
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wgshlb.diagnostics import SourceFile
from wgshlb.glsl.targets import VULKAN
from wgshlb.language.cache import (
    MAX_ENTRY_BYTES,
    InvalidEntry,
    ParseCache,
    decoder,
    encode,
    entry_bytes,
    entry_header,
)
from wgshlb.language.library import SHIPPED_SHADERS as SHIPPED
from wgshlb.language.library import FileResult, check_file, load_library

ROOT = Path(__file__).resolve().parent.parent


def test_unchanged_files_hit_and_changed_files_miss(tmp_path: Path) -> None:
    shaders = tmp_path / "shaders"
    shutil.copytree(ROOT / "assets/shaders", shaders)
    (shaders / "broken.shlb").write_text("Shader Broken { Property { vec5 v } }\n")
    count = len(list(shaders.glob("*.shlb")))
    cache = ParseCache(tmp_path / "cache")
    first = load_library([shaders], cache)
    assert (cache.hits, cache.misses) == (0, count)
    cached = ParseCache(tmp_path / "cache")
    second = load_library([shaders], cached)
    assert (cached.hits, cached.misses) == (count, 0)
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
    assert (changed.hits, changed.misses) == (count - 1, 1)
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
    count = len(list((ROOT / "assets/shaders").glob("*.shlb")))
    assert lines == [f"parse cache: 0 hit(s), {count} miss(es)",
                     f"parse cache: {count} hit(s), 0 miss(es)"]


# --- the entry format: JSON, no source text, and exactly what a fresh check gives ---

SHADER_WITH = "Shader {name} {{ Property {{ {properties} }} " \
    "Method {{ color MainShader() {{ return vec4(1.0); }} }} }}\n"
ROUND_TRIP = {
    "broken.shlb": "Shader Broken { Property { vec5 v } }\n",
    "errors.shlb": SHADER_WITH.format(name="A", properties="float x {2} (0, 1)")
    + SHADER_WITH.format(name="A", properties="") + SHADER_WITH.format(name="C", properties="")
    + "Shader B { Method { float f() { return 1.0; } } }\n",
    "deep.shlb": SHADER_WITH.format(name="Deep", properties="float a {"
                                    + "+".join(["1"] * 100) + "}"),
    "odd.shlb": "// é \u2028 𝔘\r\nShader Odd\r\n{\tProperty { float é {1} }\r\n}\r\n",
    "dependencies.shlb": SHADER_WITH.format(name="Deps", properties=(
        "int n {4} (1, 16) float lo {0.25} float hi {lo * 2} (lo, 1) bool on {true} "
        "vec3 v {vec(lo, hi, -lo)} mat2 m float w[2] {1, 2.5}")),
}


def round_trip_sources() -> list[SourceFile]:
    files = sorted((ROOT / "assets/shaders").glob("*.shlb")) + sorted(
        (ROOT / "tests/corpus").glob("*.shlb"))
    sources = [SourceFile(str(path), path.read_text()) for path in files]
    return sources + [SourceFile(name, text) for name, text in ROUND_TRIP.items()]


def typed(value: object) -> object:
    """`value` with the exact type of every part, so 1 and 1.0, a tuple and a list, or
    True and 1 differ (== alone would not tell them apart)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (type(value), tuple((f.name, typed(getattr(value, f.name)))
                                   for f in dataclasses.fields(value)))
    if isinstance(value, list | tuple):
        return (type(value), tuple(typed(item) for item in value))
    if isinstance(value, dict):
        return (dict, tuple((key, typed(item)) for key, item in value.items()))
    return (type(value), value)


def assert_same(result: FileResult, source: SourceFile, fresh: FileResult | None = None) -> None:
    fresh = check_file(source) if fresh is None else fresh
    assert result == fresh
    assert typed(result) == typed(fresh)
    assert [d.format() for d in result.diagnostics] == [d.format() for d in fresh.diagnostics]
    assert all(shader.source is source for shader in result.shaders)


@pytest.mark.parametrize("source", round_trip_sources(), ids=lambda source: source.path)
def test_cached_result_equals_a_fresh_check(source: SourceFile, tmp_path: Path) -> None:
    stored = ParseCache(tmp_path)
    assert_same(stored.check_file(source), source)
    cached = ParseCache(tmp_path)
    assert_same(cached.check_file(source), source)
    assert (stored.misses, cached.hits) == (1, 1)


def test_entry_is_json_without_the_source_text(tmp_path: Path) -> None:
    text = "// a-distinctive-note\n" + SHADER_WITH.format(name="Marked", properties="float x")
    source = SourceFile("marked.shlb", text)
    assert check_file(source).shaders
    cache = ParseCache(tmp_path)
    cache.check_file(source)
    key = cache.key(source)
    (entry,) = tmp_path.rglob("*.json")
    assert entry == cache.entry_path(key) == tmp_path / key[:2] / f"{key}.json"
    head, payload = entry.read_bytes().split(b"\n", 1)
    assert json.loads(head) == {"format": "wgshlb-parse-cache", "version": 1, "key": key,
                                "sha256": hashlib.sha256(payload).hexdigest()}
    assert "FileResult" in json.loads(payload)
    assert b"a-distinctive-note" not in payload and b"return vec4" not in payload


# --- whatever lies at an entry's path is a miss, then replaced; nothing escapes ---

FUZZED = SourceFile("tests/corpus/expressions.shlb",
                    (ROOT / "tests/corpus/expressions.shlb").read_text())
OTHER = SourceFile("assets/shaders/toon.shlb", (ROOT / "assets/shaders/toon.shlb").read_text())
FUZZ_KEY = ParseCache(Path()).key(FUZZED)  # the key does not depend on the folder
FUZZ_FRESH = check_file(FUZZED)
GOOD = entry_bytes(FUZZ_KEY, FUZZ_FRESH, FUZZED)
OTHER_ENTRY = entry_bytes(ParseCache(Path()).key(OTHER), check_file(OTHER), OTHER)
GOOD_TREE = json.loads(GOOD.split(b"\n", 1)[1])
CLASS_TAGS = {"FileResult", "Shader", "Property", "Function", "Parameter", "Range", "Bound",
              "Number", "Reference", "Call", "Negate", "Binary", "PropertyType", "ValueType",
              "Diagnostic"}
TAGS = CLASS_TAGS | {"SourceFile"}
# Values that no position of an entry accepts: not a scalar, an array of anything stored
# (classes, str, numbers, pairs), a dict of str to arrays of str, or a tagged object.
POISONS = [{"Nope": 5}, {"Number": 5}, {"Number": [1]}, {"Number": {"value": 1}}, [[[]]],
           [{"a": 1, "b": 2}], [1, "x", None, [[]]], {"a": 1, "b": [2]}, {"SourceFile": 1},
           {"SourceFile": {"path": "x", "text": "y"}}, {"os.system": "true"},
           {"builtins.exec": {"args": ["print(1)"]}}]
BAD_TAGS = ["os.system", "builtins.exec", "__reduce__", "Path", "list", "set", "", "number",
            "NUMBER", "Number ", "_CLASSES"]


def frame(payload: bytes, key: str = FUZZ_KEY) -> bytes:
    return entry_header(key, payload) + payload


def to_bytes(tree: object) -> bytes:
    return json.dumps(tree, separators=(",", ":")).encode()


def positions(tree: object, path: tuple = ()) -> Iterator[tuple[str, tuple]]:
    """(role, path) of the parts of an encoded entry: "value" (any encoded value), "tagged"
    (a {"Class": [fields]} object) and "fields" (the array of a class's fields)."""
    yield "value", path
    if isinstance(tree, list):
        for index, item in enumerate(tree):
            yield from positions(item, (*path, index))
    elif isinstance(tree, dict) and len(tree) == 1 and next(iter(tree)) in TAGS:
        yield "tagged", path
        ((tag, fields),) = tree.items()
        if tag in CLASS_TAGS:
            yield "fields", (*path, tag)
            for index, item in enumerate(fields):
                yield from positions(item, (*path, tag, index))
    elif isinstance(tree, dict):  # a dict: its values are values, its keys stay
        for key, item in tree.items():
            yield from positions(item, (*path, key))


GOOD_POSITIONS = list(positions(GOOD_TREE))


def at_path(tree: object, path: tuple) -> object:
    for step in path:
        tree = tree[step]  # type: ignore[index]
    return tree


def replaced(tree: object, path: tuple, value: object) -> object:
    if not path:
        return value
    parent = at_path(tree, path[:-1])
    parent[path[-1]] = value  # type: ignore[index]
    return tree


@st.composite
def schema_breaks(draw: st.DrawFn) -> bytes:
    """A well-framed entry (right header and checksum) whose payload breaks the schema: a
    tag renamed, a field removed or added, a value of the wrong type, or a deep nest."""
    tree = copy.deepcopy(GOOD_TREE)
    role, path = draw(st.sampled_from(GOOD_POSITIONS))
    node = at_path(tree, path)
    kind = draw(st.sampled_from(["poison", "retype", "rename", "drop", "add", "nest"]))
    if kind == "rename" and role == "tagged":
        ((tag, payload),) = node.items()
        new = draw(st.sampled_from(BAD_TAGS) | st.text(max_size=8).filter(
            lambda t: t not in TAGS))
        tree = replaced(tree, path, {new: payload})
    elif kind == "drop" and role == "fields":
        del node[draw(st.integers(0, len(node) - 1))]
    elif kind == "add" and role == "fields":
        node.insert(draw(st.integers(0, len(node))), draw(st.sampled_from([None, 0, "x", []])))
    elif kind == "add" and role == "tagged":
        node[draw(st.text(max_size=8).filter(lambda t: t not in node))] = None
    elif kind == "retype" and role == "value" and isinstance(node, bool | int | float | str):
        swap: dict[type, Callable[[object], object]] = {bool: int, int: str, float: repr,
                                                        str: len}  # type: ignore[dict-item]
        tree = replaced(tree, path, swap[type(node)](node))
    elif kind == "nest":  # too deep for json.dumps: spliced in as text
        depth = draw(st.sampled_from([2, 50, 300, 5000]))
        nest = (b'{"Call":["f",[' * depth
                + to_bytes(draw(st.sampled_from(POISONS))) + b'],0]}' * depth)
        marker = b'"nest here"'
        return frame(to_bytes(replaced(tree, path, "nest here")).replace(marker, nest, 1))
    else:
        tree = replaced(tree, path, draw(st.sampled_from(POISONS)))
    return frame(to_bytes(tree))


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=10),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
        st.sampled_from(sorted(TAGS)) | st.text(max_size=6), inner, max_size=3),
    max_leaves=12)


@st.composite
def byte_damage(draw: st.DrawFn) -> bytes:
    """The good entry with bytes flipped, cut off, inserted or removed."""
    data = bytearray(GOOD)
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["flip", "truncate", "insert", "delete"]))
        where = draw(st.integers(0, max(len(data) - 1, 0)))
        if kind == "flip" and data:
            data[where] ^= draw(st.integers(1, 255))
        elif kind == "truncate":
            del data[where:]
        elif kind == "insert":
            data[where:where] = draw(st.binary(min_size=1, max_size=8))
        elif data:
            del data[where:where + draw(st.integers(1, 64))]
    return bytes(data)


CORRUPTIONS = st.one_of(
    byte_damage(),
    schema_breaks(),
    json_values.map(to_bytes),  # some JSON, not an entry
    json_values.map(lambda value: frame(to_bytes(value))),  # well framed, not a result
    st.sampled_from([
        b"", b"\n", GOOD.split(b"\n")[0], GOOD.split(b"\n")[0] + b"\n",
        OTHER_ENTRY,  # another file's entry, copied under this key
        frame(OTHER_ENTRY.split(b"\n", 1)[1]).replace(FUZZ_KEY.encode(), b"0" * 64),
        GOOD.replace(b'"version":1', b'"version":2'),
        frame(b"[" * 100_000), frame(b'{"FileResult":' * 100_000),
        pickle.dumps(check_file(FUZZED)), GOOD + b"\n", b"\xff\xfe" + GOOD,
    ]),
)


@pytest.fixture(scope="module")
def fuzz_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzzed-cache")


@settings(max_examples=1500, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(damaged=CORRUPTIONS)
def test_corrupted_entries_are_misses_then_replaced(damaged: bytes, fuzz_folder: Path) -> None:
    entry = ParseCache(fuzz_folder).entry_path(FUZZ_KEY)
    entry.parent.mkdir(parents=True, exist_ok=True)
    entry.write_bytes(damaged)
    cache = ParseCache(fuzz_folder)
    with hang_guard():
        result = cache.check_file(FUZZED)
    assert_same(result, FUZZED, FUZZ_FRESH)
    assert (cache.hits, cache.misses) == ((1, 0) if damaged == GOOD else (0, 1))
    assert entry.read_bytes() == GOOD  # replaced, by the very bytes a fresh store writes
    again = ParseCache(fuzz_folder)
    assert_same(again.check_file(FUZZED), FUZZED, FUZZ_FRESH)
    assert (again.hits, again.misses) == (1, 0)


def test_decoding_builds_only_whitelisted_classes() -> None:
    with pytest.raises(InvalidEntry):
        decoder(FileResult)({"SourceFile": {"path": "x", "text": "y"}}, FUZZED)
    with pytest.raises(TypeError):  # a class outside the whitelist is never stored either
        encode(FUZZED.__class__("other.shlb", ""), FUZZED)
    assert decoder(FileResult)(GOOD_TREE, FUZZED) == check_file(FUZZED)


# --- a planted pickle never runs; odd files at an entry's path never block or crash ---


class Planted:
    """Unpickling this runs code: it creates the file `marker`."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[str]]:
        return exec, (f"open({str(self.marker)!r}, 'w').close()",)


def test_a_planted_pickle_does_not_run(tmp_path: Path) -> None:
    control = tmp_path / "control"
    pickle.loads(pickle.dumps(Planted(control)))  # the payload is real: unpickled, it runs
    assert control.exists()
    folder, marker = tmp_path / "cache", tmp_path / "marker"
    cache = ParseCache(folder)
    entries = []
    for path in sorted(SHIPPED.glob("*.shlb")):  # as `wgshlb check` reads (no paths given)
        key = cache.key(SourceFile(str(path), path.read_text()),
                        VULKAN.language_rules)
        entry = cache.entry_path(key)
        entry.parent.mkdir(parents=True, exist_ok=True)
        for planted in (entry, entry.with_suffix(".pickle")):  # this format's name, and the old
            planted.write_bytes(pickle.dumps(Planted(marker)))
        entries.append(entry)
    env = {"WGSHLB_CACHE_DIR": str(folder), "PATH": "/usr/bin:/bin"}
    result = subprocess.run([sys.executable, "-m", "wgshlb.cli", "check"], cwd=ROOT,
                            capture_output=True, text=True, timeout=120, env=env)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[-1] == f"parse cache: 0 hit(s), {SHIPPED_SHADERS} miss(es)"
    assert not marker.exists()
    for entry in entries:  # the planted files were the ones looked at: replaced, or removed
        assert entry.read_bytes().startswith(b'{"format":"wgshlb-parse-cache"')
        assert not entry.with_suffix(".pickle").exists()


def plant_fifo(entry: Path) -> None:
    os.mkfifo(entry)


def plant_empty_directory(entry: Path) -> None:
    entry.mkdir()


def plant_full_directory(entry: Path) -> None:
    entry.mkdir()
    (entry / "inside").write_text("kept")


def plant_link_to_dev_zero(entry: Path) -> None:
    entry.symlink_to("/dev/zero")


def plant_dangling_link(entry: Path) -> None:
    entry.symlink_to(entry.parent / "nowhere")


def plant_huge_sparse_file(entry: Path) -> None:
    with entry.open("wb") as file:
        file.truncate(MAX_ENTRY_BYTES + 1)


def plant_unreadable_file(entry: Path) -> None:
    entry.write_bytes(GOOD)
    entry.chmod(0)


def plant_file_for_subfolder(entry: Path) -> None:
    entry.parent.rmdir()
    entry.parent.write_text("a file where the subfolder goes")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="POSIX only")
@pytest.mark.parametrize("plant", [
    plant_fifo, plant_empty_directory, plant_full_directory, plant_link_to_dev_zero,
    plant_dangling_link, plant_huge_sparse_file, plant_unreadable_file,
    plant_file_for_subfolder,
], ids=lambda plant: plant.__name__.removeprefix("plant_"))
def test_odd_files_at_an_entry_are_misses(plant: Callable[[Path], None],
                                          tmp_path: Path) -> None:
    cache = ParseCache(tmp_path)
    entry = cache.entry_path(cache.key(FUZZED))
    entry.parent.mkdir(parents=True)
    plant(entry)
    if plant in (plant_full_directory, plant_file_for_subfolder):
        expected = [(0, 1), (0, 1)]  # nothing can be stored there: a miss each time
    elif plant is plant_unreadable_file and os.geteuid() == 0:
        expected = [(1, 0), (1, 0)]  # root reads it anyway, and it is a good entry
    else:
        expected = [(0, 1), (1, 0)]  # a miss, then the entry was replaced
    for counts in expected:
        cache = ParseCache(tmp_path)
        with hang_guard():
            assert_same(cache.check_file(FUZZED), FUZZED)
        assert (cache.hits, cache.misses) == counts
    if plant is plant_full_directory:
        assert (entry / "inside").read_text() == "kept"


# --- eviction: the folder stays under max_bytes, least recently used first ---


def entry_sizes(folder: Path) -> dict[Path, int]:
    """The entries of the folder: <2 hex digits>/<64 hex digits>.json."""
    return {path: path.stat().st_size for path in folder.glob("*/*.json")
            if re.fullmatch(r"[0-9a-f]{2}/[0-9a-f]{64}\.json", f"{path.parent.name}/{path.name}")}


def test_eviction_keeps_the_folder_under_its_bound(tmp_path: Path) -> None:
    foreign = {tmp_path / "notes.txt": "x" * 100_000, tmp_path / "ab" / "readme.txt": "x",
               tmp_path / "ab" / ("a" * 63 + ".json"): "x", tmp_path / ("b" * 64 + ".json"): "x",
               tmp_path / "zz" / ("c" * 64 + ".json"): "x",
               tmp_path / "ab" / ".tmp-new.json": "a writer's, in progress"}
    for path, text in foreign.items():
        path.parent.mkdir(exist_ok=True)
        path.write_text(text)
    stale = tmp_path / "ab" / ".tmp-stale.json"  # a killed writer's
    stale.write_text("x")
    os.utime(stale, (1, 1))
    sources = [SourceFile(f"s{i:03d}.shlb", SHADER_WITH.format(
        name=f"S{i:03d}", properties="float x {0.5} (0, 1)")) for i in range(60)]
    probe = ParseCache(tmp_path / "probe")
    probe.check_file(sources[0])
    size = sum(entry_sizes(tmp_path / "probe").values())
    bound = 12 * size
    cache = ParseCache(tmp_path, max_bytes=bound)
    for source in sources[:40]:
        cache.check_file(source)
        assert sum(entry_sizes(tmp_path).values()) <= bound
    assert not stale.exists()
    kept = sorted(entry_sizes(tmp_path), key=lambda path: path.stat().st_mtime_ns)
    assert 8 <= len(kept) <= 12 and cache.misses == 40
    for age, path in enumerate(reversed(kept)):  # oldest first, a second apart
        os.utime(path, (1_000_000 - age, 1_000_000 - age))
    oldest, second = kept[0], kept[1]
    source_of = {cache.entry_path(cache.key(source)): source for source in sources}
    hitting = ParseCache(tmp_path, max_bytes=bound)
    hitting.check_file(source_of[oldest])  # used again: now the most recent
    assert hitting.hits == 1
    later = ParseCache(tmp_path, max_bytes=bound)
    for source in sources[40:45]:
        later.check_file(source)
    assert later.misses == 5
    assert oldest.exists() and not second.exists()
    assert sum(entry_sizes(tmp_path).values()) <= bound
    for path, text in foreign.items():
        assert path.read_text() == text
