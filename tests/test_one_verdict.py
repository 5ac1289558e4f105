"""One verdict for one shader, whatever draws it: every shader of the test corpora, and
cases made to fail in one path only before, goes through `check`, `render` batched and
per-material, `render --backend gl` and `render --raytrace` (`check --target trace` for the
tracer's own refusals), and every path says the same: ok, or an error at the same
`file:line`. The checker's own rules (a bare property name, a return of another type) are
asserted at their line first, without a GPU."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT, require_adapter

from wgshlb.diagnostics import SourceFile
from wgshlb.gpu.gl import GlUnavailable, gl_context
from wgshlb.language.library import SHIPPED_SHADERS, parse_source

_ERROR_LINE = re.compile(r"^(?P<file>\S+\.shlb):(?P<line>\d+):\d+: error: ", re.M)

# name -> (method code, the line of the error every path reports or None, a part of its
# message). Each is a file of its own, a shader `S` with properties Diffuse and steps.
CASES = {
    "bare_property": ("return Diffuse * N.z;", 12, "'Diffuse' is a property: read it as "
                                                   "material.Diffuse"),
    "shadowing_local": ("vec4 Diffuse = material.Diffuse * 0.5; // Diffuse, not material's\n"
                        "            return Diffuse * N.z;", None, ""),
    "vec3_return": ("return material.Diffuse.rgb * N.z;", 12,
                    "the value returned is vec3, but 'MainShader' returns color (vec4)"),
    "undeclared": ("return vec4(undefinedThing);", 12, "undefinedThing"),
}


def case_text(code: str) -> str:
    """Shader S with `code` in MainShader from line 12 on."""
    return ("Shader S\n{\n    Property\n    {\n        color Diffuse {rgb(0.8, 0.2, 0.2)}\n"
            "        int steps {2}\n    }\n    Method\n    {\n        color MainShader()\n"
            "        {\n            vec3 N = shadingNormal(viewVector(gPosition)); "
            f"{code}\n        }}\n    }}\n}}\n")


def wgshlb(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "wgshlb", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def verdict(result: subprocess.CompletedProcess[str]) -> tuple[str, ...]:
    """("ok",), or each error's `file:line` (files by their real paths), in order."""
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr, \
        result.stderr
    errors = tuple(dict.fromkeys(f"{Path(m['file']).resolve()}:{m['line']}"
                                 for m in _ERROR_LINE.finditer(result.stderr)))
    assert (result.returncode == 0) == (not errors), (result.returncode, result.stderr)
    return errors or ("ok",)


# --------------------------------------------------------------------------- the checker


@pytest.mark.parametrize("case", CASES)
def test_checker_rules_at_their_line(case: str) -> None:
    code, line, message = CASES[case]
    _, diagnostics = parse_source(SourceFile(f"{case}.shlb", case_text(code)))
    if line is None or case == "undeclared":  # no rule of the checker's: the compiler's
        assert diagnostics == [], [d.format() for d in diagnostics]
        return
    assert [d.line for d in diagnostics] == [line], [d.format() for d in diagnostics]
    assert message in diagnostics[0].message


CHECKER_CASES = [
    # (method code, the 1-based line of the error within it, or None, part of the message)
    ("float f() { return 1; }", 1, "GLSL does not convert int to float in a return"),
    ("float f() { return material.steps; }", 1, "the value returned is int"),
    ("vec3 f(vec3 Diffuse) { return Diffuse * 2.0; }", None, ""),  # a parameter shadows
    ("vec4 f() {\n /* Diffuse */ // Diffuse\n return material.Diffuse; }", None, ""),
    ("vec4 f() {\n { vec4 Diffuse = vec4(1.0); }\n return Diffuse; }", 3, "is a property"),
    ("float f() { float a = 1.0, Diffuse = 2.0; return Diffuse; }", None, ""),
    ("vec4 f() { return lights.props[0].color * material.Diffuse.x; }", None, ""),
    ("float f() { return max(material.Diffuse.r, 0.5); }", None, ""),
    ("vec2 f() {\n return material.Diffuse.xy > vec2(0.5) ? vec2(1.0) : vec2(0.0); }", None, ""),
    ("void f() {\n return 1.0; }", 2, "this return gives a float, but 'f' returns void"),
    ("float f() {\n return; }", 2, "this return has no value"),
]


