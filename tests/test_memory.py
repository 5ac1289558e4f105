"""Peak memory of parsing big .shlb files stays a few times the file's size.

Each file is parsed in a fresh Python process that prints its peak resident size
(ru_maxrss); the same script on a tiny file of the same shape is the baseline, so the
difference is what the big file cost. Before the fix a 5 MB comment cost 750 MB.
"""

from __future__ import annotations

import json
import random
import re
import subprocess
import sys
from pathlib import Path

import pytest

from wgshlb.diagnostics import SourceFile
from wgshlb.language.parser import _COMMENT, parse

pytest.importorskip("resource")  # the child processes report their peaks through it

ROOT = Path(__file__).resolve().parent.parent
BIG = 5_000_000
TINY = 1_000
LIMIT = 8  # times the file's size
SHADER = ("Shader Big {\n    Property { float Shine {20} }\n    Method {\n"
          "        color MainShader() { return vec4(material.Shine); }\n    }\n}\n")
LINE = "lorem ipsum dolor sit amet * consectetur / adipiscing elit, sed do eiusmod ** tempor\n"

# Parses argv[2] with argv[1] ("library" or "layout"), then prints one JSON line.
SCRIPT = """
import contextlib, io, json, resource, sys
from pathlib import Path
how, path = sys.argv[1], sys.argv[2]
result = {}
if how == "library":
    from wgshlb.language.library import load_library
    library = load_library([Path(path)])
    result["shaders"] = {name: shader.source.position(shader.offset)
                         for name, shader in library.shaders.items()}
    result["diagnostics"] = [d.message for d in library.diagnostics]
else:
    from wgshlb.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        result["rc"] = main(["layout", path])
    result["stdout"], result["stderr"] = out.getvalue()[:2000], err.getvalue()[:2000]
result["maxrss"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
# ru_maxrss also counts the parent's pages this process had before its exec (Linux keeps
# the larger); VmHWM is this program's own peak, where there is a /proc.
try:
    status = Path("/proc/self/status").read_text()
    result["peak_kib"] = int(status.split("VmHWM:")[1].split()[0])
except (OSError, IndexError):
    result["peak_kib"] = None
print(json.dumps(result))
"""


def filler(size: int) -> str:
    return (LINE * (size // len(LINE) + 1))[:size]


def comment(size: int) -> str:
    return "/*" + filler(size) + "*/\n" + SHADER


def newlines(size: int) -> str:
    return "/*" + "\n" * size + "*/\n" + SHADER


def unterminated(size: int) -> str:
    return SHADER + "/*" + filler(size)


def method_body(size: int) -> str:
    statement = "    x = x * 2.0 + sin(x); { x += 1.0; }\n"
    body = statement * (size // len(statement))
    return ("Shader Big {\n    Method {\n        color MainShader() {\n        float x = 1.0;\n"
            + body + "        return vec4(x);\n        }\n    }\n}\n")


def run(how: str, path: Path) -> dict:
    done = subprocess.run([sys.executable, "-c", SCRIPT, how, str(path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


def measure(tmp_path: Path, make, how: str, size: int = BIG) -> tuple[dict, float]:
    """The big file's result and its extra peak memory over the tiny file's, in file sizes."""
    big, tiny = tmp_path / "big.shlb", tmp_path / "tiny.shlb"
    big.write_text(make(size))
    tiny.write_text(make(TINY))
    baseline, result = run(how, tiny), run(how, big)
    if result["peak_kib"] is not None:
        key, unit = "peak_kib", 1024
    else:  # ru_maxrss is in KiB on Linux, bytes on macOS
        key, unit = "maxrss", 1 if sys.platform == "darwin" else 1024
    peak, base = result[key] * unit, baseline[key] * unit
    ratio = (peak - base) / big.stat().st_size
    print(f"\n{make.__name__} via {how}: {big.stat().st_size / 1e6:.1f} MB file, peak "
          f"{peak / 1e6:.1f} MB vs {base / 1e6:.1f} MB for a tiny one: {ratio:.2f}x the file "
          f"(ru_maxrss {result['maxrss'] / 1e3:.1f} vs {baseline['maxrss'] / 1e3:.1f} MB)")
    return result, ratio


def test_a_long_comment(tmp_path: Path) -> None:
    result, ratio = measure(tmp_path, comment, "library")
    assert result["diagnostics"] == []
    assert result["shaders"] == {"Big": [BIG // len(LINE) + 2, 1]}  # the line after it
    assert ratio < LIMIT


def test_a_comment_of_newlines(tmp_path: Path) -> None:
    result, ratio = measure(tmp_path, newlines, "library")
    assert result["diagnostics"] == []
    assert result["shaders"] == {"Big": [BIG + 2, 1]}
    assert ratio < LIMIT


def test_an_unterminated_comment(tmp_path: Path) -> None:
    result, ratio = measure(tmp_path, unterminated, "library")
    assert result["shaders"] == {}
    assert result["diagnostics"] == ["unterminated comment: '/*' has no matching '*/'"]
    assert ratio < LIMIT


def test_the_layout_command_on_a_long_comment(tmp_path: Path) -> None:
    result, ratio = measure(tmp_path, comment, "layout")
    assert result["rc"] == 0, result["stderr"]
    assert "Shader Big (std140): material block of 16 bytes" in result["stdout"]
    assert ratio < LIMIT


def test_a_long_method_body(tmp_path: Path) -> None:
    # 1 MB: lark lexes every word of GLSL, some 10 s for 5 MB; the ratio is the same.
    result, ratio = measure(tmp_path, method_body, "library", 1_000_000)
    assert result["diagnostics"] == []
    assert list(result["shaders"]) == ["Big"]
    assert ratio < LIMIT


# The patterns before the fix, as the reference for what a comment is.
OLD_COMMENT = re.compile(r"//[^\n]*|/\*(?:.|\n)*?\*/")


def test_comments_are_what_they_were() -> None:
    """The new comment pattern finds the same comments as the old one, in random text
    made of the characters that matter, and lark skips them the same way."""
    rng = random.Random(5)
    for _ in range(3000):
        text = "".join(rng.choice("/*\na ") for _ in range(rng.randint(0, 30)))
        assert [m.span() for m in _COMMENT.finditer(text)] == \
            [m.span() for m in OLD_COMMENT.finditer(text)], repr(text)
    comments = ["/**/", "/***/", "/* * / ** */", "/*/ */", "/* a\n * b\n **/", "// /* x"]
    for comment in comments:
        text = (f"{comment}\nShader {comment}\nA {{ {comment}\nMethod {{ color {comment}\n"
                f"MainShader() {{ float x = 1.0; {comment}\n{{ x {comment}\n+= 1.0; }} "
                f"return vec4(x); }} }} }}\n")
        decls, diagnostics = parse(SourceFile("c.shlb", text))
        assert diagnostics == [] and [d.name for d in decls] == ["A"], comment
    decls, diagnostics = parse(SourceFile("c.shlb", "Shader A { /* */ */ }"))
    assert decls == [] and len(diagnostics) == 1
