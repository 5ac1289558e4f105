"""The renderer against a float64 numpy reference, per-actor materials, and the frame
statistics that prove what is skipped."""

from __future__ import annotations

from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pytest
from conftest import require_adapter
from reference import reference_sphere
from sphere_scene import AMBIENT, BACKGROUND, CAMERAS, LIGHTS, continuous

from wgshlb.language.library import Library
from wgshlb.material import Material
from wgshlb.render.renderer import Renderer
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import builtin_mesh
from wgshlb.scene.model import Camera, Light, Scene

ROOT = Path(__file__).resolve().parent.parent
ONE_STEP = 1 / 255  # one 8-bit step
SIZE = 192
SPHERE_LEVEL = 6  # 81,920 triangles






def sphere_actor(material: Material, position=(0.0, 0.0, 0.0), level: int = SPHERE_LEVEL,
                 name: str = "sphere") -> RenderActor:
    return RenderActor(name, builtin_mesh("sphere", level), f"sphere:{level}", material,
                       position=position)


@pytest.mark.parametrize("camera_name", sorted(CAMERAS))
@pytest.mark.parametrize("shader_name", ["Phong", "OrenNayar", "Toon"])
def test_matches_float64_reference_within_one_8bit_step(
    renderer: Renderer, library: Library, shader_name: str, camera_name: str
) -> None:
    camera = CAMERAS[camera_name]
    scene = Scene(camera=camera, lights=LIGHTS, ambient=AMBIENT, background=BACKGROUND)
    material = Material(library.shaders[shader_name])
    frame = renderer.render(scene, [sphere_actor(material)], SIZE, SIZE)
    values = {p.name: material[p.name] for p in material.shader.properties}
    expected, hit, interior = reference_sphere(
        SIZE, SIZE, asdict(camera), (0.0, 0.0, 0.0), 1.0, [asdict(light) for light in LIGHTS],
        scene.ambient, shader_name, values, scene.background)
    compared = interior & continuous(expected)
    error = np.abs(frame.image.astype(np.float64) - expected)[compared]
    print(f"\n{shader_name} {camera_name}: max error {error.max():.2e} "
          f"({error.max() / ONE_STEP:.2f} 8-bit steps) over {compared.sum()} interior pixels")
    assert compared.sum() > 0.4 * hit.sum()
    assert error.max() <= ONE_STEP
    # Pixels a clear pixel away from the silhouette keep the background.
    near_hit = hit | np.roll(hit, 1, 0) | np.roll(hit, -1, 0) | np.roll(hit, 1, 1) \
        | np.roll(hit, -1, 1)
    assert (frame.image[~near_hit] == np.float32(scene.background)).all()


def two_colors(library: Library) -> tuple[Material, Material]:
    red, blue = (Material(library.shaders["Toon"]) for _ in range(2))
    red["Base"] = (1.0, 0.0, 0.0, 1.0)
    blue["Base"] = (0.0, 0.0, 1.0, 1.0)
    return red, blue


FLAT_LIGHT = Scene(camera=Camera(projection="parallel", height=2.0, position=(0.0, 0.0, 5.0)),
                   lights=[Light(type="directional", direction=(0.0, 0.0, -1.0))],
                   ambient=(0.0, 0.0, 0.0, 1.0))


def test_each_actor_shows_its_own_material(renderer: Renderer, library: Library) -> None:
    red, blue = two_colors(library)
    phong = Material(library.shaders["Phong"])
    actors = [sphere_actor(red, (-0.6, 0.0, 0.0), 3, "left"),
              sphere_actor(blue, (0.6, 0.0, 0.0), 3, "right"),
              RenderActor("box", builtin_mesh("box"), "box:None", phong, (0.0, 0.8, -2.0),
                          scale=(0.2, 0.2, 0.2))]
    for actor in actors[:2]:
        actor.scale = (0.3, 0.3, 0.3)
    image = renderer.render(FLAT_LIGHT, actors, 64, 64).image
    left, right = image[32, 12], image[32, 51]  # the centers of the two spheres
    assert left[:3].tolist() == [1.0, 0.0, 0.0]
    assert right[:3].tolist() == [0.0, 0.0, 1.0]
    # Edit one material between frames: only its actor changes.
    red["Base"] = (0.0, 1.0, 0.0, 1.0)
    image = renderer.render(FLAT_LIGHT, actors, 64, 64).image
    assert image[32, 12, :3].tolist() == [0.0, 1.0, 0.0]
    assert image[32, 51, :3].tolist() == [0.0, 0.0, 1.0]


