"""GL against Vulkan (issue 12): each column of `wgshlb layout --compare` against its oracle
asked independently here (glslang through tests/glslang_oracle.py's own shaders, the GL
driver through GL 4.3's program-interface query rather than the package's
glGetActiveUniformsiv); the sources agree on std140 for the shipped shaders, the
torture block and random blocks; Mesa's `shared` is std430; every shipped scene renders
alike through both backends, and `--gl-layout shared` breaks the layouts scene."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, require_adapter
from glslang_oracle import glslang_layout, missing_tools
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image as PilImage
from sphere_scene import continuous
from test_layout_gpu import Readback, check_readback, decl_strategy, parse_one

from wgshlb.compare.blocks import Cell, frame_block, material_block
from wgshlb.compare.layout_table import COLUMNS, compare_layouts
from wgshlb.diagnostics import SourceFile
from wgshlb.gpu.device import request_device
from wgshlb.gpu.gl import GlUnavailable, gl_context, gl_functions
from wgshlb.language.library import load_library, parse_source
from wgshlb.language.model import Shader
from wgshlb.render.gl_renderer import GlRenderer
from wgshlb.render.renderer import Renderer
from wgshlb.session import Session

TORTURE = """Shader Torture {
    Property {
        float fa[3]
        vec2 v2[2]
        vec3 c
        float d
        mat2 m
        mat3 n
        bool e
        mat2 ms[2]
        ivec3 iv
    }
    Method { color MainShader() { return vec4(material.fa[1], material.m[1][0], 0.0, 1.0); } }
}
"""


def require_gl() -> None:
    try:
        gl_context()
    except GlUnavailable as error:
        pytest.skip(f"no OpenGL 4.5 through EGL here: {error}")


def torture() -> Shader:
    shaders, diagnostics = parse_source(SourceFile("torture.shlb", TORTURE))
    assert not diagnostics
    return shaders[0]


def shipped() -> list[Shader]:
    return list(load_library([ROOT / "assets/shaders"]).shaders.values())


def driver_layout(block_text: str, block: str) -> dict[str, Cell]:
    """The GL driver's offsets through glGetProgramResourceiv (GL 4.3 program interface),
    with a fragment shader reading nothing but linking the block (std140 and shared keep
    every member active)."""
    GL = gl_functions()
    context = gl_context()
    program = context.program(
        vertex_shader="#version 450 core\nvoid main() { gl_Position = vec4(0.0); }\n",
        fragment_shader=f"#version 450 core\n{block_text}\nout vec4 o;\n"
                        "void main() { o = vec4(0.0); }\n")
    try:
        count = GL.glGetProgramInterfaceiv(program.glo, GL.GL_UNIFORM, GL.GL_ACTIVE_RESOURCES)
        props = np.array([GL.GL_OFFSET, GL.GL_ARRAY_STRIDE, GL.GL_MATRIX_STRIDE,
                          GL.GL_BLOCK_INDEX], np.uint32)
        cells = {}
        for index in range(int(count)):
            values = np.zeros(4, np.int32)
            GL.glGetProgramResourceiv(program.glo, GL.GL_UNIFORM, index, 4, props, 4, None,
                                      values)
            length, text = GL.glGetProgramResourceName(program.glo, GL.GL_UNIFORM, index, 256)
            name = bytes(np.asarray(text, np.uint8)[:int(length)]).decode()
            if values[3] >= 0 and name.startswith(f"{block}."):
                member = name[len(block) + 1:].removesuffix("[0]")
                cells[member] = Cell(int(values[0]), int(values[1]), int(values[2]))
        return cells
    finally:
        program.release()


def glsl_members(shader: Shader) -> list[tuple[str, str, int]]:
    return [(p.type.element.glsl, p.name, p.type.array_length) for p in shader.properties]


def block_declaration(shader: Shader, rules: str) -> str:
    body = "".join(f"    {t} {n}{f'[{k}]' if k else ''};\n" for t, n, k in glsl_members(shader))
    return f"layout({rules}) uniform MaterialBlock {{\n{body}}} material;\n"


def check_against_oracles(shader: Shader) -> None:
    result = compare_layouts(shader.name, material_block(shader))
    assert not result.missing, result.missing
    reference = result.cells["wgshlb-std140"]
    # glslang, asked through its own shader of the natural GLSL types (bool, mat2).
    theirs = glslang_layout(glsl_members(shader), "std140")
    assert {n: Cell(m.offset, m.array_stride, m.matrix_stride) for n, m in theirs.items()} \
        == result.cells["glslang-vulkan"] == reference
    for rules in ("std430", "scalar"):  # the engine's other rules, against glslang's
        theirs = glslang_layout(glsl_members(shader), rules)
        assert {n: Cell(m.offset, m.array_stride, m.matrix_stride)
                for n, m in theirs.items()} == result.cells[f"wgshlb-{rules}"], rules
    # The driver, asked here through another query.
    for rules in ("std140", "shared"):
        assert driver_layout(block_declaration(shader, rules), "MaterialBlock") == \
            result.cells[f"gl-{rules}"], rules
    assert result.cells["gl-std140"] == reference
    naga = result.cells["naga"]  # naga reads where std140 put it
    assert all(reference[name].agrees(cell) for name, cell in naga.items()) and \
        set(naga) == set(reference)
    # Mesa's default layout is std430: it differs exactly where std430 does.
    assert result.cells["gl-shared"] == result.cells["wgshlb-std430"]
    assert result.sizes["gl-shared"] == result.sizes["wgshlb-std430"]
    assert result.sizes["gl-std140"] == result.sizes["wgshlb-std140"]
    for row in result.block.rows:
        expected = [c for c in ("wgshlb-std430", "wgshlb-scalar", "gl-shared", "gl-packed")
                    if result.cells[c][row.name] != reference[row.name]]
        assert result.differs(row.name) == expected


@pytest.fixture(scope="module")
def oracles_here() -> None:
    require_adapter()
    require_gl()
    if missing_tools():
        pytest.skip(missing_tools())


@pytest.mark.parametrize("shader", [torture(), *shipped()], ids=lambda s: s.name)
def test_every_column_equals_its_oracle(oracles_here: None, shader: Shader) -> None:
    check_against_oracles(shader)


def test_the_torture_block_differs_where_the_notes_say(oracles_here: None) -> None:
    result = compare_layouts("Torture", material_block(torture()))
    shared = result.cells["gl-shared"]
    assert (shared["fa"].array_stride, shared["v2"].array_stride, shared["m"].matrix_stride) \
        == (4, 8, 8)
    std140 = result.cells["gl-std140"]
    assert (std140["fa"].array_stride, std140["v2"].array_stride, std140["m"].matrix_stride) \
        == (16, 16, 16)
    assert result.gl_400_core == {"gl-std140": "same", "gl-shared": "same", "gl-packed": "same"}


@pytest.fixture(scope="module")
def naga_readback() -> Readback:
    return Readback(request_device())


@settings(max_examples=200, deadline=None)
@given(decls=st.lists(decl_strategy(), min_size=1, max_size=10))
def test_random_blocks_agree(oracles_here: None, naga_readback: Readback,
                             decls: list) -> None:
    check_against_oracles(parse_one(decls))
    # naga's column equals std140; that naga reads std140 bytes as the values they are
    # is tests/test_layout_gpu.py's readback, run here on the same block.
    check_readback(naga_readback, decls)


@pytest.mark.parametrize("kind", ["camera", "lights"])
def test_frame_blocks(oracles_here: None, kind: str) -> None:
    result = compare_layouts(kind, frame_block(kind))
    assert set(result.missing) == {"wgshlb-std430", "wgshlb-scalar", "naga"}
    for column in ("glslang-vulkan", "gl-std140", "gl-shared", "gl-packed"):
        assert result.cells[column] == result.cells["wgshlb-std140"], column


def test_compare_json_shape(oracles_here: None) -> None:
    done = subprocess.run([sys.executable, "-m", "wgshlb", "layout", "assets/shaders/toon.shlb",
                           "--compare", "--json"], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    shaders = json.loads(done.stdout)["shaders"]
    assert [s["name"] for s in shaders] == ["Toon"]
    entry = shaders[0]
    assert {"name", "block", "sizes", "members", "missing"} <= set(entry)
    assert set(entry["sizes"]) == set(COLUMNS) and entry["block"] == "material"
    for member in entry["members"]:
        assert set(member["columns"]) == set(COLUMNS) and member["differs"] == []
        for cell in member["columns"].values():
            assert set(cell) == {"offset", "array_stride", "matrix_stride"}


# --- pictures ---

@pytest.mark.parametrize("scene", sorted(p.name for p in (ROOT / "assets/scenes").glob("*.toml")))
def test_every_shipped_scene_renders_alike_through_gl(oracles_here: None, scene: str) -> None:
    session = Session.open(ROOT / "assets/scenes" / scene, None, None)
    vulkan = Renderer(isolate=False).render(session.scene, session.actors, 240, 120).image
    gl = GlRenderer().render(session.scene, session.actors, 240, 120).image
    difference = np.abs(vulkan - gl).max(axis=-1)
    # Texture edges are jumps: a derivative's rounding picks another mip level there.
    assert difference[continuous(vulkan[..., :3])].max() <= 1 / 255
    assert (difference > 1 / 255).mean() < 0.001


def test_a_shared_block_filled_with_std140_bytes_breaks_the_layouts_scene(
        oracles_here: None, tmp_path: Path) -> None:
    codes = {}
    for layout in ("std140", "shared"):
        done = subprocess.run([sys.executable, "-m", "wgshlb", "compare",
                               "assets/scenes/layouts.toml", "--size", "160", "80", "-o",
                               str(tmp_path / f"{layout}.png"), "--gl-layout", layout],
                              cwd=ROOT, capture_output=True, text=True, timeout=300)
        rows = dict(line.strip().rsplit(None, 1) for line in done.stdout.splitlines()
                    if line.startswith("  "))
        codes[layout] = done.returncode, rows
    assert codes["std140"][0] == 0 and float(codes["std140"][1]["overall max abs diff"]) <= 1 / 255
    code, rows = codes["shared"]
    assert code == 1
    assert float(rows["probe max abs diff"]) > 0.1 and int(rows["probe pixels over 1/255"]) > 0
    assert float(rows["phong max abs diff"]) <= 1 / 255  # vec4 and float: placed alike
    heat = np.asarray(PilImage.open(tmp_path / "shared.png"))
    assert heat[..., 0].max() == 255 and np.asarray(PilImage.open(
        tmp_path / "std140.png"))[..., 0].max() == 0


def test_render_backend_gl_outputs(oracles_here: None, tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "wgshlb", "render", "assets/scenes/demo.toml",
                           "--backend", "gl", "--size", "96", "40", "-o", str(tmp_path / "g.png"),
                           "--float", str(tmp_path / "g.npy"), "--stats", "--check-nan",
                           "--frames", "2"], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert "no NaN or Inf" in done.stdout and "  frame ms" in done.stdout
    vulkan = Renderer(isolate=False).render(
        *(lambda s: (s.scene, s.actors))(Session.open(ROOT / "assets/scenes/demo.toml", None,
                                                      None)), 96, 40).image
    assert np.abs(np.load(tmp_path / "g.npy") - vulkan).max() <= 1 / 255
