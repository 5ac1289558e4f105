"""Batched materials against one bind group per material: the same pictures (every
shipped scene, and random scenes of many shaders, materials, textures and chunks), draws
counted per (shader, texture set, chunk, mesh), and one record uploaded per edit."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, require_adapter
from PIL import Image as PilImage

from wgshlb.diagnostics import SourceFile
from wgshlb.glsl.assemble import assemble_fragment, records_per_buffer
from wgshlb.glsl.compile import IsolatedCompiler
from wgshlb.glsl.targets import VULKAN
from wgshlb.language.library import Library, load_library, parse_source
from wgshlb.language.model import Shader
from wgshlb.material import Material
from wgshlb.render.frame_data import ACTOR_DTYPE
from wgshlb.render.renderer import Renderer, changed_ranges
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import builtin_mesh
from wgshlb.scene.model import Camera, Light, Scene
from wgshlb.session import Session

ONE_STEP = 1 / 255
SCENE = Scene(camera=Camera(fov=40.0, position=(0.0, 0.0, 12.0)),
              lights=[Light(type="point", position=(3.0, 4.0, 8.0))],
              background=(0.0, 0.0, 0.0, 0.0))
# Every kind of member a record can hold, with the stored-type conversions (bool, mat2).
KINDS = """Shader Kinds
{
    Property
    {
        color tint {rgb(0.5, 0.5, 0.5)}
        bool flip
        mat2 turn
        float weights[3] {0.2, 0.3, 0.5} (0, 1)
        ivec2 cells {vec(2, 3)}
        vec3 offset
    }
    Method
    {
        color MainShader()
        {
            vec2 t = material.turn * vec2(0.6, 0.4);
            float w = material.weights[0] + material.weights[1] * t.x + material.weights[2] * t.y;
            vec3 c = material.tint.rgb * w + material.offset * 0.1 + vec3(material.cells, 1) * 0.01;
            return vec4(material.flip ? vec3(1.0) - c : c, 1.0);
        }
    }
}
"""


def kinds() -> Shader:
    (shader,), errors = parse_source(SourceFile("kinds.shlb", KINDS))
    assert not errors
    return shader


def random_values(material: Material, rng: np.random.Generator) -> None:
    """Random values within each property's range (textures left as they are)."""
    for prop in material.shader.properties:
        scalar = prop.type.element.scalar
        shape = prop.type.shape
        bounds = material.current_range(prop.name)
        low, high = bounds if bounds is not None else (0.0, 1.0)
        if scalar == "bool":
            value = rng.integers(0, 2, shape).tolist()
        elif scalar == "float":
            value = rng.uniform(low, high, shape).tolist()
        else:
            value = rng.integers(int(np.ceil(low)), int(np.floor(high)) + 1, shape).tolist()
        material.set(prop.name, value)


