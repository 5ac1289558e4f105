"""The frame planner keeps actors and its answers about their materials as arrays between
frames (render/actor_table.py, render/plan.py). Whatever is edited between two frames,
its plan must equal the plan of a planner that has never seen the scene; and a frame in
which nothing changed asks the backend about no material."""

from __future__ import annotations

import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wgshlb.language.library import Library
from wgshlb.material import Material
from wgshlb.render.plan import FramePlan, FramePlanner, GroupKey
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import builtin_mesh
from wgshlb.scene.model import Camera, Light, Scene

SCENE = Scene(camera=Camera(fov=45.0, position=(0.0, 1.0, 14.0)),
              lights=[Light(type="point", position=(2.0, 3.0, 8.0))])
MESHES = {key: builtin_mesh(kind, level) for key, kind, level in
          (("sphere:1", "sphere", 1), ("box:None", "box", None), ("torus:None", "torus", None))}
# A float property of each shader used, with its range: what a "value" edit writes.
FLOATS = {"Phong": ("Shine", 0.0, 1000.0), "Toon": ("fullThreshold", -1.0, 1.0),
          "OrenNayar": ("roughness", 0.0, 1.0)}
EDITS = ("move", "turn", "scale", "hide", "material", "mesh", "lod", "value", "add",
         "remove", "shader")


class Backend:
    """A material_group that answers from the material's state, as a backend does, and
    counts the questions; `generation` moves when told."""

    def __init__(self) -> None:
        self.asked = 0
        self.generation = 0

    def material_group(self, material: Material) -> tuple[GroupKey, int]:
        self.asked += 1
        # A key per shader and a record index from the values: an edit moves it.
        return (material.shader.name, material.version % 3), id(material) % 7

    def planner(self) -> FramePlanner:
        return FramePlanner(self.material_group, lambda: self.generation)


def summary(plan: FramePlan) -> tuple:
    return ([(id(run.material), run.mesh_key, run.first_instance, run.instance_count)
             for run in plan.runs], [id(m) for m in plan.materials], plan.actor_bytes,
            plan.camera_bytes, plan.lights_bytes, plan.stats)


def actors_of(materials: list[Material], count: int, rng: random.Random) -> list[RenderActor]:
    keys = list(MESHES)
    actors = []
    for i in range(count):
        key = rng.choice(keys)
        actors.append(RenderActor(f"a{i}", MESHES[key], key, rng.choice(materials),
                                  (rng.uniform(-9, 9), rng.uniform(-5, 5), rng.uniform(-8, 4)),
                                  lod="sphere" if key.startswith("sphere") and rng.random() < 0.5
                                  else None))
    return actors


def edit(actors: list[RenderActor], materials: list[Material], library: Library,
         kind: str, rng: random.Random) -> None:
    actor = rng.choice(actors)
    if kind == "move":
        actor.position = (rng.uniform(-20, 20), rng.uniform(-6, 6), rng.uniform(-9, 5))
    elif kind == "turn":
        actor.rotation = (rng.uniform(0, 360), rng.uniform(0, 360), 0.0)
    elif kind == "scale":
        actor.scale = (rng.uniform(0.1, 3), 1.0, rng.choice([0.0, 1.0, -2.0]))
    elif kind == "hide":
        actor.visible = not actor.visible
    elif kind == "material":
        actor.material = rng.choice(materials)
    elif kind == "mesh":
        key = rng.choice(list(MESHES))
        actor.mesh, actor.mesh_key, actor.lod = MESHES[key], key, None
    elif kind == "lod":
        actor.mesh, actor.mesh_key, actor.lod = MESHES["sphere:1"], "sphere:1", "sphere"
    elif kind == "value":
        material = rng.choice(materials)
        name, low, high = FLOATS[material.shader.name]
        material[name] = rng.uniform(low, high)
    elif kind == "add":
        actors.append(actors_of(materials, 1, rng)[0])
    elif kind == "remove" and len(actors) > 1:
        actors.remove(actor)
    elif kind == "shader":
        actor.material.set_shader(library.shaders[rng.choice(sorted(FLOATS))])


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       edits=st.lists(st.lists(st.sampled_from(EDITS), max_size=4), min_size=1, max_size=8))
def test_an_incremental_plan_equals_a_fresh_one(library: Library, seed: int,
                                                edits: list[list[str]]) -> None:
    rng = random.Random(seed)
    materials = [Material(library.shaders[name]) for name in
                 ("Phong", "Phong", "Toon", "OrenNayar", "Phong")]
    actors = actors_of(materials, 30, rng)
    backend = Backend()
    kept = backend.planner()
    kept.plan(SCENE, actors, 64, 48)
    for frame in edits:
        for kind in frame:
            edit(actors, materials, library, kind, rng)
        if "shader" in frame:
            backend.generation += 1  # a backend whose programs changed says so
        assert summary(kept.plan(SCENE, actors, 64, 48)) == \
            summary(Backend().planner().plan(SCENE, actors, 64, 48)), frame


def test_an_unchanged_frame_asks_about_no_material(library: Library) -> None:
    materials = [Material(library.shaders["Phong"]) for _ in range(40)]
    actors = actors_of(materials, 200, random.Random(1))
    backend = Backend()
    planner = backend.planner()
    first = planner.plan(SCENE, actors, 64, 48)
    assert backend.asked == len(first.materials) > 1  # each material in view, once
    again = planner.plan(SCENE, actors, 64, 48)
    assert backend.asked == len(first.materials)  # nothing changed: no question
    assert again.materials is first.materials  # the same list while the same are drawn
    edited = again.materials[3]
    edited["Shine"] = 7.0
    actors[5].position = (0.5, 0.5, 0.5)
    planner.plan(SCENE, actors, 64, 48)
    assert backend.asked == len(first.materials) + 1  # the edited one only
    backend.generation += 1
    replanned = planner.plan(SCENE, actors, 64, 48)
    assert backend.asked == len(first.materials) + 1 + len(replanned.materials)


@pytest.mark.parametrize("count", [0, 1])
def test_tiny_and_empty_scenes_plan(library: Library, count: int) -> None:
    actors = actors_of([Material(library.shaders["Phong"])], count, random.Random(2))
    plan = Backend().planner().plan(SCENE, actors, 16, 16)
    assert len(plan.actor_bytes) == 144 * plan.stats.actors_drawn
    assert sum(run.instance_count for run in plan.runs) == plan.stats.actors_drawn
    assert np.all([run.instance_count > 0 for run in plan.runs])
