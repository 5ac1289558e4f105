"""Level of detail: "auto" tessellation (the default) picks per actor the level its size
on screen needs, from render/lod_curve.json (scripts/lod_curve.py), and keeps the picture
within one 8-bit step of a level-7 render on the pixels a comparison is fair on."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT
from sphere_scene import AMBIENT, LIGHTS, fair

from wgshlb.diagnostics import DiagnosticError
from wgshlb.language.library import Library
from wgshlb.material import Material
from wgshlb.render.lod import curve, levels_for, projected_radii
from wgshlb.render.renderer import Renderer
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import builtin_mesh
from wgshlb.scene.model import Camera, Scene
from wgshlb.session import Session

ONE_STEP = 1 / 255
SCENE = Scene(camera=Camera(fov=40.0, position=(0.0, 0.0, 10.0)), lights=LIGHTS,
              ambient=AMBIENT, background=(0.0, 0.0, 0.0, 0.0))
# Spheres from a few pixels across to most of the frame.
SPHERES = [((-3.2, 2.2, 0.0), 0.15), ((-2.2, 2.2, 0.0), 0.3), ((-0.6, 2.0, 0.0), 0.6),
           ((1.8, 1.6, 0.0), 1.0), ((-2.0, -1.2, 0.0), 1.4), ((2.4, -1.6, 4.0), 0.9)]


def actors(material: Material, tessellation: int | None) -> list[RenderActor]:
    mesh = builtin_mesh("sphere", tessellation)
    return [RenderActor(f"s{i}", mesh, f"sphere:{tessellation}", material, position,
                        scale=(radius, radius, radius),
                        lod="sphere" if tessellation is None else None)
            for i, (position, radius) in enumerate(SPHERES)]


@pytest.mark.parametrize("shader", ["Phong", "OrenNayar", "Toon"])
def test_auto_stays_within_one_step_of_level_7(renderer: Renderer, library: Library,
                                               shader: str) -> None:
    material = Material(library.shaders[shader])
    auto = renderer.render(SCENE, actors(material, None), 320, 240)
    finest = renderer.render(SCENE, actors(material, 7), 320, 240)
    mask = fair(finest.image, auto.image)
    assert mask.sum() > 8000  # most of the spheres' pixels
    assert np.abs(auto.image - finest.image)[mask].max() <= ONE_STEP
    # The sizes got levels of their own, all coarser than 7.
    levels = {run.mesh_key for run in renderer.prepare(SCENE, actors(material, None),
                                                        320, 240).runs}
    assert len(levels) >= 2 and "sphere:7" not in levels
    assert auto.stats.draws == len(levels) and finest.stats.draws == 1


def test_levels_follow_the_projected_size() -> None:
    data = curve()
    radii = np.array([1.0, 4.0, 5.0, 100.0, 512.0, 4000.0])
    levels = levels_for("sphere", radii)
    assert levels.tolist() == [data["sphere"]["levels"][0], data["sphere"]["levels"][0],
                               data["sphere"]["levels"][1], data["sphere"]["levels"][5],
                               data["sphere"]["levels"][7], data["sphere"]["reference"]]
    assert (np.diff(levels) >= 0).all()
    camera = Camera(fov=90.0)  # tan(45) = 1: a unit sphere 11 deep is 10 deep at its nearest
    (pixels,) = projected_radii(camera, np.array([1.0]), np.array([11.0]), 200)
    assert pixels == pytest.approx(1.0 * 100 / 10)
    parallel = Camera(projection="parallel", height=4.0)
    assert projected_radii(parallel, np.array([1.0]), np.array([5.0]), 200)[0] == 50.0


def test_a_scene_file_says_auto_or_omits_it(tmp_path: Path) -> None:
    def scene(tessellation: str) -> Session:
        path = tmp_path / "scene.toml"
        path.write_text(f'shaders = ["{ROOT / "assets/shaders"}"]\n[materials.m]\n'
                        f'shader = "Phong"\n[[actors]]\nmesh = "sphere"\nmaterial = "m"\n'
                        f"{tessellation}\n")
        return Session.open(path)

    assert scene('tessellation = "auto"').actors[0].lod == "sphere"
    assert scene("").actors[0].lod == "sphere"
    fixed = scene("tessellation = 3").actors[0]
    assert (fixed.lod, fixed.mesh_key) == (None, "sphere:3")
    with pytest.raises(DiagnosticError, match="tessellation: expected an integer"):
        scene('tessellation = "fine"')
