"""Fuzzing the .shlb front end: whatever a file holds, wgshlb reports errors, never crashes.

- mutated corpus and shipped files through `parse_source`: no exception, no hang, and
  every diagnostic is at a line and column inside the text, formatted
  `path:line:col: error: message`;
- random bytes (invalid UTF-8, NUL bytes) through `load_library`: the same;
- a few mutated files through `wgshlb check` in a subprocess: exit 0 or 1, no traceback,
  every line naming the file in the `path:line:col: error: ` form;
- the crashes fuzzing found, each kept as a test of its minimal input;
- optionally atheris: `python tests/test_fuzz.py [libFuzzer flags] [corpus dirs]`, and a
  short smoke run of it here when atheris is installed.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path

import pytest
from conftest import hang_guard
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wgshlb.diagnostics import Diagnostic, DiagnosticError, SourceFile
from wgshlb.glsl.assemble import assemble_fragment
from wgshlb.glsl.targets import TARGETS, Target
from wgshlb.language.cache import ParseCache
from wgshlb.language.library import Library, load_library, parse_source
from wgshlb.language.model import Shader

ROOT = Path(__file__).resolve().parent.parent
SEED_FILES = sorted((ROOT / "tests/corpus").glob("*.shlb")) + sorted(
    (ROOT / "assets/shaders").glob("*.shlb"))
SEEDS = [path.read_text() for path in SEED_FILES]
MAIN = "Method { color MainShader() { return vec4(1.0); } }"
HANG_SECONDS = 10.0

# Pieces of the language, and of what people get wrong in it.
TOKENS = [
    "{", "}", "(", ")", ",", "[", "]", ";", ".", "Property", "Method", "Shader", "float",
    "int", "uint", "bool", "vec2", "vec3", "ivec3", "uvec4", "color", "mat2", "mat3", "mat4",
    "vec5", "rgb(", "rgba(", "vec(", "vec3(", "mat2(", "1e9", "1e999", "-", "+", "*", "/",
    "%", "0", "1", "-1", "8u", ".5", "5.", "1e-3", "1.5f", "0x10", "true", "false", "//",
    "/*", "*/", "\n", " ", "\t", "\r\n", "\x00", "\ufeff", "é", "\u2028", "𝔘", "MainShader",
    "material", "gl_Position", "__x", "wgshlb_x", "camera", "return", "x", "[4]", "[0]",
    "[-1]", "[4096]", "()", "(x)", "(0, 1)", "(1, 0)", "{}", "{1, 2}",
    "color MainShader() { return vec4(1.0); }",
    "Shader T { Method { color MainShader() { return vec4(1.0); } } }",
    "float f {1} (0, f)", "float g {g}", "int i {1 / 0}", "float h {1 % 2.0}",
    "sampler2D", "sampler2D t", '"a.png"', '""', '"', '"\n"', 'sampler2D t {"x.png"}',
    "sampler2D t {rgba(1, 1, 1, 1)}", "sampler2D t[2]",
]
# GLSL edits inside a method body: the file still parses, so naga gets to report errors.
BODY_TOKENS = [
    "x", ";", "vec3(", ")", "(", ",", "1.0", "1u", "+", "return", "return 1;",
    "material.nothing", "material.", "gl_FragColor = vec4(1.0);", "discard;",
    "int i = 1.5;", "float", "out", "lights.props[99].color", "undefined_fn(1);", "#define X",
    "\n", "return vec4(1.0);", "gPosition.xyzw;", "vec4 v = vec3(1.0);", "bool b = 1;",
    "lightVector(0, gPosition, gPosition, gPosition.x);", "camera.viewMatrix *", "é",
    "float color = 1.0;", "MainShader();", "texture(material.albedoMap, gTexCoord)",
    "material.albedoMap", "textureLod(material.albedoMap, gTexCoord, 99.0);",
    "textureSize(material.albedoMap, -1)", "texelFetch(material.albedoMap, ivec2(-5), 0)",
    "texture(", "gTexCoord",
]
COMMENT = re.compile(r"//[^\n]*|/\*.*?\*/", re.S)


def body_positions(text: str) -> list[int]:
    """Offsets inside the method bodies of `text` where GLSL may go: not inside a comment."""
    in_comment = {i for m in COMMENT.finditer(text) for i in range(m.start() + 1, m.end())}
    return [i for shader in parse_source(SourceFile("seed", text))[0]
            for f in shader.functions for i in range(f.body_offset + 1, f.end)
            if i not in in_comment]


BODY_POSITIONS = [body_positions(seed) for seed in SEEDS]


def check_diagnostics(path: str, text: str, diagnostics: Sequence[Diagnostic]) -> None:
    """Every diagnostic names `path` at a line and column inside `text`."""
    lines = text.split("\n")
    for d in diagnostics:
        where = f"{d.format()!r} in {text[:2000]!r}"
        assert d.path == path and d.severity == "error", where
        assert d.message and "\n" not in d.message, where
        assert 1 <= d.line <= len(lines), where
        assert 1 <= d.col <= len(lines[d.line - 1]) + 1, where
        assert d.format().startswith(f"{path}:{d.line}:{d.col}: error: "), where
        if d.source_line is not None:
            assert d.source_line == lines[d.line - 1].rstrip("\r"), where


def parse_checked(path: str, text: str) -> list[Diagnostic]:
    """parse_source under the hang guard, its diagnostics checked."""
    with hang_guard():
        _, diagnostics = parse_source(SourceFile(path, text))
    check_diagnostics(path, text, diagnostics)
    return diagnostics


# --- mutations ---


@st.composite
def mutate_once(draw: st.DrawFn, text: str) -> str:
    """One random edit of `text`: characters, slices, tokens, lines."""
    size = len(text)
    at = draw(st.integers(0, size))
    end = draw(st.integers(at, min(size, at + 40)))
    lines = text.split("\n")
    line = draw(st.integers(0, len(lines) - 1))
    match draw(st.sampled_from(["delete", "insert", "insert", "text", "replace", "line copy",
                                "line delete", "line swap", "truncate", "slice copy"])):
        case "delete":
            return text[:at] + text[end:]
        case "insert":
            return text[:at] + draw(st.sampled_from(TOKENS)) + text[at:]
        case "text":
            return text[:at] + draw(st.text(max_size=6)) + text[at:]
        case "replace":
            piece = draw(st.one_of(st.sampled_from(TOKENS), st.text(max_size=3)))
            return text[:at] + piece + text[end:]
        case "line copy":
            return "\n".join(lines[: line + 1] + lines[line:])
        case "line delete":
            return "\n".join(lines[:line] + lines[line + 1 :])
        case "line swap":
            other = draw(st.integers(0, len(lines) - 1))
            lines[line], lines[other] = lines[other], lines[line]
            return "\n".join(lines)
        case "truncate":
            return text[:at]
    to = draw(st.integers(0, size))
    return text[:to] + text[at:end] * draw(st.integers(1, 3)) + text[to:]


@st.composite
def mutated(draw: st.DrawFn, body_edits: tuple[int, int] = (0, 3),
            edits: tuple[int, int] = (0, 6)) -> str:
    """A seed file with GLSL edits inside its method bodies, then random edits anywhere."""
    index = draw(st.integers(0, len(SEEDS) - 1))
    text = SEEDS[index]
    positions = [draw(st.sampled_from(BODY_POSITIONS[index]))
                 for _ in range(draw(st.integers(*body_edits)))]
    for position in sorted(positions, reverse=True):  # from the end: offsets stay valid
        text = text[:position] + " " + draw(st.sampled_from(BODY_TOKENS)) + " " + text[position:]
    for _ in range(draw(st.integers(*edits))):
        text = draw(mutate_once(text))
    return text


@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated(edits=(1, 6)))
def test_mutated_files_give_diagnostics_not_exceptions(text: str) -> None:
    parse_checked("mutated.shlb", text)


@settings(max_examples=300, deadline=None)
@given(mutated(body_edits=(1, 4), edits=(0, 0)))
def test_method_body_edits_still_parse(text: str) -> None:
    """GLSL edits keep the file's syntax: the errors, if any, are semantic."""
    for d in parse_checked("edited.shlb", text):
        assert "expected" not in d.message and "unexpected" not in d.message, d.format()


