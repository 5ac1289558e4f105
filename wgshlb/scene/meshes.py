"""Triangle meshes for the renderer: built-in primitives and OBJ loading.

Everything is in object space with Y up. Triangles are wound counter-clockwise when seen
from outside (right-handed cross product ``(p1 - p0) x (p2 - p0)`` points outward).

Texture coordinates follow OpenGL: (0, 0) is the image's bottom-left corner. The built-in
meshes map the image upright and not mirrored seen from outside (u to the right, v up), so
every triangle is counter-clockwise in (u, v) as well; each one's docstring gives its formulas.
"""

from __future__ import annotations

import io
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np
import numpy.typing as npt

from wgshlb import budget, files
from wgshlb.glsl.bindings import VERTEX_DTYPE

__all__ = [
    "BUILTIN_MESHES",
    "DEFAULT_TESSELLATION",
    "VERTEX_DTYPE",
    "MeshData",
    "MeshError",
    "builtin_mesh",
    "load_obj",
]

BUILTIN_MESHES: tuple[str, ...] = ("sphere", "box", "plane", "cylinder", "cone", "torus")
DEFAULT_TESSELLATION: dict[str, int] = {"sphere": 4, "cylinder": 32, "cone": 32, "torus": 32}

#: Interleaved vertex layout returned by :meth:`MeshData.vertices`: the binding contract's.

SPHERE_MAX_LEVEL = 8
MIN_SEGMENTS = 3
MAX_SEGMENTS = 4096

TORUS_MAJOR_RADIUS = 1.0
TORUS_MINOR_RADIUS = 0.25

F64 = npt.NDArray[np.float64]
F32 = npt.NDArray[np.float32]
I64 = npt.NDArray[np.int64]


class MeshError(ValueError):
    """A mesh could not be built or loaded; the message is one readable sentence."""


@dataclass(frozen=True, eq=False)
class MeshData:
    """An indexed triangle mesh.

    The arrays are coerced to the documented dtypes on construction and made read-only.
    Texture coordinates follow OpenGL: (0, 0) is the image's bottom-left corner, u grows to
    the right of the image and v up it.
    """

    positions: np.ndarray  # (N, 3) float32
    normals: np.ndarray  # (N, 3) float32, unit length
    texcoords: np.ndarray  # (N, 2) float32 (u, v)
    indices: np.ndarray  # (M,) uint32, triangle list, CCW seen from outside
    center: np.ndarray  # (3,) float64 bounding-sphere center (object space)
    radius: float  # bounding-sphere radius: every position lies within it
    warnings: tuple[str, ...] = ()  # what loading it made up, one readable sentence each

    def __post_init__(self) -> None:
        positions = np.ascontiguousarray(self.positions, dtype=np.float32)
        normals = np.ascontiguousarray(self.normals, dtype=np.float32)
        texcoords = np.ascontiguousarray(self.texcoords, dtype=np.float32)
        indices = np.ascontiguousarray(self.indices, dtype=np.uint32).reshape(-1)
        center = np.ascontiguousarray(self.center, dtype=np.float64)
        if positions.ndim != 2 or positions.shape[1] != 3:
            raise MeshError(f"mesh positions must have shape (N, 3), got {positions.shape}")
        if normals.shape != positions.shape:
            raise MeshError(
                f"mesh normals must have the shape of the positions {positions.shape}, "
                f"got {normals.shape}"
            )
        if texcoords.shape != (positions.shape[0], 2):
            raise MeshError(
                f"mesh texture coordinates must have shape ({positions.shape[0]}, 2), "
                f"got {texcoords.shape}"
            )
        if indices.size % 3:
            raise MeshError(f"mesh index count must be a multiple of 3, got {indices.size}")
        if indices.size and int(indices.max()) >= positions.shape[0]:
            raise MeshError(
                f"mesh index {int(indices.max())} is out of range for {positions.shape[0]} vertices"
            )
        if center.shape != (3,):
            raise MeshError(f"mesh center must have shape (3,), got {center.shape}")
        # A bare string would otherwise become a tuple of one-character warnings.
        if isinstance(self.warnings, str) or not all(isinstance(w, str) for w in self.warnings):
            raise MeshError(f"mesh warnings must be a sequence of strings, got {self.warnings!r}")
        for array in (positions, normals, texcoords, indices, center):
            array.setflags(write=False)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "normals", normals)
        object.__setattr__(self, "texcoords", texcoords)
        object.__setattr__(self, "indices", indices)
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "radius", float(self.radius))
        object.__setattr__(self, "warnings", tuple(self.warnings))

    @property
    def vertex_count(self) -> int:
        return int(self.positions.shape[0])

    def vertices(self) -> np.ndarray:
        """The interleaved vertex buffer (:data:`VERTEX_DTYPE`), color opaque white."""
        out = np.empty(self.vertex_count, dtype=VERTEX_DTYPE)
        out["position"] = self.positions
        out["normal"] = self.normals
        out["color"] = 1.0
        out["texcoord"] = self.texcoords
        return out


