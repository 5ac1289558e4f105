"""The actors of a frame as arrays, kept between frames: transforms, bounds, visibility
and the ids of each actor's mesh, level-of-detail kind and material, read again only
for the actors whose change stamp moved (wgshlb.changes). Culling, sorting and
instancing (render/plan.py) are array operations over these.

A table stands for one list of actors, compared by identity: another list, or an actor
given another mesh, material or level-of-detail kind, builds a new table (a rare edit);
a move, a turn, a scale or a hide updates its row only.
"""

from __future__ import annotations

import operator

import numpy as np

from wgshlb.material import Material
from wgshlb.render.frame_data import model_matrices, normal_matrices
from wgshlb.scene.build import ACTOR_CHANGES, RenderActor
from wgshlb.scene.meshes import MeshData


class ActorTable:
    def __init__(self, actors: list[RenderActor]) -> None:
        self.actors = list(actors)
        count = len(actors)
        # Interned per table: what an actor's id points at.
        self.meshes: list[tuple[MeshData, str]] = []  # the meshes drawn, by mesh key
        self._mesh_ids: dict[str, int] = {}
        self.materials: list[Material] = []
        self._material_ids: dict[int, int] = {}  # id(Material) -> its index
        self.lod_kinds: list[str] = []
        self.mesh_ids = np.array([self.mesh_id(a.mesh, a.mesh_key) for a in actors], np.intp)
        self.material_ids = np.array([self._material_id(a.material) for a in actors], np.intp)
        self.lod_ids = np.array([-1 if a.lod is None else self._lod_id(a.lod) for a in actors],
                                np.intp)
        self.visible = np.zeros(count, bool)
        self.models = np.zeros((count, 4, 4))
        self.model_normals = np.zeros((count, 3, 3))  # normal matrices of the models
        self.centers = np.zeros((count, 3))  # bounding-sphere centers, world space
        self.radii = np.zeros(count)  # bounding-sphere radii, world space
        self.stamp = ACTOR_CHANGES.count  # every actor's change up to here is read
        self._read(np.arange(count))

    def same_actors(self, actors: list[RenderActor]) -> bool:
        return len(actors) == len(self.actors) and all(map(operator.is_, actors, self.actors))

    def refresh(self) -> bool:
        """Read the rows of the actors changed since the last look; False when one of
        them has another mesh, material or level-of-detail kind (a new table is needed)."""
        if ACTOR_CHANGES.count == self.stamp:
            return True
        stamps = np.fromiter((a.stamp for a in self.actors), np.int64, len(self.actors))
        rows = np.flatnonzero(stamps > self.stamp)
        self.stamp = ACTOR_CHANGES.count
        for row in rows.tolist():
            actor, lod = self.actors[row], self.lod_ids[row]
            if (actor.mesh_key != self.meshes[self.mesh_ids[row]][1]
                    or actor.material is not self.materials[self.material_ids[row]]
                    or actor.lod != (None if lod < 0 else self.lod_kinds[lod])):
                return False
        self._read(rows)
        return True

    def _read(self, rows: np.ndarray) -> None:
        actors = [self.actors[i] for i in rows.tolist()]
        if not actors:
            return
        scales = np.array([a.scale for a in actors], dtype=np.float64)
        models = model_matrices(np.array([a.position for a in actors], dtype=np.float64),
                                np.array([a.rotation for a in actors], dtype=np.float64),
                                scales)
        centers = np.array([a.mesh.center for a in actors], dtype=np.float64)
        self.models[rows] = models
        self.model_normals[rows] = normal_matrices(models[:, :3, :3])
        self.centers[rows] = np.einsum("nij,nj->ni", models[:, :3, :3], centers) \
            + models[:, :3, 3]
        self.radii[rows] = np.array([a.mesh.radius for a in actors]) \
            * np.abs(scales).max(axis=1)
        self.visible[rows] = [a.visible for a in actors]

    def mesh_id(self, mesh: MeshData, key: str) -> int:
        """The id of the mesh with this key (equal keys share one GPU mesh)."""
        found = self._mesh_ids.get(key)
        if found is None:
            found = self._mesh_ids[key] = len(self.meshes)
            self.meshes.append((mesh, key))
        return found

    def _material_id(self, material: Material) -> int:
        found = self._material_ids.get(id(material))
        if found is None:
            found = self._material_ids[id(material)] = len(self.materials)
            self.materials.append(material)
        return found

    def _lod_id(self, kind: str) -> int:
        if kind not in self.lod_kinds:
            self.lod_kinds.append(kind)
        return self.lod_kinds.index(kind)


def current_table(table: ActorTable | None, actors: list[RenderActor]) -> ActorTable:
    """`table` brought up to date when it stands for `actors` still, else a new table."""
    if table is not None and table.same_actors(actors) and table.refresh():
        return table
    return ActorTable(actors)
