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
from functools import cached_property

import numpy as np

from wgshlb.material import CHANGES, Material
from wgshlb.render.actor_table import ActorTable, current_table
from wgshlb.render.frame_data import (
    actor_records,
    camera_record,
    frustum_planes,
    lights_record,
    lights_sent,
    projection_matrix,
    view_matrix,
)
from wgshlb.render.lod import level_mesh_ids
from wgshlb.render.stats import FrameStats
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import MeshData
from wgshlb.scene.model import Scene

# Where the backend draws a material from: ((the key of its pipeline, the number of its
# group of materials), the index of its record in that group). Actors of one group and
# mesh are one instanced draw; sorting by the pipeline first makes each pipeline one
# contiguous stretch. One material a group (index 0) draws each material on its own.
GroupKey = tuple[str, int]
MaterialGroup = Callable[[Material], tuple[GroupKey, int]]
# The backend's count of the changes that may change its answer for an unchanged
# material (a compile finished, a program failed); the plan asks again when it moves.
Generation = Callable[[], int]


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
    materials: list[Material]  # each material drawn, once (the same list while it is)
    camera_bytes: bytes  # std140 camera block
    lights_bytes: bytes  # std140 lights block
    actor_bytes: bytes  # one ACTOR_DTYPE record a drawn actor, in run order; may be empty
    stats: FrameStats = field(default_factory=FrameStats)  # what the plan alone decides
    seconds: float = 0.0  # time spent planning


class _Answers:
    """The backend's answers for a table's materials, as arrays: each one's group (an
    index into `keys`) and record index, asked again only when the material changed
    or the backend's generation moved."""

    def __init__(self, table: ActorTable, generation: int) -> None:
        count = len(table.materials)
        self.known = np.zeros(count, bool)
        self.groups = np.zeros(count, np.intp)
        self.records = np.zeros(count, np.uint32)
        self.keys: list[GroupKey] = []
        self._key_ids: dict[GroupKey, int] = {}
        self.stamp = CHANGES.count
        self.generation = generation
        self.drawn: np.ndarray = np.zeros(0, np.intp)  # the materials of the last plan
        self.drawn_list: list[Material] = []

    def forget_changed(self, table: ActorTable, generation: int) -> None:
        if generation != self.generation:
            self.known[:] = False
        elif CHANGES.count != self.stamp:
            stamps = np.fromiter((m.stamp for m in table.materials), np.int64,
                                 len(table.materials))
            self.known[stamps > self.stamp] = False
        self.stamp, self.generation = CHANGES.count, generation

    def ask(self, table: ActorTable, distinct: np.ndarray, material_group: MaterialGroup) -> None:
        for index in distinct[~self.known[distinct]].tolist():
            key, record = material_group(table.materials[index])
            group = self._key_ids.get(key)
            if group is None:
                group = self._key_ids[key] = len(self.keys)
                self.keys.append(key)
                self.__dict__.pop("ranks", None)
            self.groups[index], self.records[index] = group, record
            self.known[index] = True

    @cached_property
    def ranks(self) -> np.ndarray:
        """Each group's place in the sorted order of the group keys."""
        return _ranks(self.keys)


class FramePlanner:
    """Plans the frames of one backend, keeping the actors and the backend's answers
    for their materials as arrays between frames (render/actor_table.py)."""

    def __init__(self, material_group: MaterialGroup,
                 generation: Generation = lambda: 0) -> None:
        self._material_group = material_group
        self._generation = generation
        self._table: ActorTable | None = None
        self._answers: _Answers | None = None

    def _current(self, actors: list[RenderActor]) -> tuple[ActorTable, _Answers]:
        table, answers = current_table(self._table, actors), self._answers
        if table is not self._table or answers is None:
            self._table = table
            answers = self._answers = _Answers(table, self._generation())
        else:
            answers.forget_changed(table, self._generation())
        return table, answers

    def plan(self, scene: Scene, actors: list[RenderActor], width: int,
             height: int) -> FramePlan:
        """Cull, sort and group the actors and compute the frame's blocks. The backend's
        `material_group` is asked once for each material in view that is new or changed."""
        start = time.perf_counter()
        stats = FrameStats()
        table, answers = self._current(actors)
        camera = scene.camera
        view = view_matrix(camera)
        projection = projection_matrix(camera, width / height)
        eye = table.centers @ view[:3, :3].T + view[:3, 3]
        planes = frustum_planes(projection)
        inside = ((eye @ planes[:, :3].T + planes[:, 3]) >= -table.radii[:, None]).all(axis=1)
        shown = int(table.visible.sum())
        drawn = np.flatnonzero(table.visible & inside)
        stats.actors_hidden = len(table.actors) - shown
        stats.actors_culled = shown - len(drawn)
        mesh_ids = level_mesh_ids(table, camera, drawn, -eye[drawn, 2], height)
        material_ids = table.material_ids[drawn]
        distinct = np.flatnonzero(np.bincount(material_ids, minlength=len(table.materials)))
        answers.ask(table, distinct, self._material_group)
        if not np.array_equal(distinct, answers.drawn):
            answers.drawn = distinct
            answers.drawn_list = [table.materials[i] for i in distinct.tolist()]
        mesh_ranks = _ranks([key for _, key in table.meshes])
        group_ranks = answers.ranks[answers.groups[material_ids]]
        order = np.lexsort((mesh_ranks[mesh_ids], group_ranks))
        sorted_rows, mesh_ids, material_ids = drawn[order], mesh_ids[order], material_ids[order]
        stats.lights_sent = len(lights_sent(scene))
        records = actor_records(view, table.models[sorted_rows], answers.records[material_ids],
                                table.model_normals[sorted_rows])
        plan = FramePlan(width, height, scene.background,
                         _runs(table, group_ranks[order], mesh_ids, material_ids, stats),
                         answers.drawn_list,
                         camera_record(camera, view, projection).tobytes(),
                         lights_record(scene, view).tobytes(), records.tobytes(), stats)
        plan.seconds = time.perf_counter() - start
        return plan


def _ranks(keys: list) -> np.ndarray:
    """Each key's place in their sorted order."""
    ranks = np.empty(len(keys), np.intp)
    ranks[sorted(range(len(keys)), key=keys.__getitem__)] = np.arange(len(keys))
    return ranks


def _runs(table: ActorTable, groups: np.ndarray, mesh_ids: np.ndarray,
          material_ids: np.ndarray, stats: FrameStats) -> list[Run]:
    """One run per stretch of sorted actors sharing a material group and a mesh."""
    count = len(groups)
    breaks = np.flatnonzero((groups[1:] != groups[:-1]) | (mesh_ids[1:] != mesh_ids[:-1])) + 1
    starts = np.concatenate([[0], breaks]).astype(np.intp) if count else np.zeros(0, np.intp)
    counts = np.diff(np.append(starts, count))
    materials, meshes = table.materials, table.meshes
    runs = [Run(materials[material], *meshes[mesh], start, instances)
            for start, instances, material, mesh in zip(
                starts.tolist(), counts.tolist(), material_ids[starts].tolist(),
                mesh_ids[starts].tolist(), strict=True)]
    stats.instanced_groups = int((counts > 1).sum())
    stats.draws = len(runs)
    stats.actors_drawn = count
    return runs
