"""The backend-neutral frame plan: Ds's update and lights phases in numpy and Python.

From a scene, its actors, a camera and an image size it decides which actors are drawn
(visible and inside the frustum), in which order (by shader, then material, then mesh),
which runs of them become one instanced draw, and the bytes of the camera, lights and
per-actor blocks. It creates no GPU object: a backend (wgpu_backend's Renderer, or a GL
one) turns the runs into pipelines, bind groups and draws.

What a plan leaves to the backend: which bytes differ from what its buffers hold (a
plan may be executed twice, into two targets, or not at all, so only the backend knows),
and a material's values (uploaded when `Material.version` moved past the backend's copy).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field

import numpy as np

from wgshlb.material import Material
from wgshlb.render.frame_data import (
    actor_records,
    camera_record,
    frustum_planes,
    lights_record,
    lights_sent,
    look_at,
    model_matrices,
    projection_matrix,
)
from wgshlb.render.stats import FrameStats
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import MeshData
from wgshlb.scene.model import Scene

# Which pipeline a material is drawn with, as the backend names it: materials with equal
# keys share a pipeline, so sorting by it makes each pipeline one contiguous stretch.
ShaderKey = Callable[[Material], Hashable]


@dataclass(slots=True)  # made once per draw every frame: slots make that cheap
class Run:
    """One draw: the actors first_instance .. first_instance + instance_count - 1 of the
    sorted order (their records in `FramePlan.actor_bytes`), sharing material and mesh."""

    material: Material
    mesh: MeshData
    mesh_key: str
    first_instance: int
    instance_count: int


@dataclass
class FramePlan:
    width: int
    height: int
    background: tuple[float, float, float, float]
    runs: list[Run]
    camera_bytes: bytes  # std140 camera block
    lights_bytes: bytes  # std140 lights block
    actor_bytes: bytes  # one ACTOR_DTYPE record a drawn actor, in run order; may be empty
    stats: FrameStats = field(default_factory=FrameStats)  # what the plan alone decides
    seconds: float = 0.0  # time spent planning


def plan_frame(scene: Scene, actors: list[RenderActor], width: int, height: int,
               shader_key: ShaderKey) -> FramePlan:
    """Cull, sort and group the actors and compute the frame's blocks. `shader_key` is
    asked once per distinct material in view."""
    start = time.perf_counter()
    stats = FrameStats()
    camera = scene.camera
    view = look_at(*(np.asarray(v, dtype=np.float64)
                     for v in (camera.position, camera.target, camera.up)))
    projection = projection_matrix(camera, width / height)
    shown = [a for a in actors if a.visible]
    stats.actors_hidden = len(actors) - len(shown)
    drawn, models = _cull(shown, view, projection, stats)
    keys: dict[int, Hashable] = {}  # id(material) -> its shader key
    sort_keys = []
    for actor in drawn:
        material = actor.material
        key = keys.get(id(material))
        if key is None:
            key = keys[id(material)] = shader_key(material)
        sort_keys.append((key, id(material), actor.mesh_key))
    order = sorted(range(len(drawn)), key=sort_keys.__getitem__)
    drawn = [drawn[i] for i in order]
    models = models[order] if len(order) else models
    stats.lights_sent = len(lights_sent(scene))
    plan = FramePlan(width, height, scene.background, _runs(drawn, stats),
                     camera_record(camera, view, projection).tobytes(),
                     lights_record(scene, view).tobytes(),
                     actor_records(view, models).tobytes(), stats)
    plan.seconds = time.perf_counter() - start
    return plan


def _cull(actors: list[RenderActor], view: np.ndarray, projection: np.ndarray,
          stats: FrameStats) -> tuple[list[RenderActor], np.ndarray]:
    """The actors whose bounding sphere touches the frustum, and their model matrices
    (float64, all actors at once)."""
    if not actors:
        return [], np.zeros((0, 4, 4))
    models = model_matrices(
        np.array([a.position for a in actors], dtype=np.float64),
        np.array([a.rotation for a in actors], dtype=np.float64),
        np.array([a.scale for a in actors], dtype=np.float64))
    centers = np.array([a.mesh.center for a in actors], dtype=np.float64)
    radii = np.array([a.mesh.radius for a in actors]) * np.abs(
        np.array([a.scale for a in actors])).max(axis=1)
    world = np.einsum("nij,nj->ni", models[:, :3, :3], centers) + models[:, :3, 3]
    eye = world @ view[:3, :3].T + view[:3, 3]
    planes = frustum_planes(projection)
    distances = eye @ planes[:, :3].T + planes[:, 3]
    inside = (distances >= -radii[:, None]).all(axis=1)
    stats.actors_culled = int((~inside).sum())
    return [a for a, keep in zip(actors, inside, strict=True) if keep], models[inside]


def _runs(drawn: list[RenderActor], stats: FrameStats) -> list[Run]:
    """One run per stretch of sorted actors sharing material and mesh."""
    runs: list[Run] = []
    count = len(drawn)
    instanced = start = 0
    while start < count:
        actor = drawn[start]
        material, mesh_key = actor.material, actor.mesh_key
        end = start + 1
        while end < count and drawn[end].material is material \
                and drawn[end].mesh_key == mesh_key:
            end += 1
        runs.append(Run(material, actor.mesh, mesh_key, start, end - start))
        instanced += end - start > 1
        start = end
    stats.instanced_groups = instanced
    stats.draws = len(runs)
    stats.actors_drawn = count
    return runs