@pytest.mark.parametrize("index", range(len(SEEDS)), ids=[p.name for p in SEED_FILES])
def test_every_seed_parses_cleanly(index: int) -> None:
    assert parse_checked(SEED_FILES[index].name, SEEDS[index]) == []


# --- random bytes through load_library ---


@st.composite
def file_bytes(draw: st.DrawFn) -> bytes:
    """Random bytes, or a seed file with random bytes (often not UTF-8) spliced in."""
    if draw(st.booleans()):
        return draw(st.binary(max_size=2000))
    data = draw(st.sampled_from(SEEDS)).encode("utf-8")
    match draw(st.sampled_from(["splice", "splice", "bom", "utf-16", "nul"])):
        case "bom":
            return b"\xef\xbb\xbf" + data
        case "utf-16":
            return data.decode("utf-8").encode("utf-16")
        case "nul":
            return data.replace(b" ", b"\x00", draw(st.integers(1, 5)))
    for _ in range(draw(st.integers(1, 4))):
        at = draw(st.integers(0, len(data)))
        data = data[:at] + draw(st.binary(min_size=1, max_size=6)) + data[at:]
    return data


@settings(max_examples=800, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(file_bytes())
def test_random_bytes_give_diagnostics_not_exceptions(data: bytes) -> None:
    text = data.decode("utf-8", "replace")
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "bytes.shlb"
        path.write_bytes(data)
        with hang_guard():
            library = load_library([path])
    assert library.files == [str(path)]
    check_diagnostics(str(path), text, library.diagnostics)
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        (only,) = library.diagnostics
        assert "not UTF-8" in only.message and not library.shaders


# --- the real command line ---

# An error, or a note (a shader named as a shipped one overrides it: `check` says so).
STDERR_LINE = "^{path}:(\\d+):(\\d+): (error|note): "


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated(body_edits=(1, 3), edits=(0, 1)))
def test_cli_check_on_mutated_files(text: str) -> None:
    parse_checked("cli.shlb", text)  # known parser crashes are rejected before the CLI
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "cli.shlb"
        path.write_text(text)
        env = {**os.environ, "WGSHLB_CACHE_DIR": str(Path(folder) / "cache")}
        result = subprocess.run([sys.executable, "-m", "wgshlb.cli", "check", str(path)],
                                cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    report = f"exit {result.returncode}\n{result.stderr}\n--- file:\n{text}"
    assert result.returncode in (0, 1), report
    assert "Traceback" not in result.stderr, report
    assert "internal error" not in result.stderr, report
    pattern = re.compile(STDERR_LINE.format(path=re.escape(str(path))))
    line_count = text.count("\n") + 1
    for line in result.stderr.splitlines():
        if line.startswith(str(path)):
            match = pattern.match(line)
            assert match, report
            assert 1 <= int(match.group(1)) <= line_count and int(match.group(2)) >= 1, report
    assert (result.returncode == 0) == (": 0 error(s)" in result.stdout), report


# --- the crashes fuzzing found, at their minimal inputs ---


def shader_with(properties: str) -> str:
    return f"Shader S {{ Property {{ {properties} }} {MAIN} }}"


@pytest.mark.parametrize("expression", [
    "+".join(["1"] * 1000), "-" * 1000 + "1", "vec(" * 500 + "1" + ")" * 500,
], ids=["sum", "negation", "calls"])
def test_deep_expression_is_reported_not_a_recursion_error(expression: str) -> None:
    text = shader_with(f"float a {{{expression}}}")
    shaders, diagnostics = parse_source(SourceFile("deep.shlb", text))
    check_diagnostics("deep.shlb", text, diagnostics)
    (diagnostic,) = diagnostics
    assert not shaders and "nested too deeply" in diagnostic.message


def test_long_chain_of_defaults() -> None:
    chain = " ".join(f"float p{i} {{p{i + 1}}}" for i in range(300)) + " float p300 {1}"
    (shader,), diagnostics = parse_source(SourceFile("chain.shlb", shader_with(chain)))
    assert not diagnostics and shader.property("p0").default == (1.0,)


def test_long_chain_of_bounds() -> None:
    chain = " ".join(f"float p{i} {{1}} (p{i + 1}, 2)" for i in range(1200))
    text = shader_with(chain + " float p1200 {1}")
    shaders, diagnostics = parse_source(SourceFile("bounds.shlb", text))
    assert not diagnostics and len(shaders) == 1


def test_long_cycle_is_reported_once() -> None:
    chain = " ".join(f"float p{i} {{p{(i + 1) % 500}}}" for i in range(500))
    _, diagnostics = parse_source(SourceFile("cycle.shlb", shader_with(chain)))
    (diagnostic,) = diagnostics
    assert diagnostic.message.startswith("properties depend on each other: p0 -> p1 -> ")


@pytest.mark.parametrize("length", ["1000000000000000", "99999999999", "4097"])
def test_huge_array_length_is_an_error(length: str) -> None:
    text = shader_with(f"float a[{length}]")
    shaders, diagnostics = parse_source(SourceFile("huge.shlb", text))
    check_diagnostics("huge.shlb", text, diagnostics)
    (diagnostic,) = diagnostics
    assert not shaders and "at most 4096 elements" in diagnostic.message


@pytest.mark.parametrize("target", TARGETS.values(), ids=lambda target: target.name)
def test_block_over_the_target_limit_is_an_error(target: Target) -> None:
    # 64 KiB is vulkan's (WebGPU's) limit; gl's is 16 KiB. The language has none of its
    # own, so the block size is the target's check, run by the assembly too.
    fits = shader_with(f"vec4 a[{target.max_block_size // 16}]")
    (shader,), diagnostics = parse_source(SourceFile("fits.shlb", fits), target.language_rules)
    assert not diagnostics and target.check(shader) == []
    assemble_fragment(shader, target)
    text = shader_with(f"vec4 a[{target.max_block_size // 16}] vec4 b[100]")
    (shader,), diagnostics = parse_source(SourceFile("big.shlb", text), target.language_rules)
    assert not diagnostics
    (diagnostic,) = target.check(shader)
    check_diagnostics("big.shlb", text, [diagnostic])
    assert (diagnostic.line, diagnostic.col) == (1, 8)  # the shader's name
    assert f"needs {target.max_block_size + 1600} bytes" in diagnostic.message
    with pytest.raises(DiagnosticError) as refused:
        assemble_fragment(shader, target)
    assert refused.value.diagnostics == [diagnostic]


def test_parse_cache_stores_the_deepest_valid_expression(tmp_path: Path) -> None:
    text = shader_with("float a {" + "+".join(["1"] * 100) + "}")
    assert parse_source(SourceFile("deep.shlb", text))[1] == []
    for _ in range(2):  # stored, then read back
        cache = ParseCache(tmp_path)
        result = cache.check_file(SourceFile("deep.shlb", text))
        assert not result.diagnostics and result.shaders[0].property("a").default == (100.0,)
    assert (cache.hits, cache.misses) == (1, 0)


def test_non_finite_defaults_and_bounds_are_errors() -> None:
    for properties in ("float a {1e999 - 1e999}", "vec3 b {1e999}", "float c (0, 1e999)"):
        shaders, diagnostics = parse_source(SourceFile("inf.shlb", shader_with(properties)))
        assert not shaders and "finite" in diagnostics[0].message, properties


# --- atheris (optional) ---


def atheris_one_input(
    data: bytes,
    parse: Callable[[SourceFile], tuple[list[Shader], list[Diagnostic]]] = parse_source,
    load: Callable[[list[Path]], Library] = load_library,
    source_file: type[SourceFile] = SourceFile,
) -> None:
    """One atheris input: a text for parse_source, or (odd first byte) a file's bytes."""
    if not data:
        return
    text = data[1:].decode("utf-8", "replace")
    if data[0] % 2 == 0:
        _, diagnostics = parse(source_file("atheris.shlb", text))
        check_diagnostics("atheris.shlb", text, diagnostics)
        return
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "atheris.shlb"
        path.write_bytes(data[1:])
        check_diagnostics(str(path), text, load([path]).diagnostics)


def atheris_main(argv: list[str]) -> None:
    """Fuzz with atheris, the front end and lark imported again under its instrumentation."""
    import atheris

    for name in [n for n in sys.modules if n.split(".")[0] in ("wgshlb", "lark")]:
        del sys.modules[name]
    with atheris.instrument_imports(include=["wgshlb", "lark"]):
        from wgshlb.diagnostics import SourceFile as InstrumentedSource
        from wgshlb.language import library
    target = partial(atheris_one_input, parse=library.parse_source, load=library.load_library,
                     source_file=InstrumentedSource)
    atheris.Setup(argv, target)
    atheris.Fuzz()


def test_atheris_smoke(tmp_path: Path) -> None:
    """A short coverage-guided run, seeded with the corpus, when atheris is installed."""
    try:
        import atheris  # noqa: F401
    except ImportError as error:
        reason = f"atheris is not installed ({error}); pip install atheris to fuzz with it"
        print(reason)
        pytest.skip(reason)
    seeds = tmp_path / "seeds"
    seeds.mkdir()
    for i, seed in enumerate(SEEDS):
        (seeds / f"seed{i}").write_bytes(b"\0" + seed.encode("utf-8"))
    result = subprocess.run(
        [sys.executable, __file__, "-runs=2000", "-max_total_time=6", f"-timeout={HANG_SECONDS:g}",
         "-rss_limit_mb=4096", f"-artifact_prefix={tmp_path}/", str(seeds)],
        cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-4000:]


if __name__ == "__main__":
    atheris_main(sys.argv)