# --------------------------------------------------------------------------- helpers


def _normalize(vectors: F64) -> F64:
    """Unit vectors along each row; rows of zero length stay zero."""
    length = np.linalg.norm(vectors, axis=-1, keepdims=True)
    safe = np.where(length > 0.0, length, 1.0)
    return np.where(length > 0.0, vectors / safe, 0.0)


def _bounding_sphere(positions: F32) -> tuple[F64, float]:
    """Bounding-box center and the largest distance of any position from it."""
    if positions.shape[0] == 0:
        return np.zeros(3), 0.0
    p = positions.astype(np.float64)
    center = (p.min(axis=0) + p.max(axis=0)) * 0.5
    radius = float(np.sqrt(((p - center) ** 2).sum(axis=1).max()))
    return center, radius


def _make(
    positions: F64,
    normals: F64,
    texcoords: F64,
    triangles: npt.ArrayLike,
    warnings: tuple[str, ...] = (),
) -> MeshData:
    pos32 = np.asarray(positions, dtype=np.float32)
    nrm32 = _normalize(np.asarray(normals, dtype=np.float64)).astype(np.float32)
    center, radius = _bounding_sphere(pos32)
    return MeshData(
        positions=pos32,
        normals=nrm32,
        texcoords=np.asarray(texcoords, dtype=np.float32),
        indices=np.asarray(triangles, dtype=np.uint32).reshape(-1),
        center=center,
        radius=radius,
        warnings=warnings,
    )


# --------------------------------------------------------------------------- builtins


