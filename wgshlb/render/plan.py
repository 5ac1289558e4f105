"""The backend-neutral frame plan: Ds's update and lights phases in numpy and Python.

From a scene, its actors, a camera and an image size it decides which actors are drawn
(visible and inside the frustum), in which order (by shader, then the backend's group of
materials, then mesh), which runs of them become one instanced draw, and the bytes of
the camera, lights and per-actor blocks (each with its material's record index). It
creates no GPU object: a backend (the wgpu Renderer, or a GL one) turns the runs into
pipelines, bind groups and draws.

What a plan leaves to the backend: which bytes differ from what its buffers hold (a
plan may be executed twice, into two targets, or not at all, so only the backend knows),
and a material's values (uploaded when `Material.version` moved past the backend's copy).
"""

from __future__ import annotations

import time
from collections.abc import Callable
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
from wgshlb.render.lod import levels_for, lod_mesh, projected_radii
from wgshlb.render.stats import FrameStats
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import MeshData
from wgshlb.scene.model import Camera, Scene

# Where the backend draws a material from: ((the key of its pipeline, the number of its
# group of materials), the index of its record in that group). Actors of one group and
# mesh are one instanced draw; sorting by the pipeline first makes each pipeline one
# contiguous stretch. One material a group (index 0) draws each material on its own.
GroupKey = tuple[str, int]
MaterialGroup = Callable[[Material], tuple[GroupKey, int]]


@dataclass(slots=True)  # made once per draw every frame: slots make that cheap
class Run:
    """One draw: the actors first_instance .. first_instance + instance_count - 1 of the
    sorted order (their records in `FramePlan.actor_bytes`), sharing a material group
    (`material` is the first actor's) and a mesh."""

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
    materials: list[Material]  # each material drawn, once
    camera_bytes: bytes  # std140 camera block
    lights_bytes: bytes  # std140 lights block
    actor_bytes: bytes  # one ACTOR_DTYPE record a drawn actor, in run order; may be empty
    stats: FrameStats = field(default_factory=FrameStats)  # what the plan alone decides
    seconds: float = 0.0  # time spent planning


def plan_frame(scene: Scene, actors: list[RenderActor], width: int, height: int,
               material_group: MaterialGroup) -> FramePlan:
    """Cull, sort and group the actors and compute the frame's blocks. `material_group`
    is asked once per distinct material in view."""
    start = time.perf_counter()
    stats = FrameStats()
    camera = scene.camera
    view = look_at(*(np.asarray(v, dtype=np.float64)
                     for v in (camera.position, camera.target, camera.up)))
    projection = projection_matrix(camera, width / height)
    shown = [a for a in actors if a.visible]
    stats.actors_hidden = len(actors) - len(shown)
    drawn, models, depths, radii = _cull(shown, view, projection, stats)
    meshes = _level_of_detail(drawn, camera, depths, radii, height)
    groups: dict[int, tuple[GroupKey, int]] = {}  # id(material) -> its group and index
    materials: list[Material] = []
    sort_keys = []
    for actor, (_, mesh_key) in zip(drawn, meshes, strict=True):
        material = actor.material
        group = groups.get(id(material))
        if group is None:
            group = groups[id(material)] = material_group(material)
            materials.append(material)
        sort_keys.append((group[0], mesh_key))
    order = sorted(range(len(drawn)), key=sort_keys.__getitem__)
    drawn = [drawn[i] for i in order]
    meshes = [meshes[i] for i in order]
    models = models[order] if len(order) else models
    indices = [groups[id(a.material)][1] for a in drawn]
    stats.lights_sent = len(lights_sent(scene))
    plan = FramePlan(width, height, scene.background,
                     _runs(drawn, meshes, [sort_keys[i] for i in order], stats), materials,
                     camera_record(camera, view, projection).tobytes(),
                     lights_record(scene, view).tobytes(),
                     actor_records(view, models, np.array(indices, np.uint32)).tobytes(),
                     stats)
    plan.seconds = time.perf_counter() - start
    return plan


def _cull(actors: list[RenderActor], view: np.ndarray, projection: np.ndarray,
          stats: FrameStats) -> tuple[list[RenderActor], np.ndarray, np.ndarray, np.ndarray]:
    """The actors whose bounding sphere touches the frustum, with their model matrices
    (float64, all actors at once), their centers' depths along the view and their
    bounding radii."""
    if not actors:
        return [], np.zeros((0, 4, 4)), np.zeros(0), np.zeros(0)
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
    return ([a for a, keep in zip(actors, inside, strict=True) if keep], models[inside],
            -eye[inside, 2], radii[inside])


def _level_of_detail(drawn: list[RenderActor], camera: Camera, depths: np.ndarray,
                     radii: np.ndarray, height: int) -> list[tuple[MeshData, str]]:
    """The mesh each actor is drawn with: its own, or for a tessellation of "auto" the
    level render/lod.py chooses for its size on screen."""
    meshes = [(a.mesh, a.mesh_key) for a in drawn]
    kinds: dict[str, list[int]] = {}
    for index, actor in enumerate(drawn):
        if actor.lod is not None:
            kinds.setdefault(actor.lod, []).append(index)
    for kind, indices in kinds.items():
        where = np.array(indices)
        levels = levels_for(kind, projected_radii(camera, radii[where], depths[where], height))
        for index, level in zip(indices, levels.tolist(), strict=True):
            meshes[index] = (lod_mesh(kind, level), f"{kind}:{level}")
    return meshes


def _runs(drawn: list[RenderActor], meshes: list[tuple[MeshData, str]],
          keys: list[tuple[GroupKey, str]], stats: FrameStats) -> list[Run]:
    """One run per stretch of sorted actors sharing a material group and a mesh (`keys`:
    each actor's group and mesh key; `meshes`: the mesh each is drawn with)."""
    runs: list[Run] = []
    count = len(drawn)
    instanced = start = 0
    while start < count:
        actor, key = drawn[start], keys[start]
        end = start + 1
        while end < count and keys[end] == key:
            end += 1
        runs.append(Run(actor.material, *meshes[start], start, end - start))
        instanced += end - start > 1
        start = end
    stats.instanced_groups = instanced
    stats.draws = len(runs)
    stats.actors_drawn = count
    return runs