def test_a_shared_material_edited_once_changes_every_actor(renderer: Renderer,
                                                          library: Library) -> None:
    shared, _ = two_colors(library)
    actors = [replace(sphere_actor(shared, (x, 0.0, 0.0), 3, f"s{x}"), scale=(0.2, 0.2, 0.2))
              for x in (-0.6, 0.0, 0.6)]
    first = renderer.render(FLAT_LIGHT, actors, 60, 60)
    shared["Base"] = (0.0, 1.0, 0.0, 1.0)
    second = renderer.render(FLAT_LIGHT, actors, 60, 60)
    for column in (12, 30, 48):
        assert first.image[30, column, :3].tolist() == [1.0, 0.0, 0.0]
        assert second.image[30, column, :3].tolist() == [0.0, 1.0, 0.0]
    assert second.stats.draws == 1 and second.stats.instanced_groups == 1
    assert second.stats.material_bytes == len(shared.tobytes())


def test_statistics_prove_the_skipping(any_renderer: Renderer, library: Library) -> None:
    renderer = any_renderer
    red, blue = two_colors(library)
    phong, orennayar = Material(library.shaders["Phong"]), Material(library.shaders["OrenNayar"])
    materials = [red, phong, blue, orennayar, red, phong]  # 3 shaders, 4 materials in view
    actors = [replace(sphere_actor(m, ((i - 2.5) * 0.6, 0.0, 0.0), 2, f"a{i}"),
                      scale=(0.25, 0.25, 0.25)) for i, m in enumerate(materials)]
    actors.append(replace(sphere_actor(blue, (40.0, 0.0, 0.0), 2, "far away")))
    actors.append(replace(sphere_actor(orennayar, (0.0, -0.7, 0.0), 2, "hidden"), visible=False))
    scene = replace(FLAT_LIGHT, camera=replace(FLAT_LIGHT.camera, height=3.0),
                    lights=[*FLAT_LIGHT.lights, Light(on=False), Light(on=False)])
    first = renderer.render(scene, actors, 96, 48).stats
    assert first.pipeline_switches == 3  # distinct shaders in view, each set once
    if renderer.batched:  # one array of records a shader: a draw a (shader, mesh) pair
        assert first.bind_group_switches == 3
        assert first.draws == 3  # red, blue and red in one draw; phong x2 in another
    else:
        assert first.bind_group_switches == 4  # distinct materials in view
        assert first.draws == 4  # red x2 and phong x2 become instanced draws
    assert first.instanced_groups == 2
    assert (first.actors_culled, first.actors_hidden, first.actors_drawn) == (1, 1, 6)
    assert first.lights_sent == 1  # the lights that are off are not sent
    second = renderer.render(scene, actors, 96, 48).stats
    assert second.material_bytes == 0 and second.frame_bytes == 0 and second.actor_bytes == 0
    assert second.pipelines_compiled == 0  # cached
    phong["Shine"] = 5.0
    third = renderer.render(scene, actors, 96, 48).stats
    assert third.material_bytes == len(phong.tobytes())


def test_only_the_shaders_a_scene_uses_are_compiled(library: Library) -> None:
    require_adapter()
    with Renderer(isolate=False) as fresh:
        toon = Material(library.shaders["Toon"])
        stats = fresh.render(FLAT_LIGHT, [sphere_actor(toon, level=1)], 16, 16).stats
    assert stats.pipelines_compiled == 1  # Phong and OrenNayar are in the library, unused