@pytest.mark.parametrize(("code", "line", "message"), CHECKER_CASES)
def test_checker_method_code(code: str, line: int | None, message: str) -> None:
    text = ("Shader S {\n Property { color Diffuse int steps }\n Method {\n"
            "  color MainShader() { return material.Diffuse; }\n" + code + "\n }\n}\n")
    _, diagnostics = parse_source(SourceFile("case.shlb", text))
    if line is None:
        assert diagnostics == [], [d.format() for d in diagnostics]
        return
    assert [d.line for d in diagnostics] == [line + 4], [d.format() for d in diagnostics]
    assert message in diagnostics[0].message


def test_check_says_the_compiler_was_not_run(tmp_path: Path) -> None:
    broken = tmp_path / "broken.shlb"
    broken.write_text(case_text(CASES["bare_property"][0]))
    result = wgshlb("check", broken)
    assert result.returncode == 1
    assert f"{broken}:12:" in result.stderr
    assert "note: the compiler (naga) was not run" in result.stderr
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr


# --------------------------------------------------------------------------- every path


def scene_for(folder: Path, name: str, shader_files: list[Path]) -> Path:
    """A tiny scene with one small actor for each shader the files declare."""
    names = [m[1] for f in shader_files
             for m in re.finditer(r"^\s*Shader\s+(\w+)", f.read_text(), re.M)]
    listed = ", ".join(f'"{f}"' for f in shader_files)
    lines = ["size = [8, 8]", f"shaders = [{listed}]"]
    for index, shader in enumerate(names):
        lines += [f"[materials.m{index}]", f'shader = "{shader}"']
    for index in range(len(names)):
        lines += ["[[actors]]", 'mesh = "sphere"', "tessellation = 1", f'material = "m{index}"',
                  f"position = [{index * 0.3 - 1}, 0.0, 0.0]", "scale = [0.2, 0.2, 0.2]"]
    path = folder / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def groups(folder: Path) -> dict[str, list[Path]]:
    """Shader files drawn together: each corpus in one scene, each case in its own."""
    found = {"corpus": sorted((ROOT / "tests/corpus").glob("*.shlb")),
             "shipped": sorted(SHIPPED_SHADERS.glob("*.shlb"))}
    for case, (code, _, _) in CASES.items():
        path = folder / f"{case}.shlb"
        path.write_text(case_text(code))
        found[case] = [path]
    derivative = folder / "derivative.shlb"
    derivative.write_text(case_text("return vec4(dFdx(gPosition.x));"))
    found["derivative"] = [derivative]
    return found


@pytest.fixture(scope="module")
def verdicts(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, tuple[str, ...]]]:
    require_adapter()
    try:
        gl_context()
    except GlUnavailable as error:
        pytest.skip(f"no OpenGL 4.5 through EGL here: {error}")
    folder = tmp_path_factory.mktemp("verdicts")
    found: dict[str, dict[str, tuple[str, ...]]] = {}
    for name, files in groups(folder).items():
        scene = scene_for(folder, name, files)
        out = folder / f"{name}.png"
        found[name] = {
            "check": verdict(wgshlb("check", *files)),
            "check --target trace": verdict(wgshlb("check", "--target", "trace", *files)),
            **{f"render{' ' if flags else ''}{' '.join(flags)}": verdict(
                wgshlb("render", scene, "-o", out, *flags))
               for flags in ((), ("--binding", "per-material"), ("--backend", "gl"),
                             ("--raytrace",))},
        }
    return found


RASTER_PATHS = ("check", "render", "render --binding per-material", "render --backend gl")
TRACE_PATHS = ("check --target trace", "render --raytrace")


def lines_of(found: tuple[str, ...]) -> list[str]:
    return [v.rsplit(":", 1)[1] for v in found]


@pytest.mark.parametrize("group", ["corpus", "shipped", *CASES, "derivative"])
def test_every_path_gives_one_verdict(verdicts: dict, group: str) -> None:
    found = verdicts[group]
    raster = {path: found[path] for path in RASTER_PATHS}
    traced = {path: found[path] for path in TRACE_PATHS}
    assert len(set(raster.values())) == 1, raster
    assert len(set(traced.values())) == 1, traced
    if group == "derivative":  # the rasterizers draw it; the tracer refuses it at its line
        assert raster["check"] == ("ok",)
        assert lines_of(traced["render --raytrace"]) == ["12"]
    elif group in CASES and CASES[group][1] is not None:
        assert lines_of(raster["check"]) == [str(CASES[group][1])]
        assert traced["render --raytrace"] == raster["check"]
    else:  # valid shaders: every path draws them
        assert raster["check"] == traced["render --raytrace"] == ("ok",)
