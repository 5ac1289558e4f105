"""The GL backend's caches live as long as what they copy (issue 19): 1,000 distinct
materials (over distinct shaders and images) drawn through GlRenderer, then dropped, leave
no entry in its tables and no GL object behind - the driver itself is asked which buffer,
program, texture and vertex array names still exist - while what is still drawn keeps
drawing its own color."""

from __future__ import annotations

import gc
from collections.abc import Callable

import numpy as np
import pytest

from wgshlb.diagnostics import SourceFile
from wgshlb.gpu.gl import GlUnavailable, gl_context, gl_functions
from wgshlb.language.library import parse_source
from wgshlb.language.model import Shader
from wgshlb.material import Material
from wgshlb.render.gl_renderer import GlRenderer
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import builtin_mesh
from wgshlb.scene.model import Camera, Scene

MATERIALS = 1000
SHADERS = 10  # distinct GLSL texts: a program each
TEXTURED = 50  # of the materials, each with an image of its own
SIZE = 32
# A parallel view 2 units high: a unit box at the origin covers the image's middle.
FLAT = Scene(camera=Camera(projection="parallel", height=2.0, position=(0.0, 0.0, 5.0)),
             background=(0.0, 0.0, 0.0, 1.0))


@pytest.fixture
def gl_here() -> None:
    try:
        gl_context()
    except GlUnavailable as error:
        pytest.skip(f"no OpenGL 4.5 through EGL here: {error}")


def flat_shader(index: int) -> Shader:
    """Unlit: each pixel is the material's Base, times `index + 1` over itself (a GLSL
    text of its own per index, the same color)."""
    source = (f"Shader Flat{index} {{ Property {{ color Base {{1, 1, 1, 1}} }} Method {{ "
              f"color MainShader() {{ return material.Base * {index + 1}.0 / {index + 1}.0; "
              f"}} }} }}")
    shaders, diagnostics = parse_source(SourceFile(f"flat{index}.shlb", source))
    assert not diagnostics
    return shaders[0]


def textured_shader() -> Shader:
    source = ("Shader Textured { Property { sampler2D map } Method { color MainShader() "
              "{ return texture(material.map, vec2(0.5)); } } }")
    shaders, diagnostics = parse_source(SourceFile("textured.shlb", source))
    assert not diagnostics
    return shaders[0]


def box(material: Material, x: float = 0.0) -> RenderActor:
    return RenderActor("box", builtin_mesh("box"), "box:None", material, position=(x, 0, 0),
                       scale=(0.5, 0.5, 0.5))


def many_actors() -> list[RenderActor]:
    shaders = [flat_shader(i) for i in range(SHADERS)]
    textured = textured_shader()
    actors = []
    for index in range(MATERIALS):
        if index < TEXTURED:
            material = Material(textured)
            material["map"] = np.full((2, 2, 3), index / TEXTURED, np.float32)
        else:
            material = Material(shaders[index % SHADERS])
            material["Base"] = (index / MATERIALS, 0.5, 0.25, 1.0)
        # Spread over the view: none is culled, so every one is drawn.
        actors.append(box(material, x=(index / MATERIALS - 0.5) * 2.0))
    return actors


def _ceiling(GL: object) -> int:
    """A name above every one the driver has handed out so far, of the kinds scanned: it
    hands out small integers, the next unused or a freed one, so one made now is at or
    above the highest live (programs and shaders share their names; earlier tests in this
    process made many)."""
    program = int(GL.glCreateProgram())
    GL.glDeleteProgram(program)
    buffer, texture, array = (int(GL.glGenBuffers(1)), int(GL.glGenTextures(1)),
                              int(GL.glGenVertexArrays(1)))
    GL.glDeleteBuffers(1, [buffer])
    GL.glDeleteTextures(1, [texture])
    GL.glDeleteVertexArrays(1, [array])
    return max(program, buffer, texture, array)


_SCAN_ABOVE = 4 * MATERIALS  # more names than the test makes, past the ceiling at its start


def driver_names(top: int) -> dict[str, set[int]]:
    """The object names below `top` the GL driver knows now, by kind."""
    GL = gl_functions()
    gl_context()

    def live_program(name: int) -> bool:
        # A deleted program still in use is only flagged: it goes when another is used.
        return bool(GL.glIsProgram(name)) and not GL.glGetProgramiv(name, GL.GL_DELETE_STATUS)

    known: dict[str, Callable[[int], bool]] = {
        "buffers": GL.glIsBuffer, "programs": live_program, "textures": GL.glIsTexture,
        "vertex arrays": GL.glIsVertexArray}
    return {kind: {n for n in range(1, top) if is_one(n)} for kind, is_one in known.items()}


def test_dropped_materials_leave_no_entry_and_no_gl_object(gl_here: None) -> None:
    with GlRenderer() as renderer:
        gl_context()
        top = _ceiling(gl_functions()) + _SCAN_ABOVE
        before = driver_names(top)
        actors = many_actors()
        renderer.render(FLAT, actors, SIZE, SIZE)
        counts = renderer.gl_object_counts()
        assert counts["materials"] == MATERIALS
        assert counts["shaders"] == counts["programs"] == SHADERS + 1
        assert counts["textures"] == TEXTURED
        drawn = driver_names(top)
        assert len(drawn["buffers"] - before["buffers"]) >= MATERIALS  # a block each
        assert len(drawn["programs"] - before["programs"]) == SHADERS + 1
        assert len(drawn["textures"] - before["textures"]) == TEXTURED

        del actors
        kept = Material(flat_shader(SHADERS))  # another shader: every dropped one goes
        kept["Base"] = (0.25, 0.5, 0.75, 1.0)
        renderer.render(FLAT, [box(kept)], SIZE, SIZE)  # a new plan lets the old go
        gc.collect()  # whatever a reference cycle kept
        image = renderer.render(FLAT, [box(kept)], SIZE, SIZE).image

        assert renderer.gl_object_counts() == {
            "materials": 1, "meshes": 1, "textures": 0, "shaders": 1, "programs": 1,
            "pipelines": 1}
        after = driver_names(top)
        # Beside what was there before: the kept material's block, the box's two buffers,
        # its program and its vertex array; nothing of the thousand.
        assert len(after["buffers"] - before["buffers"]) == 3
        assert len(after["programs"] - before["programs"]) == 1
        assert after["textures"] - before["textures"] == set()
        assert len(after["vertex arrays"] - before["vertex arrays"]) == 1
        # What is still drawn draws with its own objects: its color in the middle.
        assert image[SIZE // 2, SIZE // 2] == pytest.approx((0.25, 0.5, 0.75, 1.0), abs=1e-6)
    closed = driver_names(top)
    # Closing released the rest.
    assert {kind: closed[kind] - before[kind] for kind in closed} == dict.fromkeys(closed, set())