def _icosahedron() -> tuple[F64, I64]:
    phi = (1.0 + math.sqrt(5.0)) / 2.0
    vertices = np.array(
        [
            [-1, phi, 0], [1, phi, 0], [-1, -phi, 0], [1, -phi, 0],
            [0, -1, phi], [0, 1, phi], [0, -1, -phi], [0, 1, -phi],
            [phi, 0, -1], [phi, 0, 1], [-phi, 0, -1], [-phi, 0, 1],
        ],
        dtype=np.float64,
    )  # fmt: skip
    faces = np.array(
        [
            [0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
            [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
            [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
            [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1],
        ],
        dtype=np.int64,
    )  # fmt: skip
    vertices = _normalize(vertices)
    # Orient every face outward (the solid is convex and centered on the origin).
    p0, p1, p2 = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    inward = np.einsum("ij,ij->i", np.cross(p1 - p0, p2 - p0), p0 + p1 + p2) < 0.0
    faces[inward] = faces[inward][:, ::-1]
    return vertices, faces


def _subdivide(vertices: F64, faces: I64) -> tuple[F64, I64]:
    """Split every triangle in four; midpoints are shared and pushed onto the unit sphere."""
    count = vertices.shape[0]
    edges = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1)
    lo, hi = edges.min(axis=2), edges.max(axis=2)
    keys, inverse = np.unique((lo * count + hi).reshape(-1), return_inverse=True)
    a, b = keys // count, keys % count
    midpoints = _normalize(vertices[a] + vertices[b])
    mid = (inverse.reshape(-1, 3) + count).astype(np.int64)
    m01, m12, m20 = mid[:, 0], mid[:, 1], mid[:, 2]
    v0, v1, v2 = faces[:, 0], faces[:, 1], faces[:, 2]
    new_faces = np.concatenate(
        [
            np.stack([v0, m01, m20], axis=1),
            np.stack([v1, m12, m01], axis=1),
            np.stack([v2, m20, m12], axis=1),
            np.stack([m01, m12, m20], axis=1),
        ]
    )
    return np.concatenate([vertices, midpoints]), new_faces


def _longitude_u(positions: F64) -> F64:
    """Longitude / 2 pi in [0, 1], the longitude measured from +X toward -Z (``atan2(-z, x)``)
    so that u grows to the right of a viewer outside the sphere with +Y up."""
    longitude = np.mod(np.arctan2(-positions[:, 2], positions[:, 0]), 2.0 * np.pi)
    return longitude / (2.0 * np.pi)


def _sphere(level: int) -> MeshData:
    """The icosphere with longitude/latitude texture coordinates.

    u = longitude / 2 pi (see :func:`_longitude_u`), v = 1/2 + asin(y) / pi (1 at the north
    pole +Y). The seam is the meridian u = 0, the half plane z = 0, x > 0. No meridian of an
    icosphere runs along its edges, so some triangles span the seam; rather than interpolate
    back around the sphere they get copies of their corners east of it with u + 1. Those
    copies are the only u over 1, by at most the triangle's longitude span over 2 pi (0.011
    at level 4): the positions must stay those of the plain icosphere, and a repeating
    texture samples them seamlessly. Each triangle touching a pole (y = +-1, from level 1)
    has its own copy of the pole at the mean u of its other two corners. The original
    vertices come first, in icosphere order; the copies follow.
    """
    vertices, faces = _icosahedron()
    for _ in range(level):
        vertices, faces = _subdivide(vertices, faces)
    count = vertices.shape[0]
    u = _longitude_u(vertices)
    v = 0.5 + np.arcsin(np.clip(vertices[:, 1], -1.0, 1.0)) / np.pi
    # The poles are exact: each is the midpoint of an icosahedron edge whose ends differ
    # only in the sign of x, so x and z come out exactly 0.
    pole = np.hypot(vertices[:, 0], vertices[:, 2]) < 1e-9

    corner_pole = pole[faces]
    corner_u = u[faces]
    # Reductions over the corners column by column: numpy's axis=1 ones are slow on (T, 3).
    high = np.where(corner_pole, -np.inf, corner_u).T
    low = np.where(corner_pole, np.inf, corner_u).T
    spread = np.maximum(np.maximum(high[0], high[1]), high[2])
    spread -= np.minimum(np.minimum(low[0], low[1]), low[2])
    # No triangle spans more than half a turn of longitude (none contains a pole inside),
    # so a wider u spread means it spans the seam: its low-u corners lie just east of it.
    shifted = (spread > 0.5)[:, None] & (corner_u < 0.5) & ~corner_pole
    corner_u = corner_u + shifted
    # A pole corner sits at the mean u of the triangle's other two corners.
    others = np.where(corner_pole, 0.0, corner_u).T
    corner_u = np.where(corner_pole, ((others[0] + others[1] + others[2]) / 2.0)[:, None], corner_u)

    # Every seam vertex is also used unshifted by a triangle east of the seam, so the
    # original keeps that u; a pole's first triangle uses the original pole vertex.
    corners = faces.reshape(-1)
    shifted, corner_u = shifted.reshape(-1), corner_u.reshape(-1)
    is_pole = corner_pole.reshape(-1)
    pole_corners = np.flatnonzero(is_pole)
    first = pole_corners[np.unique(corners[pole_corners], return_index=True)[1]]
    copy_pole = is_pole.copy()
    copy_pole[first] = False
    u[corners[first]] = corner_u[first]
    seam_sources = np.unique(corners[shifted])
    new_corners = corners.copy()
    new_corners[shifted] = count + np.searchsorted(seam_sources, corners[shifted])
    new_corners[copy_pole] = count + seam_sources.size + np.arange(int(copy_pole.sum()))
    sources = np.concatenate([np.arange(count), seam_sources, corners[copy_pole]])
    texcoords = np.stack(
        [np.concatenate([u, u[seam_sources] + 1.0, corner_u[copy_pole]]), v[sources]], axis=1
    )
    positions = vertices[sources]
    return _make(positions, positions, texcoords, new_corners.reshape(-1, 3))


def _box() -> MeshData:
    """Six faces, each mapping the whole [0, 1]^2 square, upright and not mirrored seen from
    outside: on the four sides v grows along +Y and u to the viewer's right; the top (+Y) is
    seen from above with -Z as "up" (u = (x + 1) / 2, v = (1 - z) / 2, as the plane), the
    bottom (-Y) from below with +Z as "up" (u = (x + 1) / 2, v = (z + 1) / 2)."""
    # (normal, right, up) with right x up = normal; each face spans normal + s*right + t*up
    # and maps to ((s + 1) / 2, (t + 1) / 2).
    frames = np.array(
        [
            [[1, 0, 0], [0, 0, -1], [0, 1, 0]],
            [[-1, 0, 0], [0, 0, 1], [0, 1, 0]],
            [[0, 1, 0], [1, 0, 0], [0, 0, -1]],
            [[0, -1, 0], [1, 0, 0], [0, 0, 1]],
            [[0, 0, 1], [1, 0, 0], [0, 1, 0]],
            [[0, 0, -1], [-1, 0, 0], [0, 1, 0]],
        ],
        dtype=np.float64,
    )
    # Counter-clockwise in (s, t), hence seen from outside.
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
    n, right, up = frames[:, None, 0], frames[:, None, 1], frames[:, None, 2]
    positions = n + corners[None, :, 0:1] * right + corners[None, :, 1:2] * up
    normals = np.broadcast_to(n, positions.shape)
    texcoords = np.tile((corners + 1.0) / 2.0, (6, 1))
    base = 4 * np.arange(6)[:, None]
    triangles = base + np.array([0, 1, 2, 0, 2, 3])[None, :]
    return _make(positions.reshape(-1, 3), normals.reshape(-1, 3), texcoords, triangles)


def _plane() -> MeshData:
    """The square -1..1 in XZ facing +Y, u = (x + 1) / 2, v = (1 - z) / 2: seen from above with
    -Z as the screen's up, the image is upright and not mirrored."""
    # Corners walk +Z then +X; (+Z) x (+X) = +Y, so both triangles face up.
    positions = np.array([[-1, 0, -1], [-1, 0, 1], [1, 0, 1], [1, 0, -1]], dtype=np.float64)
    normals = np.tile([0.0, 1.0, 0.0], (4, 1))
    texcoords = np.stack([(positions[:, 0] + 1.0) / 2.0, (1.0 - positions[:, 2]) / 2.0], axis=1)
    return _make(positions, normals, texcoords, [0, 1, 2, 0, 2, 3])


def _ring(segments: int, offset: float = 0.0) -> tuple[F64, F64]:
    """cos and sin of the longitudes 2 pi (k + offset) / segments, k = 0..segments-1."""
    angle = 2.0 * np.pi * (np.arange(segments) + offset) / segments
    return np.cos(angle), np.sin(angle)


def _seam_ring(segments: int) -> tuple[F64, F64, F64]:
    """cos, sin and u = k / segments of the columns k = 0..segments around a surface of
    revolution; the last column repeats the first exactly (the seam, u = 0 and u = 1)."""
    c, s = _ring(segments)
    return np.append(c, c[0]), np.append(s, s[0]), np.arange(segments + 1) / segments


def _radial(c: F64, s: F64) -> F64:
    """Horizontal unit vectors at longitude atan2(-z, x): increasing longitude turns from +X
    toward -Z, which is to the right of a viewer outside with +Y up (as on the sphere)."""
    return np.stack([c, np.zeros_like(c), -s], axis=1)


def _cap(segments: int, y: float, up: bool, first: int) -> tuple[F64, F64, F64, I64]:
    """A flat disc of radius 1 at height ``y``: center vertex, then the rim.

    Planar texture coordinates, not mirrored seen from outside: u = (x + 1) / 2 and
    v = (1 - z) / 2 on a top cap (seen from above, -Z up), v = (z + 1) / 2 on a bottom one.
    """
    rim = _radial(*_ring(segments)) + [0.0, y, 0.0]
    positions = np.concatenate([[[0.0, y, 0.0]], rim])
    normals = np.tile([0.0, 1.0 if up else -1.0, 0.0], (segments + 1, 1))
    z_sign = -1.0 if up else 1.0
    texcoords = np.stack(
        [(positions[:, 0] + 1.0) / 2.0, (1.0 + z_sign * positions[:, 2]) / 2.0], axis=1
    )
    i = np.arange(segments)
    j = (i + 1) % segments
    center = np.full(segments, first)
    # The rim turns counter-clockwise seen from above.
    if up:
        triangles = np.stack([center, first + 1 + i, first + 1 + j], axis=1)
    else:
        triangles = np.stack([center, first + 1 + j, first + 1 + i], axis=1)
    return positions, normals, texcoords, triangles


def _cylinder(segments: int) -> MeshData:
    """Side: u = longitude / 2 pi (the columns at u = 0 and u = 1 both on the seam),
    v = (y + 1) / 2; planar caps (see :func:`_cap`)."""
    n = segments
    c, s, u = _seam_ring(n)
    radial = _radial(c, s)
    bottom = radial - [0.0, 1.0, 0.0]
    top = radial + [0.0, 1.0, 0.0]
    side_uv = np.concatenate(
        [np.stack([u, np.zeros(n + 1)], axis=1), np.stack([u, np.ones(n + 1)], axis=1)]
    )
    # Quads counter-clockwise in (u, v), which runs right and up seen from outside.
    k = np.arange(n)
    b0, b1, t0, t1 = k, k + 1, n + 1 + k, n + 2 + k
    side = np.concatenate([np.stack([b0, b1, t1], axis=1), np.stack([b0, t1, t0], axis=1)])
    top_pos, top_nrm, top_uv, top_tri = _cap(n, 1.0, True, 2 * (n + 1))
    bot_pos, bot_nrm, bot_uv, bot_tri = _cap(n, -1.0, False, 3 * (n + 1))
    positions = np.concatenate([bottom, top, top_pos, bot_pos])
    normals = np.concatenate([radial, radial, top_nrm, bot_nrm])
    texcoords = np.concatenate([side_uv, top_uv, bot_uv])
    return _make(positions, normals, texcoords, np.concatenate([side, top_tri, bot_tri]))


def _cone(segments: int) -> MeshData:
    """Side: u = longitude / 2 pi (the columns at u = 0 and u = 1 both on the seam),
    v = (y + 1) / 2, with the apex vertex of each segment at its middle u; a planar bottom cap
    (see :func:`_cap`)."""
    # Height 2, base radius 1: the side normal is (2 radial + Y) / sqrt(5).
    n = segments
    c, s, u = _seam_ring(n)
    radial = _radial(c, s)
    base = radial - [0.0, 1.0, 0.0]
    base_normals = 2.0 * radial + [0.0, 1.0, 0.0]
    apex = np.tile([0.0, 1.0, 0.0], (n, 1))
    apex_normals = 2.0 * _radial(*_ring(n, 0.5)) + [0.0, 1.0, 0.0]
    side_uv = np.concatenate(
        [np.stack([u, np.zeros(n + 1)], axis=1), np.stack([u[:n] + 0.5 / n, np.ones(n)], axis=1)]
    )
    k = np.arange(n)
    side = np.stack([k, k + 1, n + 1 + k], axis=1)  # counter-clockwise in (u, v)
    cap_pos, cap_nrm, cap_uv, cap_tri = _cap(n, -1.0, False, 2 * n + 1)
    positions = np.concatenate([base, apex, cap_pos])
    normals = np.concatenate([base_normals, apex_normals, cap_nrm])
    texcoords = np.concatenate([side_uv, cap_uv])
    return _make(positions, normals, texcoords, np.concatenate([side, cap_tri]))


def _torus(segments: int) -> MeshData:
    """u = longitude / 2 pi around the major circle, v = angle / 2 pi around the minor circle
    from the outer equator over the top (v = 1/4) to the inner equator (v = 1/2); an
    (n + 1) x (m + 1) grid whose last row and column repeat the first (the seams)."""
    n, m = segments, max(8, segments // 2)
    cu, su, u = _seam_ring(n)
    cv, sv, v = _seam_ring(m)
    radial = _radial(cu, su)[:, None, :]  # (n + 1, 1, 3)
    up = np.array([0.0, 1.0, 0.0])
    normals = cv[None, :, None] * radial + sv[None, :, None] * up  # (n + 1, m + 1, 3)
    positions = TORUS_MAJOR_RADIUS * radial + TORUS_MINOR_RADIUS * normals
    texcoords = np.stack(np.broadcast_arrays(u[:, None], v[None, :]), axis=-1)
    i = np.arange(n)[:, None]
    j = np.arange(m)[None, :]
    a = i * (m + 1) + j
    b = a + (m + 1)
    # Counter-clockwise in (u, v): on the outer equator u runs right and v up, seen from
    # outside.
    triangles = np.stack([a, b, b + 1, a, b + 1, a + 1], axis=-1)
    return _make(
        positions.reshape(-1, 3), normals.reshape(-1, 3), texcoords.reshape(-1, 2), triangles
    )


def _check_tessellation(kind: str, tessellation: int | None) -> int | None:
    if kind not in DEFAULT_TESSELLATION:
        if tessellation is not None:
            raise MeshError(f"{kind} mesh takes no tessellation (use None), got {tessellation!r}")
        return None
    if tessellation is None:
        return DEFAULT_TESSELLATION[kind]
    if kind == "sphere":
        low, high, what = 0, SPHERE_MAX_LEVEL, "subdivision level"
    else:
        low, high, what = MIN_SEGMENTS, MAX_SEGMENTS, "segment count"
    valid = (
        isinstance(tessellation, int | np.integer)
        and not isinstance(tessellation, bool)
        and low <= int(tessellation) <= high
    )
    if not valid:
        raise MeshError(
            f"{kind} tessellation must be an integer {what} from {low} to {high}, "
            f"got {tessellation!r}"
        )
    return int(tessellation)


# Bytes a mesh keeps per vertex and per triangle: its CPU arrays (position, normal, UV;
# three uint32 indices) and the GPU's copy (VERTEX_DTYPE; the indices again).
_CPU_VERTEX_BYTES = 32
_TRIANGLE_BYTES = 12
# The peak a built-in mesh's builder passes through (float64 temporaries, seam copies, the
# finished arrays), per byte of its finished CPU arrays: measured at the highest
# tessellations (README, "Memory budget"), rounded up; tests/test_budget.py holds the
# estimate above the measured peak.
_BUILD_PEAK = {"sphere": 10.0, "cylinder": 10.0, "cone": 10.0, "torus": 4.5, "box": 1.0,
               "plane": 1.0}
# Loading an OBJ through trimesh peaks at 10-14x the file's size (measured on 40 and 110 MB
# files with and without normals and texture coordinates).
OBJ_BUILD_PEAK = 16


def builtin_counts(kind: str, level: int | None) -> tuple[int, int]:
    """Upper bounds of the vertices and the triangles of a built-in mesh, from its
    builder's formulas (the sphere's seam copies bounded by 4 * 2^level + 16)."""
    if kind == "sphere":
        assert level is not None
        return 10 * 4**level + 4 * 2**level + 16, 20 * 4**level
    if kind == "cylinder":
        assert level is not None
        return 4 * level + 4, 4 * level
    if kind == "cone":
        assert level is not None
        return 3 * level + 2, 2 * level
    if kind == "torus":
        assert level is not None
        minor = max(8, level // 2)
        return (level + 1) * (minor + 1), 2 * level * minor
    return (24, 12) if kind == "box" else (4, 2)


def mesh_bytes(vertices: int, triangles: int) -> int:
    """What a mesh keeps: its CPU arrays and the GPU's copy of them."""
    return (vertices * (_CPU_VERTEX_BYTES + VERTEX_DTYPE.itemsize)
            + triangles * 2 * _TRIANGLE_BYTES)


def builtin_mesh(kind: str, tessellation: int | None = None) -> MeshData:
    """Build one of :data:`BUILTIN_MESHES`, its memory reserved first on the active
    budget (wgshlb.budget).

    ``tessellation`` is the icosphere subdivision level for ``sphere`` (0..8) and the number
    of segments around for ``cylinder``, ``cone`` and ``torus`` (3..4096); ``None`` picks
    :data:`DEFAULT_TESSELLATION`. ``box`` and ``plane`` take no tessellation.
    """
    if kind not in BUILTIN_MESHES:
        raise MeshError(f"unknown mesh kind {kind!r}, expected one of: {', '.join(BUILTIN_MESHES)}")
    level = _check_tessellation(kind, tessellation)
    vertices, triangles = builtin_counts(kind, level)
    arrays = vertices * _CPU_VERTEX_BYTES + triangles * _TRIANGLE_BYTES
    name = f"mesh {kind}" if level is None else f"mesh {kind}:{level}"
    try:
        budget.reserve(("mesh", kind, level), name, mesh_bytes(vertices, triangles),
                       int((_BUILD_PEAK[kind] - 1) * arrays))
    except budget.BudgetError as error:
        raise MeshError(str(error)) from None
    if kind == "box":
        return _box()
    if kind == "plane":
        return _plane()
    assert level is not None
    if kind == "sphere":
        return _sphere(level)
    if kind == "cylinder":
        return _cylinder(level)
    if kind == "cone":
        return _cone(level)
    return _torus(level)


# --------------------------------------------------------------------------- OBJ


# Faces that meet at more than this angle keep a hard edge between them in an OBJ's
# computed normals (Unity's default smoothing angle: a cube stays a cube, a 12-sided
# cylinder's sides, 30 degrees apart, are smooth).
CREASE_DEGREES = 60.0
# A position shared by more corners than this (a fine fan's pole) is smoothed as a whole:
# the crease test compares every pair of its corners.
_MAX_FAN = 256


def _corner_normals(positions: F64, faces: I64) -> F64:
    """(T * 3, 3) a normal per face corner, not yet normalized: the angle-weighted sum (the
    weighting trimesh uses) of the normals of the faces at the corner's position within
    CREASE_DEGREES of its own face's. Vertices are welded by position first, so that those
    split only for texture coordinates (a UV seam) get the same normal.

    Computed here rather than through ``trimesh.Trimesh.vertex_normals``, which needs scipy
    (trimesh < 5) or logs a traceback without it before falling back (trimesh 5.2).
    """
    tri = positions[faces]  # (F, 3, 3)
    face_normals = _normalize(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    weights = np.empty(faces.shape, dtype=np.float64)
    for corner in range(3):
        e1 = tri[:, (corner + 1) % 3] - tri[:, corner]
        e2 = tri[:, (corner + 2) % 3] - tri[:, corner]
        cross = np.linalg.norm(np.cross(e1, e2), axis=1)
        weights[:, corner] = np.arctan2(cross, np.einsum("ij,ij->i", e1, e2))
    _, welded = np.unique(positions + 0.0, axis=0, return_inverse=True)  # -0.0 is 0.0
    place = welded.reshape(-1)[faces.reshape(-1)]  # each corner's welded position
    corner_normals = np.repeat(face_normals, 3, axis=0)
    contrib = weights.reshape(-1, 1) * corner_normals
    order = np.argsort(place, kind="stable")
    place, normal, part = place[order], corner_normals[order], contrib[order]
    summed = part.copy()
    fan = np.bincount(place)[place]
    limit = math.cos(math.radians(CREASE_DEGREES))
    # Corner i and corner i + step of one position, for every step its fan spans.
    for step in range(1, min(int(fan.max(initial=0)), _MAX_FAN + 1)):
        first = np.flatnonzero(place[:-step] == place[step:])
        if not len(first):
            break
        second = first + step
        close = np.einsum("ij,ij->i", normal[first], normal[second]) >= limit
        first, second = first[close], second[close]
        summed[first] += part[second]
        summed[second] += part[first]
    large = fan > _MAX_FAN
    if large.any():
        whole = np.stack([np.bincount(place, weights=part[:, k]) for k in range(3)], axis=1)
        summed[large] = whole[place[large]]
    result = np.empty_like(summed)
    result[order] = summed
    return result


def _one_line(error: BaseException) -> str:
    text = re.sub(r"\s+", " ", str(error)).strip() or type(error).__name__
    return text if len(text) <= 200 else text[:197] + "..."


def _decode(data: bytes) -> str:
    if b"\x00" in data:
        raise ValueError("it is a binary file, not OBJ text")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        # OBJ is ASCII apart from comments and names; accept legacy 8-bit encodings.
        return data.decode("latin-1")


# A face's index 0 (of a vertex, texture coordinate or normal): OBJ counts from 1, and
# trimesh would quietly take the last one instead.
_ZERO_INDEX = re.compile(r"^[ \t]*f[ \t](?:[^\n#]*[ \t/])?(?P<index>[-+]?0+)(?=[/ \t\r#]|$)",
                         re.MULTILINE)

#: One object of an OBJ file: positions, faces, the file's normals, its texture coordinates.
_Part = tuple[F64, I64, F64 | None, F64 | None]


def _trimesh_parts(trimesh: ModuleType, text: str) -> list[_Part]:
    """Parse OBJ text with trimesh: (positions, faces, file normals or None, file texture
    coordinates or None) per part.

    With ``process=False`` trimesh already splits a vertex whose faces give it different
    texture coordinates (or normals), so both are per vertex here.
    """
    loaded = trimesh.load(
        io.BytesIO(text.encode("utf-8")),
        file_type="obj",
        process=False,
        skip_materials=True,
    )
    # `trimesh.load(..., force="mesh")` would concatenate via copies that drop the vertex
    # normals read from the file, so walk the scene (or the single mesh) ourselves.
    parts: list[_Part] = []
    if isinstance(loaded, trimesh.Trimesh):
        items = [(np.eye(4), loaded)]
    elif isinstance(loaded, trimesh.Scene):
        items = []
        for node in loaded.graph.nodes_geometry:
            transform, name = loaded.graph[node]
            items.append((np.asarray(transform, dtype=np.float64), loaded.geometry[name]))
    else:
        items = []
    for transform, mesh in items:
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            continue
        file_normals = None
        # trimesh keeps normals read from the file in its cache (its own OBJ exporter
        # tests for them the same way); otherwise `vertex_normals` would be computed.
        if "vertex_normals" in mesh._cache:
            file_normals = np.array(mesh.vertex_normals, dtype=np.float64)
        positions = np.array(mesh.vertices, dtype=np.float64)
        faces = np.array(mesh.faces, dtype=np.int64)
        if not np.allclose(transform, np.eye(4)):
            positions = positions @ transform[:3, :3].T + transform[:3, 3]
            if file_normals is not None:
                file_normals = file_normals @ np.linalg.inv(transform[:3, :3])
        if file_normals is not None and file_normals.shape != positions.shape:
            file_normals = None
        # trimesh keeps `vt` only when every face of the part refers to one (it drops them
        # all otherwise), and `uv` is missing or None without them.
        uv = getattr(mesh.visual, "uv", None)
        file_uv = None if uv is None else np.array(uv, dtype=np.float64)
        if file_uv is not None and file_uv.shape != (positions.shape[0], 2):
            file_uv = None
        parts.append((positions, faces, file_normals, file_uv))
    return parts


class _ObjFailure:
    """MeshError messages about one OBJ file: `cannot read OBJ file PATH[:LINE:COL]: ...`."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __call__(self, reason: str, where: str = "") -> MeshError:
        return MeshError(f"cannot read OBJ file {self.path}{where}: {reason}")


def _obj_text(path: Path, fail: _ObjFailure) -> str:
    """The file's text (ReadError when it cannot be read); a face index 0 refused at its
    line and column."""
    data = files.read_input(path, files.OBJ_LIMIT)
    try:
        text = _decode(data)
    except ValueError as error:
        raise fail(str(error)) from error
    zero = _ZERO_INDEX.search(text)
    if zero is not None:
        line = text.count("\n", 0, zero.start()) + 1
        col = zero.start("index") - (text.rfind("\n", 0, zero.start()) + 1) + 1
        raise fail(f"face index {zero['index']}: OBJ indices start at 1 (or count back "
                   f"from -1)", f":{line}:{col}")
    return text


def _checked_part(part: _Part, fail: _ObjFailure) -> None:
    """Refuse a part's faces out of range and numbers that are not finite float32s, before
    any arithmetic on them (an inf or NaN would make numpy warn)."""
    positions, faces, _, file_uv = part
    if faces.min() < 0 or faces.max() >= positions.shape[0]:
        raise fail("a face refers to a vertex that does not exist")
    for values, what in ((positions, "vertex positions"), (file_uv, "texture coordinates")):
        if values is None:
            continue
        if not np.isfinite(values).all():
            raise fail(f"it has non-finite {what}")
        if np.abs(values).max() > np.finfo(np.float32).max:
            raise fail(f"its {what} do not fit in float32")


def _smoothed(part: _Part) -> tuple[F64, F64, F64 | None, I64]:
    """A part's positions, normals, texture coordinates and faces: the file's normals where
    usable, else _corner_normals; a vertex whose corners get different normals (at a
    crease) is split into one vertex per normal."""
    positions, faces, file_normals, file_uv = part
    corners = faces.reshape(-1)
    normals = _corner_normals(positions, faces)
    if file_normals is not None:
        # Finite and within float32 before the length is taken: squaring a larger
        # component would overflow (and make numpy warn).
        usable = np.isfinite(file_normals).all(axis=1) & (
            np.abs(file_normals).max(axis=1) <= np.finfo(np.float32).max
        )
        stored = np.where(usable[:, None], file_normals, 0.0)
        usable &= np.linalg.norm(stored, axis=1) > 1e-12
        normals = np.where(usable[corners, None], stored[corners], normals)
    # One vertex per (vertex, normal) its corners have: unused vertices go too. The
    # normals as stored (unit, float32), so that sums apart by rounding alone are one.
    normals = _normalize(normals).astype(np.float32).astype(np.float64)
    keys = np.concatenate([corners[:, None].astype(np.float64), normals], axis=1)
    unique, remap = np.unique(keys, axis=0, return_inverse=True)
    source = unique[:, 0].astype(np.int64)
    return (positions[source], unique[:, 1:], None if file_uv is None else file_uv[source],
            remap.reshape(-1, 3))


def _merged(parts: list[_Part], fail: _ObjFailure) -> tuple[F64, F64, F64, I64, int]:
    """The parts as one mesh's positions, normals, texture coordinates and faces, and the
    count of triangles in parts without texture coordinates (given 0)."""
    merged: list[tuple[F64, F64, F64, I64]] = []
    offset = 0
    untextured = 0
    for part in parts:
        _checked_part(part, fail)
        positions, normals, file_uv, faces = _smoothed(part)
        if file_uv is None:
            file_uv = np.zeros((positions.shape[0], 2))
            untextured += faces.shape[0]
        merged.append((positions, normals, file_uv, faces + offset))
        offset += positions.shape[0]
    positions, normals, texcoords, faces = (np.concatenate(column)
                                            for column in zip(*merged, strict=True))
    return positions, normals, texcoords, faces, untextured


def _uv_warnings(path: Path, text: str, untextured: int, triangles: int) -> tuple[str, ...]:
    if not untextured:
        return ()
    if not re.search(r"^\s*vt\s", text, re.MULTILINE):
        return (f"OBJ file {path} has no texture coordinates (vt); they are all 0",)
    # trimesh reads the `vt` of a group of faces (those of one `usemtl` material, all of
    # them in a file without) only if every face refers to existing ones.
    return (f"OBJ file {path} has no usable texture coordinates (vt) on {untextured} of its "
            f"{triangles} triangles, as a group of faces gets them only if each of its "
            "faces refers to existing ones; they are 0 there",)


def load_obj(path: str | os.PathLike[str]) -> MeshData:
    """Load a Wavefront OBJ file (all its objects merged) as one triangle mesh.

    Polygons are triangulated, vertex normals from the file are used where present (and
    normalized), otherwise angle-weighted normals are computed over the faces at each
    position, split where faces meet at over CREASE_DEGREES (_corner_normals). Texture coordinates
    (``vt``) are kept as the file gives them; faces without them get (0, 0), and a warning
    in :attr:`MeshData.warnings` says so. Vertices that no face uses are dropped.
    Raises :class:`MeshError` for a missing, unreadable or empty file, one that is not a
    regular file, one over ``files.OBJ_LIMIT`` bytes, non-finite numbers, or a face index
    0 (at its line and column); its memory is reserved first on the active budget.
    """
    path = Path(path)
    fail = _ObjFailure(path)
    try:
        key = ("mesh", "obj", os.path.realpath(path), os.stat(path).st_size)
    except (OSError, ValueError):
        key = ("mesh", "obj", str(path), 0)  # read_input says why it cannot be read
    size = key[3]
    try:
        budget.reserve(key, f"OBJ file {path}", size, (OBJ_BUILD_PEAK - 1) * size)
        text = _obj_text(path, fail)
    except budget.BudgetError as error:
        raise fail(str(error)) from None
    except files.ReadError as error:
        raise fail(error.reason) from None
    try:
        import trimesh  # deferred: only OBJ loading needs it
    except ImportError as error:
        raise fail("the trimesh package is not installed") from error
    try:
        parts = _trimesh_parts(trimesh, text)
    except Exception as error:  # trimesh raises many kinds; none may escape
        raise fail(f"malformed OBJ data ({_one_line(error)})") from error
    if not parts:
        raise fail("it contains no triangles")
    # Vertices that no face uses are dropped on the way (_smoothed).
    positions, normals, texcoords, faces, untextured = _merged(parts, fail)
    warnings = _uv_warnings(path, text, untextured, faces.shape[0])
    normals = _normalize(normals)
    # A vertex touched only by degenerate triangles has no direction; give it +Y.
    normals[np.linalg.norm(normals, axis=1) == 0.0] = (0.0, 1.0, 0.0)
    mesh = _make(positions, normals, texcoords, faces, warnings)
    budget.settle(key, mesh_bytes(mesh.vertex_count, faces.shape[0]))
    return mesh
