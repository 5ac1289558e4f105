"""Level of detail from the error curve: a built-in mesh whose tessellation is "auto" (the
default) is drawn, per actor and frame, at the cheapest level whose picture stays within
one 8-bit step of the finest level's, chosen from the actor's projected size.

The curve is data, lod_curve.json beside this module, measured by scripts/lod_curve.py:
per mesh kind, for projected bounding radii of 4 to 512 pixels, the level to use up to
that radius; beyond the largest, the reference level itself.
"""

from __future__ import annotations

import json
from functools import cache, lru_cache
from pathlib import Path

import numpy as np

from wgshlb.render.actor_table import ActorTable
from wgshlb.render.frame_data import pixel_size
from wgshlb.scene.meshes import MeshData, builtin_mesh
from wgshlb.scene.model import Camera

CURVE_FILE = Path(__file__).with_name("lod_curve.json")
# What the curve measures for each mesh kind: the levels tried, and the finest one they
# are judged against (the picture a fixed high level would give).
_SEGMENTS = (6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)
LOD_MESHES: dict[str, tuple[int, ...]] = {
    "sphere": (0, 1, 2, 3, 4, 5, 6), "cylinder": _SEGMENTS, "cone": _SEGMENTS,
    "torus": _SEGMENTS,
}
REFERENCE = {"sphere": 7, "cylinder": 512, "cone": 512, "torus": 512}


@cache
def curve() -> dict:
    return json.loads(CURVE_FILE.read_text(encoding="utf-8"))


def levels_for(kind: str, radii_px: np.ndarray) -> np.ndarray:
    """The level for each projected bounding radius (pixels) of a `kind` mesh."""
    data = curve()
    radii = np.asarray(data["radii"], dtype=np.float64)
    levels = np.asarray(data[kind]["levels"])
    index = np.searchsorted(radii, radii_px, side="left")  # the first radius >= each
    chosen = levels[np.minimum(index, len(radii) - 1)]
    chosen[index >= len(radii)] = data[kind]["reference"]
    return chosen


def projected_radii(camera: Camera, radii: np.ndarray, depths: np.ndarray,
                    height_px: int) -> np.ndarray:
    """Bounding radii in pixels on a `height_px` view: `depths` are the centers' distances
    along the view axis. Perspective takes the sphere's nearest point (an actor the near
    plane cuts counts as huge)."""
    return radii / pixel_size(camera, np.maximum(depths - radii, 1e-9), height_px)


@lru_cache(maxsize=128)
def lod_mesh(kind: str, level: int) -> MeshData:
    """The mesh of one level, shared by every actor drawn at it."""
    return builtin_mesh(kind, int(level))


def level_mesh_ids(table: ActorTable, camera: Camera, rows: np.ndarray, depths: np.ndarray,
                   height: int) -> np.ndarray:
    """The mesh id (in `table`) each of the table's `rows` is drawn with on a `height`
    pixels view: its own, or for a tessellation of "auto" the level its size on screen
    needs (`depths`: the centers' distances along the view axis). The rasterizers and the
    ray tracer all ask here, so that they draw the same triangles."""
    mesh_ids = table.mesh_ids[rows]
    lod_ids = table.lod_ids[rows]
    for lod_id, kind in enumerate(table.lod_kinds):
        where = np.flatnonzero(lod_ids == lod_id)
        if not len(where):
            continue
        radii = table.radii[rows[where]]
        levels = levels_for(kind, projected_radii(camera, radii, depths[where], height))
        for level in np.unique(levels).tolist():
            mesh_ids[where[levels == level]] = table.mesh_id(lod_mesh(kind, level),
                                                             f"{kind}:{level}")
    return mesh_ids
