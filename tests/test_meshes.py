"""Meshes: built-in primitives (normals, winding, bounds, volume) and OBJ loading."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wgshlb.scene.meshes import (
    BUILTIN_MESHES,
    DEFAULT_TESSELLATION,
    VERTEX_DTYPE,
    MeshData,
    MeshError,
    builtin_mesh,
    load_obj,
)

DATA = Path(__file__).parent / "data"

CASES = [
    ("sphere", 0),
    ("sphere", 2),
    ("sphere", None),
    ("box", None),
    ("plane", None),
    ("cylinder", 3),
    ("cylinder", 32),
    ("cylinder", 64),
    ("cone", 3),
    ("cone", 32),
    ("cone", 64),
    ("torus", 3),
    ("torus", 32),
    ("torus", 64),
]
CLOSED = [case for case in CASES if case[0] != "plane"]


def case_id(case: tuple[str, int | None]) -> str:
    return f"{case[0]}-{case[1]}"


def triangles(mesh: MeshData) -> np.ndarray:
    """(M, 3, 3) float64 corner positions."""
    return mesh.positions.astype(np.float64)[mesh.indices.reshape(-1, 3)]


def signed_volume(mesh: MeshData) -> float:
    tri = triangles(mesh)
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


# --------------------------------------------------------------------------- builtins


@pytest.mark.parametrize("case", CASES, ids=case_id)
def test_builtin_arrays_have_documented_types(case: tuple[str, int | None]) -> None:
    mesh = builtin_mesh(*case)
    n = mesh.positions.shape[0]
    assert mesh.positions.dtype == np.float32 and mesh.positions.shape == (n, 3)
    assert mesh.normals.dtype == np.float32 and mesh.normals.shape == (n, 3)
    assert mesh.indices.dtype == np.uint32 and mesh.indices.ndim == 1
    assert mesh.indices.size % 3 == 0 and mesh.indices.size > 0
    assert int(mesh.indices.max()) < n
    assert mesh.center.dtype == np.float64 and mesh.center.shape == (3,)
    assert isinstance(mesh.radius, float)
    # every vertex is used by some triangle
    assert np.unique(mesh.indices).size == n


@pytest.mark.parametrize("case", CASES, ids=case_id)
def test_builtin_normals_are_unit_length(case: tuple[str, int | None]) -> None:
    mesh = builtin_mesh(*case)
    lengths = np.linalg.norm(mesh.normals.astype(np.float64), axis=1)
    np.testing.assert_allclose(lengths, 1.0, atol=1e-5)


@pytest.mark.parametrize("case", CASES, ids=case_id)
def test_builtin_winding_is_ccw_from_outside(case: tuple[str, int | None]) -> None:
    mesh = builtin_mesh(*case)
    tri = triangles(mesh)
    face = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert (np.linalg.norm(face, axis=1) > 0).all(), "degenerate triangle"
    average = mesh.normals.astype(np.float64)[mesh.indices.reshape(-1, 3)].mean(axis=1)
    dots = np.einsum("ij,ij->i", face, average)
    assert (dots > 0).all(), f"{int((dots <= 0).sum())} triangles wound inward"


@pytest.mark.parametrize("case", CASES, ids=case_id)
def test_builtin_positions_lie_in_bounding_sphere(case: tuple[str, int | None]) -> None:
    mesh = builtin_mesh(*case)
    distance = np.linalg.norm(mesh.positions.astype(np.float64) - mesh.center, axis=1)
    assert (distance <= mesh.radius + 1e-12).all()
    # and it is tight: some vertex touches it
    assert distance.max() == pytest.approx(mesh.radius)


@pytest.mark.parametrize("case", CLOSED, ids=case_id)
def test_closed_builtins_are_watertight_and_consistently_oriented(
    case: tuple[str, int | None],
) -> None:
    mesh = builtin_mesh(*case)
    # Weld positions (caps and box faces have their own vertices), then every directed edge
    # must appear exactly once, together with its reverse.
    _, weld = np.unique(np.round(mesh.positions, 5), axis=0, return_inverse=True)
    tri = weld.reshape(-1)[mesh.indices.reshape(-1, 3)]
    edges = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    directed = {tuple(edge) for edge in edges.tolist()}
    assert len(directed) == len(edges), "a directed edge is used twice"
    assert all((b, a) in directed for a, b in directed), "an edge has no opposite"


@pytest.mark.parametrize(
    ("kind", "tessellation", "expected", "rel"),
    [
        ("sphere", 5, 4.0 / 3.0 * math.pi, 0.01),
        ("box", None, 8.0, 1e-12),
        ("cylinder", 64, 2.0 * math.pi, 0.01),
        ("cone", 32, 2.0 * math.pi / 3.0, 0.01),
        ("cone", 64, 2.0 * math.pi / 3.0, 0.01),
        ("torus", 64, 2.0 * math.pi**2 * 1.0 * 0.25**2, 0.02),
    ],
)
def test_closed_builtins_have_analytic_volume(
    kind: str, tessellation: int | None, expected: float, rel: float
) -> None:
    assert signed_volume(builtin_mesh(kind, tessellation)) == pytest.approx(expected, rel=rel)


def test_plane_is_two_up_facing_triangles_in_xz() -> None:
    mesh = builtin_mesh("plane")
    assert mesh.positions.shape == (4, 3) and mesh.indices.size == 6
    np.testing.assert_array_equal(mesh.positions[:, 1], 0.0)
    np.testing.assert_array_equal(np.abs(mesh.positions[:, [0, 2]]), 1.0)
    np.testing.assert_array_equal(mesh.normals, np.tile([0, 1, 0], (4, 1)))
    tri = triangles(mesh)
    face = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    np.testing.assert_allclose(face / np.linalg.norm(face, axis=1)[:, None], [[0, 1, 0]] * 2)


def test_box_has_flat_faces() -> None:
    mesh = builtin_mesh("box")
    assert mesh.positions.shape == (24, 3) and mesh.indices.size == 36
    np.testing.assert_array_equal(np.abs(mesh.positions), 1.0)
    # each normal is an axis, and the vertex lies on that face
    assert (np.abs(mesh.normals).sum(axis=1) == 1.0).all()
    np.testing.assert_array_equal((mesh.positions * mesh.normals).sum(axis=1), 1.0)
    assert len({tuple(n) for n in mesh.normals.tolist()}) == 6


@pytest.mark.parametrize("level", range(0, 7))
def test_icosphere_counts_and_unit_positions(level: int) -> None:
    mesh = builtin_mesh("sphere", level)
    assert mesh.indices.size // 3 == 20 * 4**level
    assert mesh.positions.shape[0] == 10 * 4**level + 2  # shared vertices, no duplicates
    assert np.unique(mesh.positions, axis=0).shape[0] == mesh.positions.shape[0]
    radii = np.linalg.norm(mesh.positions.astype(np.float64), axis=1)
    np.testing.assert_allclose(radii, 1.0, atol=1e-6)
    np.testing.assert_allclose(mesh.normals, mesh.positions, atol=1e-6)  # normals = positions


def test_icosphere_level_7_triangle_count() -> None:
    mesh = builtin_mesh("sphere", 7)
    assert mesh.indices.size // 3 == 20 * 4**7


@pytest.mark.parametrize("segments", [3, 17, 32])
def test_cylinder_layout(segments: int) -> None:
    mesh = builtin_mesh("cylinder", segments)
    p, n = mesh.positions.astype(np.float64), mesh.normals.astype(np.float64)
    np.testing.assert_allclose(np.abs(p[:, 1]), 1.0)
    side = n[:, 1] == 0.0
    assert side.sum() == 2 * segments
    # radial side normals
    np.testing.assert_allclose(n[side], p[side] * [1, 0, 1], atol=1e-6)
    # caps: own vertices (rim plus center) with normal +-Y
    cap = ~side
    assert cap.sum() == 2 * (segments + 1)
    np.testing.assert_array_equal(n[cap][:, 1], np.sign(p[cap][:, 1]))
    assert mesh.indices.size // 3 == 4 * segments


@pytest.mark.parametrize("segments", [3, 17, 32])
def test_cone_normals_are_slanted_and_apex_has_one_vertex_per_segment(segments: int) -> None:
    mesh = builtin_mesh("cone", segments)
    p, n = mesh.positions.astype(np.float64), mesh.normals.astype(np.float64)
    apex = p[:, 1] == 1.0
    assert apex.sum() == segments
    np.testing.assert_allclose(p[apex], np.tile([0, 1, 0], (segments, 1)))
    # the side surface is x^2 + z^2 = ((1 - y) / 2)^2, whose gradient gives the normal
    side = n[:, 1] > 0.0
    assert side.sum() == 2 * segments
    expected_y = 1.0 / math.sqrt(5.0)
    np.testing.assert_allclose(n[side][:, 1], expected_y, atol=1e-6)
    rim = side & ~apex
    radial = p[rim] * [1, 0, 1]
    np.testing.assert_allclose(n[rim] * [1, 0, 1], radial * 2.0 * expected_y, atol=1e-6)
    # apex normals point along each segment's middle direction
    angles = np.sort(np.arctan2(n[apex][:, 2], n[apex][:, 0]) % (2 * math.pi))
    np.testing.assert_allclose(angles, (np.arange(segments) + 0.5) * 2 * math.pi / segments)
    base = n[:, 1] < 0.0
    np.testing.assert_array_equal(n[base], np.tile([0, -1, 0], (segments + 1, 1)))
    np.testing.assert_array_equal(p[base][:, 1], -1.0)


@pytest.mark.parametrize("segments", [3, 16, 40])
def test_torus_layout(segments: int) -> None:
    mesh = builtin_mesh("torus", segments)
    tube = max(8, segments // 2)
    assert mesh.positions.shape[0] == segments * tube
    assert mesh.indices.size // 3 == 2 * segments * tube
    p, n = mesh.positions.astype(np.float64), mesh.normals.astype(np.float64)
    ring = p * [1, 0, 1]
    ring = ring / np.linalg.norm(ring, axis=1)[:, None]
    # every vertex sits 0.25 from the major circle, its normal pointing away from it
    np.testing.assert_allclose(np.linalg.norm(p - ring, axis=1), 0.25, atol=1e-6)
    np.testing.assert_allclose(n, (p - ring) / 0.25, atol=1e-5)


def test_defaults_are_used_without_tessellation() -> None:
    assert set(DEFAULT_TESSELLATION) == {"sphere", "cylinder", "cone", "torus"}
    for kind, tessellation in DEFAULT_TESSELLATION.items():
        default, explicit = builtin_mesh(kind), builtin_mesh(kind, tessellation)
        np.testing.assert_array_equal(default.positions, explicit.positions)
        np.testing.assert_array_equal(default.indices, explicit.indices)
    assert builtin_mesh("sphere").indices.size // 3 == 20 * 4**4
    assert set(BUILTIN_MESHES) == {"sphere", "box", "plane", "cylinder", "cone", "torus"}


def test_vertices_interleave_with_white_color() -> None:
    mesh = builtin_mesh("cone", 8)
    vertices = mesh.vertices()
    assert vertices.dtype == VERTEX_DTYPE
    assert vertices.dtype == np.dtype(
        [("position", "<f4", 3), ("normal", "<f4", 3), ("color", "<f4", 4)]
    )
    assert vertices.dtype.itemsize == 40
    assert vertices.shape == (mesh.positions.shape[0],)
    assert vertices.nbytes == 40 * mesh.positions.shape[0]
    np.testing.assert_array_equal(vertices["position"], mesh.positions)
    np.testing.assert_array_equal(vertices["normal"], mesh.normals)
    np.testing.assert_array_equal(vertices["color"], 1.0)


def test_mesh_data_is_read_only() -> None:
    mesh = builtin_mesh("box")
    with pytest.raises(ValueError):
        mesh.positions[0, 0] = 5.0
    with pytest.raises(AttributeError):
        mesh.radius = 2.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("kind", "tessellation", "fragment"),
    [
        ("teapot", None, "sphere, box, plane, cylinder, cone, torus"),
        ("Sphere", None, "sphere, box, plane, cylinder, cone, torus"),
        ("sphere", -1, "from 0 to 8"),
        ("sphere", 9, "from 0 to 8"),
        ("sphere", 2.0, "from 0 to 8"),
        ("sphere", True, "from 0 to 8"),
        ("cylinder", 2, "from 3 to 4096"),
        ("cone", 0, "from 3 to 4096"),
        ("torus", 4097, "from 3 to 4096"),
        ("torus", -32, "from 3 to 4096"),
        ("box", 4, "takes no tessellation"),
        ("plane", 1, "takes no tessellation"),
    ],
)
def test_builtin_errors_name_valid_values(kind: str, tessellation: object, fragment: str) -> None:
    with pytest.raises(MeshError, match=fragment) as info:
        builtin_mesh(kind, tessellation)  # type: ignore[arg-type]
    assert isinstance(info.value, ValueError)
    assert "\n" not in str(info.value)


# --------------------------------------------------------------------------- OBJ


def outward_face_normals(mesh: MeshData) -> np.ndarray:
    tri = triangles(mesh)
    face = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return face / np.linalg.norm(face, axis=1)[:, None]


TETRA = {(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)}


def test_load_obj_uses_and_normalizes_file_normals() -> None:
    mesh = load_obj(DATA / "tetrahedron_normals.obj")
    assert {tuple(p) for p in mesh.positions.tolist()} == TETRA
    assert mesh.indices.size == 12
    by_position = {
        tuple(p): n for p, n in zip(mesh.positions.tolist(), mesh.normals.tolist(), strict=True)
    }
    s = 1.0 / math.sqrt(3.0)
    np.testing.assert_allclose(by_position[(0.0, 0.0, 0.0)], [-s, -s, -s], atol=1e-6)
    np.testing.assert_allclose(by_position[(1.0, 0.0, 0.0)], [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(by_position[(0.0, 1.0, 0.0)], [0, 1, 0], atol=1e-6)
    np.testing.assert_allclose(by_position[(0.0, 0.0, 1.0)], [0, 0, 1], atol=1e-6)


def test_load_obj_computes_smooth_normals_without_file_normals() -> None:
    mesh = load_obj(DATA / "tetrahedron.obj")
    assert {tuple(p) for p in mesh.positions.tolist()} == TETRA
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-6)
    s = 1.0 / math.sqrt(3.0)
    origin = mesh.positions.tolist().index([0.0, 0.0, 0.0])
    np.testing.assert_allclose(mesh.normals[origin], [-s, -s, -s], atol=1e-6)
    # smooth: each vertex normal leans toward every face around it
    faces = mesh.indices.reshape(-1, 3)
    face_normals = outward_face_normals(mesh)
    for vertex in range(4):
        around = face_normals[(faces == vertex).any(axis=1)]
        assert (around @ mesh.normals[vertex].astype(np.float64) > 0).all()
    # the file is wound outward, so the winding rule holds for the loaded mesh too
    assert signed_volume(mesh) == pytest.approx(1.0 / 6.0)


def test_load_obj_smooth_normals_are_angle_weighted_like_trimesh() -> None:
    # Values from trimesh 5.2's Trimesh.vertex_normals for this tetrahedron (hard-coded:
    # older trimesh needs scipy for that property).
    mesh = load_obj(DATA / "tetrahedron.obj")
    a, b = 0.92102448, -0.27542142
    s = -1.0 / math.sqrt(3.0)
    expected = {
        (0.0, 0.0, 0.0): [s, s, s],
        (1.0, 0.0, 0.0): [a, b, b],
        (0.0, 1.0, 0.0): [b, a, b],
        (0.0, 0.0, 1.0): [b, b, a],
    }
    for position, normal in zip(mesh.positions.tolist(), mesh.normals, strict=True):
        np.testing.assert_allclose(normal, expected[tuple(position)], atol=1e-6)


def test_load_obj_triangulates_quads_and_drops_unused_vertices() -> None:
    mesh = load_obj(DATA / "quad.obj")
    assert mesh.indices.size == 6
    assert mesh.positions.shape == (4, 3)  # the stray vertex is gone
    np.testing.assert_allclose(outward_face_normals(mesh), [[0, 1, 0]] * 2, atol=1e-6)
    np.testing.assert_allclose(mesh.normals, np.tile([0, 1, 0], (4, 1)), atol=1e-6)
    np.testing.assert_allclose(mesh.center, [0.5, 0.0, 0.5])
    assert mesh.radius == pytest.approx(math.sqrt(0.5))


def test_load_obj_bounding_sphere_and_types() -> None:
    mesh = load_obj(DATA / "tetrahedron.obj")
    assert mesh.positions.dtype == np.float32 and mesh.normals.dtype == np.float32
    assert mesh.indices.dtype == np.uint32 and mesh.center.dtype == np.float64
    np.testing.assert_allclose(mesh.center, [0.5, 0.5, 0.5])
    assert mesh.radius == pytest.approx(math.sqrt(0.75))
    distance = np.linalg.norm(mesh.positions - mesh.center, axis=1)
    assert (distance <= mesh.radius + 1e-12).all()
    assert mesh.vertices().shape == (4,)


def test_load_obj_merges_objects_and_accepts_str_paths(tmp_path: Path) -> None:
    path = tmp_path / "two.obj"
    path.write_text(
        "mtllib missing.mtl\nusemtl red\n"
        "o a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 2\nf 1//1 2//1 3//1\n"
        "o b\nv 0 0 5\nv 1 0 5\nv 0 1 5\nf -3 -1 -2\n"
    )
    mesh = load_obj(str(path))
    assert mesh.indices.size == 6 and mesh.positions.shape == (6, 3)
    up = mesh.positions[:, 2] == 0.0
    np.testing.assert_allclose(mesh.normals[up], np.tile([0, 0, 1], (3, 1)))
    np.testing.assert_allclose(mesh.normals[~up], np.tile([0, 0, -1], (3, 1)))


def test_load_obj_tolerates_latin1_comments(tmp_path: Path) -> None:
    path = tmp_path / "latin1.obj"
    path.write_bytes(b"# caf\xe9\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert load_obj(path).indices.size == 3


def test_load_obj_missing_file() -> None:
    path = DATA / "does_not_exist.obj"
    with pytest.raises(MeshError, match="cannot read OBJ file .*does_not_exist.obj"):
        load_obj(path)


def test_load_obj_directory(tmp_path: Path) -> None:
    with pytest.raises(MeshError, match="not a regular file"):
        load_obj(tmp_path)


def test_load_obj_garbage_binary_file() -> None:
    with pytest.raises(MeshError, match="cannot read OBJ file .*garbage.obj") as info:
        load_obj(DATA / "garbage.obj")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("", "no triangles"),
        ("hello, this is not an OBJ file\n", "no triangles"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no triangles"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "malformed OBJ data"),
        ("v a b c\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "malformed OBJ data"),
        ("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "non-finite"),
    ],
    ids=["empty", "prose", "points-only", "bad-index", "bad-number", "nan"],
)
def test_load_obj_errors_carry_the_path(tmp_path: Path, text: str, fragment: str) -> None:
    path = tmp_path / "bad.obj"
    path.write_text(text)
    with pytest.raises(MeshError, match=fragment) as info:
        load_obj(path)
    message = str(info.value)
    assert message.startswith(f"cannot read OBJ file {path}: ")
    assert "\n" not in message