def grid(materials: list[Material], meshes: list[str]) -> list[RenderActor]:
    """Actors on a grid, each with one of `materials` and of `meshes` in turn."""
    side = int(np.ceil(np.sqrt(len(materials))))
    actors = []
    for i, material in enumerate(materials):
        kind = meshes[i % len(meshes)]
        x, y = (i % side - side / 2 + 0.5) * 1.1, (i // side - side / 2 + 0.5) * 1.1
        actors.append(RenderActor(f"a{i}", builtin_mesh(kind), f"{kind}:None", material,
                                  position=(x, y, 0.0), scale=(0.45, 0.45, 0.45)))
    return actors


def both(renderer: Renderer, per_material_renderer: Renderer, scene: Scene,
         actors: list[RenderActor], size: tuple[int, int]) -> tuple:
    batched = renderer.render(scene, actors, *size)
    single = per_material_renderer.render(scene, actors, *size)
    return batched, single


@pytest.mark.parametrize("path", sorted((ROOT / "assets/scenes").glob("*.toml")),
                         ids=lambda p: p.name)
def test_every_shipped_scene_looks_the_same_batched(renderer: Renderer,
                                                    per_material_renderer: Renderer,
                                                    path: Path) -> None:
    session = Session.open(path)
    width, height = session.scene.size
    size = (width // 4, height // 4)
    batched, single = both(renderer, per_material_renderer, session.scene, session.actors,
                           size)
    assert np.abs(batched.image - single.image).max() <= ONE_STEP
    assert batched.stats.draws <= single.stats.draws


def test_random_materials_of_many_shaders_look_the_same_batched(
        renderer: Renderer, per_material_renderer: Renderer, library: Library) -> None:
    rng = np.random.default_rng(9)
    shaders = [*library.shaders.values(), kinds()]
    materials = []
    for index in range(60):
        material = Material(shaders[(index // 3) % len(shaders)])  # each with every mesh
        random_values(material, rng)
        materials.append(material)
    actors = grid(materials, ["sphere", "box", "torus"])
    batched, single = both(renderer, per_material_renderer, SCENE, actors, (160, 160))
    assert np.abs(batched.image - single.image).max() <= ONE_STEP
    pairs = {(a.material.shader.name, a.mesh_key) for a in actors}
    assert batched.stats.draws == len(pairs) == len(shaders) * 3  # every shader, 3 meshes
    assert single.stats.draws == 60
    assert batched.stats.bind_group_switches == len(shaders)


def test_editing_one_material_uploads_one_record(renderer: Renderer, library: Library) -> None:
    materials = [Material(library.shaders["Phong"]) for _ in range(200)]
    actors = grid(materials, ["sphere"])
    far = Scene(camera=Camera(fov=40.0, position=(0.0, 0.0, 30.0)), lights=SCENE.lights)
    assert renderer.render(far, actors, 64, 64).stats.actors_culled == 0
    assert renderer.render(far, actors, 64, 64).stats.bytes_uploaded == 0
    materials[137]["Shine"] = 3.0
    stats = renderer.render(far, actors, 64, 64).stats
    assert stats.material_bytes == len(materials[137].tobytes()) == 64
    assert stats.draws == 1


def test_more_materials_than_one_buffer_holds_split_into_chunks(
        renderer: Renderer, per_material_renderer: Renderer) -> None:
    text = ("Shader Wide { Property { float w[200] (0, 1) color c } Method { color "
            "MainShader() { return vec4(material.c.rgb * material.w[199], 1.0); } } }")
    (shader,), errors = parse_source(SourceFile("wide.shlb", text))
    assert not errors
    per_chunk = records_per_buffer(VULKAN.layout(shader.properties), VULKAN)
    assert per_chunk == 65536 // 3216 == 20
    rng = np.random.default_rng(3)
    materials = [Material(shader) for _ in range(45)]
    for material in materials:
        random_values(material, rng)
    actors = grid(materials, ["box"])
    batched, single = both(renderer, per_material_renderer, SCENE, actors, (120, 120))
    assert np.abs(batched.image - single.image).max() <= ONE_STEP
    assert batched.stats.draws == 3  # 45 records: chunks of 20, 20 and 5


def test_different_textures_split_the_batch(tmp_path: Path, renderer: Renderer,
                                            per_material_renderer: Renderer) -> None:
    (tmp_path / "t.shlb").write_text(
        "Shader T { Property { sampler2D map color tint } Method { color MainShader() { "
        "return texture(material.map, gTexCoord) * material.tint; } } }")
    shader = load_library([tmp_path / "t.shlb"]).shaders["T"]
    red, blue = (np.full((2, 2, 4), (255, 0, 0, 255), np.uint8),
                 np.full((2, 2, 4), (0, 0, 255, 255), np.uint8))
    materials = []
    for index in range(8):
        material = Material(shader)
        material["map"] = red if index % 2 else blue
        material["tint"] = [1.0, 1.0 - index / 10, 1.0, 1.0]
        materials.append(material)
    actors = grid(materials, ["box"])
    batched, single = both(renderer, per_material_renderer, SCENE, actors, (96, 96))
    assert np.abs(batched.image - single.image).max() <= ONE_STEP
    assert batched.stats.draws == 2  # one per set of textures


@pytest.mark.parametrize("folder", ["assets/shaders", "tests/corpus"])
def test_batched_shaders_compile(folder: str) -> None:
    require_adapter()
    library = load_library([ROOT / folder])
    with IsolatedCompiler() as isolated:
        for shader in [*library.shaders.values(), kinds()]:
            assert isolated.compile(assemble_fragment(shader, batched=True)) == [], shader.name


def test_render_frames_and_binding_on_the_command_line(tmp_path: Path) -> None:
    require_adapter()
    rows = {}
    for binding in ("batched", "per-material"):
        result = subprocess.run(
            [sys.executable, "-m", "wgshlb", "render", "assets/scenes/shared.toml", "-o",
             str(tmp_path / f"{binding}.png"), "--size", "64", "48", "--stats", "--frames",
             "3", "--binding", binding], cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert result.returncode == 0, result.stderr
        rows[binding] = dict(line.strip().rsplit(None, 1) for line in
                             result.stdout.splitlines() if line.startswith("  "))
        for name in ("frame ms", "update ms", "encode ms", "gpu ms"):
            assert float(rows[binding][name]) >= 0.0
    # shared.toml: 20 actors, 6 materials of 3 shaders, 5 meshes.
    assert int(rows["batched"]["draws"]) < int(rows["per-material"]["draws"])
    assert int(rows["batched"]["bind group switches"]) == 3
    same = [np.asarray(PilImage.open(tmp_path / f"{b}.png"), np.int16) for b in rows]
    assert np.abs(same[0] - same[1]).max() <= 1


def test_a_frame_where_one_actor_moved_uploads_one_record(renderer: Renderer,
                                                          library: Library) -> None:
    materials = [Material(library.shaders["Toon"]) for _ in range(50)]
    actors = grid(materials, ["sphere"])
    far = Scene(camera=Camera(fov=40.0, position=(0.0, 0.0, 30.0)), lights=SCENE.lights)
    renderer.render(far, actors, 48, 48)
    assert renderer.render(far, actors, 48, 48).stats.bytes_uploaded == 0
    actors[20].position = (actors[20].position[0] + 0.01, *actors[20].position[1:])
    stats = renderer.render(far, actors, 48, 48).stats
    assert stats.actor_bytes == ACTOR_DTYPE.itemsize  # one record, the moved actor's
    assert stats.material_bytes == 0 and stats.frame_bytes == 0


def test_changed_ranges_of_records() -> None:
    old = bytes(range(40))
    new = bytearray(old)
    new[5] ^= 1  # record 1 (bytes 4..7)
    new[9] ^= 1  # record 2: joins record 1 in one range
    new[30] ^= 1  # record 7
    assert changed_ranges(old, bytes(new), 4) == [(4, 12), (28, 32)]
    assert changed_ranges(old, old, 4) == []
    assert changed_ranges(old, old[:36], 4) == [(0, 36)]
