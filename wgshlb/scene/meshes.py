"""Triangle meshes for the renderer: built-in primitives and OBJ loading.

Everything is in object space with Y up. Triangles are wound counter-clockwise when seen
from outside (right-handed cross product ``(p1 - p0) x (p2 - p0)`` points outward).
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

from wgshlb import files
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
    """

    positions: np.ndarray  # (N, 3) float32
    normals: np.ndarray  # (N, 3) float32, unit length
    indices: np.ndarray  # (M,) uint32, triangle list, CCW seen from outside
    center: np.ndarray  # (3,) float64 bounding-sphere center (object space)
    radius: float  # bounding-sphere radius: every position lies within it

    def __post_init__(self) -> None:
        positions = np.ascontiguousarray(self.positions, dtype=np.float32)
        normals = np.ascontiguousarray(self.normals, dtype=np.float32)
        indices = np.ascontiguousarray(self.indices, dtype=np.uint32).reshape(-1)
        center = np.ascontiguousarray(self.center, dtype=np.float64)
        if positions.ndim != 2 or positions.shape[1] != 3:
            raise MeshError(f"mesh positions must have shape (N, 3), got {positions.shape}")
        if normals.shape != positions.shape:
            raise MeshError(
                f"mesh normals must have the shape of the positions {positions.shape}, "
                f"got {normals.shape}"
            )
        if indices.size % 3:
            raise MeshError(f"mesh index count must be a multiple of 3, got {indices.size}")
        if indices.size and int(indices.max()) >= positions.shape[0]:
            raise MeshError(
                f"mesh index {int(indices.max())} is out of range for {positions.shape[0]} vertices"
            )
        if center.shape != (3,):
            raise MeshError(f"mesh center must have shape (3,), got {center.shape}")
        for array in (positions, normals, indices, center):
            array.setflags(write=False)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "normals", normals)
        object.__setattr__(self, "indices", indices)
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "radius", float(self.radius))

    @property
    def vertex_count(self) -> int:
        return int(self.positions.shape[0])

    def vertices(self) -> np.ndarray:
        """The interleaved vertex buffer (:data:`VERTEX_DTYPE`), color opaque white."""
        out = np.empty(self.vertex_count, dtype=VERTEX_DTYPE)
        out["position"] = self.positions
        out["normal"] = self.normals
        out["color"] = 1.0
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


