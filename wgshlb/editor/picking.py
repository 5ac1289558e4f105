"""Click to select: the visible actor whose triangles the ray through a pixel meets first,
found as the renderer draws them: frame_data's matrices, both faces of every triangle,
nothing in front of the near plane or beyond the far one."""

from __future__ import annotations

import weakref

import numpy as np

from wgshlb.render.frame_data import model_matrices, projection_matrix, view_matrix
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import MeshData
from wgshlb.scene.model import Camera

# Bounding spheres are widened by this fraction so that float rounding in the world
# transform never rejects a triangle touching the sphere.
_SPHERE_SLACK = 1e-7

Triangles = tuple[np.ndarray, np.ndarray, np.ndarray]  # (T, 3) corner 0, edges 0-1, 0-2
# Per mesh, float64 triangles, built on the first pick that reaches the mesh: a click
# after the first does no gathering. Weak, so a mesh dropped by the scene is not kept.
_triangles: weakref.WeakKeyDictionary[MeshData, Triangles] = weakref.WeakKeyDictionary()


def pixel_ray(camera: Camera, x: float, y: float, width: int,
              height: int) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The world-space ray through pixel coordinates (x, y) (origin top-left, y down):
    origin, unit direction, and the distances along it of the near and far planes."""
    view = view_matrix(camera)
    projection = projection_matrix(camera, width / height)
    # NDC y is up while pixel rows go down; reversed Z puts the near plane at depth 1.
    ndc = np.array([2 * x / width - 1, 1 - 2 * y / height, 1.0, 1.0])
    on_near = np.linalg.solve(projection @ view, ndc)
    on_near = on_near[:3] / on_near[3]
    forward = -view[2, :3]
    if camera.projection == "parallel":
        return on_near, forward, 0.0, camera.far - camera.near
    eye = np.linalg.solve(view, [0.0, 0.0, 0.0, 1.0])[:3]
    direction = on_near - eye
    direction /= np.linalg.norm(direction)
    along = float(direction @ forward)  # view depth per unit of distance along the ray
    return eye, direction, camera.near / along, camera.far / along


def pick(camera: Camera, actors: list[RenderActor], x: float, y: float, width: int,
         height: int) -> int | None:
    """The index in `actors` of the visible actor drawn at pixel coordinates (x, y) of a
    width x height view (a pixel's center is at (i + 0.5, j + 0.5)), or None."""
    shown = [i for i, actor in enumerate(actors) if actor.visible]
    if not shown:
        return None
    origin, direction, t_min, t_max = pixel_ray(camera, x, y, width, height)
    chosen = [actors[i] for i in shown]
    scales = np.array([a.scale for a in chosen], dtype=np.float64)
    models = model_matrices(np.array([a.position for a in chosen], dtype=np.float64),
                            np.array([a.rotation for a in chosen], dtype=np.float64), scales)
    centers = np.array([a.mesh.center for a in chosen], dtype=np.float64)
    centers = np.einsum("nij,nj->ni", models[:, :3, :3], centers) + models[:, :3, 3]
    radii = np.array([a.mesh.radius for a in chosen]) * np.abs(scales).max(axis=1)
    radii = radii * (1 + _SPHERE_SLACK)
    # Ray against all bounding spheres at once: where the ray enters and leaves each.
    to_center = centers - origin
    middle = to_center @ direction
    miss = np.einsum("ni,ni->n", to_center, to_center) - middle**2
    half = np.sqrt(np.maximum(radii**2 - miss, 0.0))
    entry, leave = np.maximum(middle - half, t_min), np.minimum(middle + half, t_max)
    candidates = np.flatnonzero((miss <= radii**2) & (entry <= leave))
    best, best_t = None, np.inf
    for k in candidates[np.argsort(entry[candidates], kind="stable")]:
        if entry[k] > best_t:  # sorted by entry: no later sphere holds a nearer hit
            break
        t = _actor_hit(chosen[k].mesh, models[k], scales[k], origin, direction, t_min, t_max)
        if t < best_t:
            best, best_t = shown[k], t
    return best


def _actor_hit(mesh: MeshData, model: np.ndarray, scale: np.ndarray, origin: np.ndarray,
               direction: np.ndarray, t_min: float, t_max: float) -> float:
    """The world distance along the ray to the mesh's nearest triangle in t_min .. t_max."""
    linear = model[:3, :3]
    if np.all(scale != 0):
        # The model's linear part is R S, so its inverse is S^-1 R^T = linear^T / s^2 (by
        # row). An unnormalized object-space direction keeps t a world distance.
        inverse = linear.T / (scale**2)[:, None]
        local_origin = inverse @ (origin - model[:3, 3])
        return _nearest(_mesh_triangles(mesh), local_origin, inverse @ direction, t_min,
                        t_max)
    # A zero scale flattens the mesh (still drawn, e.g. seen face-on) and has no inverse:
    # its triangles are met in world space instead.
    world = mesh.positions.astype(np.float64) @ linear.T + model[:3, 3]
    corners = world[mesh.indices.reshape(-1, 3)]
    triangles = (corners[:, 0], corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    return _nearest(triangles, origin, direction, t_min, t_max)


def _mesh_triangles(mesh: MeshData) -> Triangles:
    triangles = _triangles.get(mesh)
    if triangles is None:
        corners = mesh.positions.astype(np.float64)[mesh.indices.reshape(-1, 3)]
        triangles = (corners[:, 0], corners[:, 1] - corners[:, 0],
                     corners[:, 2] - corners[:, 0])
        _triangles[mesh] = triangles
    return triangles


def _nearest(triangles: Triangles, origin: np.ndarray, direction: np.ndarray, t_min: float,
             t_max: float) -> float:
    """Möller-Trumbore over all triangles at once, both faces: the least t in
    t_min .. t_max where origin + t direction meets a triangle, or inf."""
    corner, edge1, edge2 = triangles
    p = np.cross(direction, edge2)
    det = np.einsum("ni,ni->n", edge1, p)
    with np.errstate(divide="ignore", invalid="ignore"):  # det 0: edge-on, not drawn
        inverse = 1.0 / det
        s = origin - corner
        u = np.einsum("ni,ni->n", s, p) * inverse
        q = np.cross(s, edge1)
        v = (q @ direction) * inverse
        t = np.einsum("ni,ni->n", edge2, q) * inverse
        hit = (det != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= t_min) & (t <= t_max)
    return float(t[hit].min()) if hit.any() else np.inf