def _make(positions: F64, normals: F64, triangles: npt.ArrayLike) -> MeshData:
    pos32 = np.asarray(positions, dtype=np.float32)
    nrm32 = _normalize(np.asarray(normals, dtype=np.float64)).astype(np.float32)
    center, radius = _bounding_sphere(pos32)
    return MeshData(
        positions=pos32,
        normals=nrm32,
        indices=np.asarray(triangles, dtype=np.uint32).reshape(-1),
        center=center,
        radius=radius,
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


def _sphere(level: int) -> MeshData:
    vertices, faces = _icosahedron()
    for _ in range(level):
        vertices, faces = _subdivide(vertices, faces)
    return _make(vertices, vertices, faces)


def _box() -> MeshData:
    # (normal, u, v) with u x v = normal; each face spans normal + s*u + t*v.
    frames = np.array(
        [
            [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
            [[-1, 0, 0], [0, 0, 1], [0, 1, 0]],
            [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
            [[0, -1, 0], [1, 0, 0], [0, 0, 1]],
            [[0, 0, 1], [1, 0, 0], [0, 1, 0]],
            [[0, 0, -1], [0, 1, 0], [1, 0, 0]],
        ],
        dtype=np.float64,
    )
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
    n, u, v = frames[:, None, 0], frames[:, None, 1], frames[:, None, 2]
    positions = n + corners[None, :, 0:1] * u + corners[None, :, 1:2] * v
    normals = np.broadcast_to(n, positions.shape)
    base = 4 * np.arange(6)[:, None]
    triangles = base + np.array([0, 1, 2, 0, 2, 3])[None, :]
    return _make(positions.reshape(-1, 3), normals.reshape(-1, 3), triangles)


def _plane() -> MeshData:
    # Corners walk +Z then +X; (+Z) x (+X) = +Y, so both triangles face up.
    positions = np.array([[-1, 0, -1], [-1, 0, 1], [1, 0, 1], [1, 0, -1]], dtype=np.float64)
    normals = np.tile([0.0, 1.0, 0.0], (4, 1))
    return _make(positions, normals, [0, 1, 2, 0, 2, 3])


def _ring(segments: int, offset: float = 0.0) -> tuple[F64, F64]:
    angle = 2.0 * np.pi * (np.arange(segments) + offset) / segments
    return np.cos(angle), np.sin(angle)


def _cap(segments: int, y: float, up: bool, first: int) -> tuple[F64, F64, I64]:
    """A flat disc of radius 1 at height ``y``: center vertex, then the rim."""
    c, s = _ring(segments)
    rim = np.stack([c, np.full(segments, y), s], axis=1)
    positions = np.concatenate([[[0.0, y, 0.0]], rim])
    normals = np.tile([0.0, 1.0 if up else -1.0, 0.0], (segments + 1, 1))
    i = np.arange(segments)
    j = (i + 1) % segments
    center = np.full(segments, first)
    if up:
        triangles = np.stack([center, first + 1 + j, first + 1 + i], axis=1)
    else:
        triangles = np.stack([center, first + 1 + i, first + 1 + j], axis=1)
    return positions, normals, triangles


def _cylinder(segments: int) -> MeshData:
    n = segments
    c, s = _ring(n)
    zeros = np.zeros(n)
    radial = np.stack([c, zeros, s], axis=1)
    bottom = np.stack([c, -np.ones(n), s], axis=1)
    top = np.stack([c, np.ones(n), s], axis=1)
    i = np.arange(n)
    j = (i + 1) % n
    side = np.concatenate([np.stack([i, n + i, j], axis=1), np.stack([j, n + i, n + j], axis=1)])
    top_pos, top_nrm, top_tri = _cap(n, 1.0, True, 2 * n)
    bot_pos, bot_nrm, bot_tri = _cap(n, -1.0, False, 3 * n + 1)
    positions = np.concatenate([bottom, top, top_pos, bot_pos])
    normals = np.concatenate([radial, radial, top_nrm, bot_nrm])
    return _make(positions, normals, np.concatenate([side, top_tri, bot_tri]))


def _cone(segments: int) -> MeshData:
    # Height 2, base radius 1: the side normal is (2 cos, 1, 2 sin) / sqrt(5).
    n = segments
    c, s = _ring(n)
    base = np.stack([c, -np.ones(n), s], axis=1)
    base_normals = np.stack([2.0 * c, np.ones(n), 2.0 * s], axis=1)
    mc, ms = _ring(n, 0.5)
    apex = np.tile([0.0, 1.0, 0.0], (n, 1))
    apex_normals = np.stack([2.0 * mc, np.ones(n), 2.0 * ms], axis=1)
    i = np.arange(n)
    j = (i + 1) % n
    side = np.stack([i, n + i, j], axis=1)
    cap_pos, cap_nrm, cap_tri = _cap(n, -1.0, False, 2 * n)
    positions = np.concatenate([base, apex, cap_pos])
    normals = np.concatenate([base_normals, apex_normals, cap_nrm])
    return _make(positions, normals, np.concatenate([side, cap_tri]))


def _torus(segments: int) -> MeshData:
    n, m = segments, max(8, segments // 2)
    cu, su = _ring(n)
    cv, sv = _ring(m)
    radial = np.stack([cu, np.zeros(n), su], axis=1)[:, None, :]  # (n, 1, 3)
    up = np.array([0.0, 1.0, 0.0])
    normals = cv[None, :, None] * radial + sv[None, :, None] * up  # (n, m, 3)
    positions = TORUS_MAJOR_RADIUS * radial + TORUS_MINOR_RADIUS * normals
    i = np.arange(n)[:, None]
    j = np.arange(m)[None, :]
    a = i * m + j
    b = ((i + 1) % n) * m + j
    c = ((i + 1) % n) * m + (j + 1) % m
    d = i * m + (j + 1) % m
    triangles = np.stack([a, d, c, a, c, b], axis=-1)
    return _make(positions.reshape(-1, 3), normals.reshape(-1, 3), triangles)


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


def builtin_mesh(kind: str, tessellation: int | None = None) -> MeshData:
    """Build one of :data:`BUILTIN_MESHES`.

    ``tessellation`` is the icosphere subdivision level for ``sphere`` (0..8) and the number
    of segments around for ``cylinder``, ``cone`` and ``torus`` (3..4096); ``None`` picks
    :data:`DEFAULT_TESSELLATION`. ``box`` and ``plane`` take no tessellation.
    """
    if kind not in BUILTIN_MESHES:
        raise MeshError(f"unknown mesh kind {kind!r}, expected one of: {', '.join(BUILTIN_MESHES)}")
    level = _check_tessellation(kind, tessellation)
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


def _smooth_normals(positions: F64, faces: I64) -> F64:
    """Angle-weighted vertex normals (the weighting trimesh uses), not yet normalized.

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
    flat = faces.reshape(-1)
    contrib = (weights[:, :, None] * face_normals[:, None, :]).reshape(-1, 3)
    count = positions.shape[0]
    return np.stack(
        [np.bincount(flat, weights=contrib[:, k], minlength=count) for k in range(3)], axis=1
    )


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


def _trimesh_parts(trimesh: ModuleType, text: str) -> list[tuple[F64, I64, F64 | None]]:
    """Parse OBJ text with trimesh: (positions, faces, file normals or None) per part."""
    loaded = trimesh.load(
        io.BytesIO(text.encode("utf-8")),
        file_type="obj",
        process=False,
        skip_materials=True,
    )
    # `trimesh.load(..., force="mesh")` would concatenate via copies that drop the vertex
    # normals read from the file, so walk the scene (or the single mesh) ourselves.
    parts: list[tuple[F64, I64, F64 | None]] = []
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
        parts.append((positions, faces, file_normals))
    return parts


def load_obj(path: str | os.PathLike[str]) -> MeshData:
    """Load a Wavefront OBJ file (all its objects merged) as one triangle mesh.

    Polygons are triangulated, vertex normals from the file are used where present (and
    normalized), otherwise smooth angle-weighted normals are computed. Vertices that no face
    uses are dropped. Raises :class:`MeshError` for a missing, unreadable or empty file, one
    that is not a regular file, or one over ``files.OBJ_LIMIT`` bytes.
    """
    path = Path(path)

    def fail(reason: str) -> MeshError:
        return MeshError(f"cannot read OBJ file {path}: {reason}")

    try:
        data = files.read_input(path, files.OBJ_LIMIT)
    except files.ReadError as error:
        raise fail(error.reason) from None
    try:
        text = _decode(data)
    except ValueError as error:
        raise fail(str(error)) from error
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

    positions_list: list[F64] = []
    normals_list: list[F64] = []
    faces_list: list[I64] = []
    offset = 0
    for positions, faces, file_normals in parts:
        computed = _smooth_normals(positions, faces)
        if file_normals is None:
            normals = computed
        else:
            usable = np.isfinite(file_normals).all(axis=1) & (
                np.linalg.norm(file_normals, axis=1) > 1e-12
            )
            normals = np.where(usable[:, None], file_normals, computed)
        positions_list.append(positions)
        normals_list.append(normals)
        faces_list.append(faces + offset)
        offset += positions.shape[0]
    positions = np.concatenate(positions_list)
    normals = np.concatenate(normals_list)
    faces = np.concatenate(faces_list)

    if faces.min() < 0 or faces.max() >= positions.shape[0]:
        raise fail("a face refers to a vertex that does not exist")
    if not np.isfinite(positions).all():
        raise fail("it has non-finite vertex positions")
    if np.abs(positions).max() > np.finfo(np.float32).max:
        raise fail("its vertex positions do not fit in float32")

    # Drop vertices that no face uses.
    used, remap = np.unique(faces.reshape(-1), return_inverse=True)
    positions, normals = positions[used], normals[used]
    faces = remap.reshape(-1, 3)

    normals = _normalize(normals)
    # A vertex touched only by degenerate triangles has no direction; give it +Y.
    normals[np.linalg.norm(normals, axis=1) == 0.0] = (0.0, 1.0, 0.0)
    return _make(positions, normals, faces)
