"""Meshes: built-in primitives (normals, winding, bounds, volume, texture coordinates) and OBJ
loading."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wgshlb.render.frame_data import look_at
from wgshlb.scene import meshes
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
UV_DATA = DATA / "uv"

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


def uv_triangles(mesh: MeshData) -> np.ndarray:
    """(M, 3, 2) float64 corner texture coordinates."""
    return mesh.texcoords.astype(np.float64)[mesh.indices.reshape(-1, 3)]


def uv_signed_areas(mesh: MeshData) -> np.ndarray:
    """Signed area of each triangle in (u, v): positive when counter-clockwise there."""
    t = uv_triangles(mesh)
    a, b = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    return 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


def longitude_turns(points: np.ndarray) -> np.ndarray:
    """Longitude in turns, [0, 1), measured from +X toward -Z: the direction that is to the
    right of a viewer outside, head toward +Y."""
    return np.mod(np.arctan2(-points[..., 2], points[..., 0]) / (2.0 * math.pi), 1.0)


def turn_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """How far apart two values are on a circle of circumference 1."""
    d = np.mod(np.asarray(a, dtype=np.float64) - b, 1.0)
    return np.minimum(d, 1.0 - d)


def screen_texcoords(
    points: np.ndarray, eye: tuple[float, float, float], up: tuple[float, float, float]
) -> np.ndarray:
    """Where a camera at ``eye`` looking at the origin with ``up`` sees each point of a face
    spanning -1..1 on screen, as the texture coordinate of an upright, unmirrored image there:
    ((x + 1) / 2, (y + 1) / 2) in view space (the renderer's own look_at)."""
    view = look_at(np.array(eye, dtype=np.float64), np.zeros(3), np.array(up, dtype=np.float64))
    screen = points.astype(np.float64) @ view[:3, :3].T + view[:3, 3]
    return (screen[:, :2] + 1.0) / 2.0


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
    count = 10 * 4**level + 2
    # the icosphere's shared vertices come first; only seam and pole copies follow them
    assert np.unique(mesh.positions[:count], axis=0).shape[0] == count
    assert np.unique(mesh.positions, axis=0).shape[0] == count
    assert mesh.positions.shape[0] - count < 4 * 2**level + 20  # along one meridian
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
    assert side.sum() == 2 * (segments + 1)  # the seam column twice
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
    assert side.sum() == 2 * segments + 1  # the seam column of the base twice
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
    assert mesh.positions.shape[0] == (segments + 1) * (tube + 1)  # seams twice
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
        np.testing.assert_array_equal(default.texcoords, explicit.texcoords)
        np.testing.assert_array_equal(default.indices, explicit.indices)
    assert builtin_mesh("sphere").indices.size // 3 == 20 * 4**4
    assert set(BUILTIN_MESHES) == {"sphere", "box", "plane", "cylinder", "cone", "torus"}


def test_vertices_interleave_with_white_color() -> None:
    mesh = builtin_mesh("cone", 8)
    vertices = mesh.vertices()
    assert vertices.dtype == VERTEX_DTYPE
    assert vertices.dtype == np.dtype(
        [("position", "<f4", 3), ("normal", "<f4", 3), ("color", "<f4", 4), ("texcoord", "<f4", 2)]
    )
    assert vertices.dtype.itemsize == 48
    assert vertices.shape == (mesh.positions.shape[0],)
    assert vertices.nbytes == 48 * mesh.positions.shape[0]
    np.testing.assert_array_equal(vertices["position"], mesh.positions)
    np.testing.assert_array_equal(vertices["normal"], mesh.normals)
    np.testing.assert_array_equal(vertices["color"], 1.0)
    np.testing.assert_array_equal(vertices["texcoord"], mesh.texcoords)


def test_mesh_data_is_read_only() -> None:
    mesh = builtin_mesh("box")
    with pytest.raises(ValueError):
        mesh.positions[0, 0] = 5.0
    with pytest.raises(ValueError):
        mesh.texcoords[0, 0] = 5.0
    with pytest.raises(AttributeError):
        mesh.radius = 2.0  # type: ignore[misc]
    with pytest.raises(AttributeError):
        mesh.warnings = ("x",)  # type: ignore[misc]


def quad_arrays() -> tuple[np.ndarray, np.ndarray, list[int]]:
    positions = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float32)
    return positions, np.tile(np.float32([0, 0, 1]), (4, 1)), [0, 1, 2, 0, 2, 3]


def test_mesh_data_coerces_texcoords_and_warnings() -> None:
    positions, normals, indices = quad_arrays()
    texcoords = [[0, 0], [1, 0], [1, 1], [0, 1]]
    mesh = MeshData(positions, normals, texcoords, indices, np.zeros(3), 2.0, ["a.", "b."])
    assert mesh.texcoords.dtype == np.float32 and mesh.texcoords.shape == (4, 2)
    np.testing.assert_array_equal(mesh.texcoords, texcoords)
    assert mesh.warnings == ("a.", "b.")
    assert MeshData(positions, normals, texcoords, indices, np.zeros(3), 2.0).warnings == ()


@pytest.mark.parametrize(
    ("texcoords", "warnings", "fragment"),
    [
        (np.zeros((3, 2)), (), r"texture coordinates must have shape \(4, 2\), got \(3, 2\)"),
        (np.zeros((4, 3)), (), r"texture coordinates must have shape \(4, 2\), got \(4, 3\)"),
        (np.zeros(8), (), r"texture coordinates must have shape \(4, 2\), got \(8,\)"),
        (np.zeros((4, 2)), "one sentence", "warnings must be a sequence of strings"),
        (np.zeros((4, 2)), (1,), "warnings must be a sequence of strings"),
    ],
    ids=["too-few", "three-wide", "flat", "bare-string", "not-strings"],
)
def test_mesh_data_rejects_bad_texcoords_and_warnings(
    texcoords: np.ndarray, warnings: object, fragment: str
) -> None:
    positions, normals, indices = quad_arrays()
    with pytest.raises(MeshError, match=fragment):
        MeshData(positions, normals, texcoords, indices, np.zeros(3), 2.0, warnings)  # type: ignore[arg-type]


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


# --------------------------------------------------------------------------- texture coordinates

# Surfaces of revolution wrap around in u (the torus in v too); the planar caps do not.
WRAPPING = [case for case in CASES if case[0] in ("sphere", "cylinder", "cone", "torus")]


def wrapping_triangles(kind: str, mesh: MeshData) -> np.ndarray:
    """Which triangles are on a wrapped-around surface: all but the flat caps, told apart by
    their normals of +-Y (the sphere's poles have them too, but no sphere triangle is flat)."""
    if kind in ("sphere", "torus"):
        return np.ones(mesh.indices.size // 3, dtype=bool)
    cap = np.abs(mesh.normals[:, 1]) == 1.0
    return ~cap[mesh.indices.reshape(-1, 3)].any(axis=1)


@pytest.mark.parametrize("case", CASES, ids=case_id)
def test_builtin_texcoords_are_finite_and_in_the_unit_square(case: tuple[str, int | None]) -> None:
    mesh = builtin_mesh(*case)
    assert mesh.texcoords.dtype == np.float32
    assert mesh.texcoords.shape == (mesh.positions.shape[0], 2)
    assert np.isfinite(mesh.texcoords).all()
    assert (mesh.texcoords >= 0.0).all()
    u, v = mesh.texcoords.T
    assert (v <= 1.0).all()
    if case[0] == "sphere":
        # Only copies of vertices just east of the seam, for the triangles spanning it, go
        # past 1 (test_sphere_seam_copies_reach_past_one_only_for_triangles_spanning_it).
        assert (u[u > 1.0] < 1.1).all()
    else:
        assert (u <= 1.0).all()
    assert mesh.warnings == ()


@pytest.mark.parametrize("case", CASES, ids=case_id)
def test_builtin_texcoords_are_not_mirrored(case: tuple[str, int | None]) -> None:
    # Every triangle is counter-clockwise seen from outside (test_builtin_winding_is_ccw_from_
    # outside), so an image that is not mirrored there has it counter-clockwise in (u, v): a
    # strictly positive area. A triangle interpolating back across a seam would be reversed,
    # and one with a single pole or apex vertex for its segment would have no area.
    mesh = builtin_mesh(*case)
    areas = uv_signed_areas(mesh)
    assert (areas > 0.0).all(), f"{int((areas <= 0).sum())} triangles mirrored or flat in uv"


@pytest.mark.parametrize("case", WRAPPING, ids=case_id)
def test_no_triangle_interpolates_across_a_seam(case: tuple[str, int | None]) -> None:
    mesh = builtin_mesh(*case)
    tri = uv_triangles(mesh)[wrapping_triangles(case[0], mesh)]
    spread = tri.max(axis=1) - tri.min(axis=1)  # (M, 2)
    # Half a turn exactly only on the level-0 sphere, whose triangles beside an edge through
    # a pole span 180 degrees of longitude; across a seam the spread would be nearly 1.
    limit = 0.5 + 1e-6 if case == ("sphere", 0) else 0.5
    assert (spread[:, 0] < limit).all()
    if case[0] == "torus":
        assert (spread[:, 1] < 0.5).all()


@pytest.mark.parametrize("level", [0, 1, 2, 4, 6])
def test_sphere_texcoords_are_longitude_and_latitude(level: int) -> None:
    mesh = builtin_mesh("sphere", level)
    p = mesh.positions.astype(np.float64)
    u, v = mesh.texcoords.astype(np.float64).T
    np.testing.assert_allclose(v, 0.5 + np.arcsin(np.clip(p[:, 1], -1, 1)) / math.pi, atol=1e-6)
    pole = np.hypot(p[:, 0], p[:, 2]) < 1e-6
    assert pole.sum() == (0 if level == 0 else 2 * 6)  # a copy for each of 6 triangles
    # u is the longitude in turns, up to whole turns (0 and 1 on the seam, past 1 for copies)
    assert turn_distance(u[~pole], longitude_turns(p[~pole])).max() < 1e-6
    # and it is the shortest way round: each triangle's u spread is the smallest arc of
    # longitude holding its corners (a pole corner counted as one of the other two)
    tri, uv = triangles(mesh), uv_triangles(mesh)
    corner_pole = pole[mesh.indices.reshape(-1, 3)]
    turns = longitude_turns(tri)
    stand_in = turns[np.arange(turns.shape[0]), np.argmin(corner_pole, axis=1)]
    turns = np.sort(np.where(corner_pole, stand_in[:, None], turns), axis=1)
    gaps = np.stack([turns[:, 1] - turns[:, 0], turns[:, 2] - turns[:, 1],
                     1.0 - (turns[:, 2] - turns[:, 0])], axis=1)
    spread = uv[:, :, 0].max(axis=1) - uv[:, :, 0].min(axis=1)
    np.testing.assert_allclose(spread, 1.0 - gaps.max(axis=1), atol=1e-6)


@pytest.mark.parametrize("level", [1, 2, 5])
def test_sphere_poles_have_a_copy_per_triangle_at_its_mean_u(level: int) -> None:
    mesh = builtin_mesh("sphere", level)
    p = mesh.positions.astype(np.float64)
    faces = mesh.indices.reshape(-1, 3)
    pole = np.hypot(p[:, 0], p[:, 2]) < 1e-6
    touching = pole[faces].any(axis=1)
    assert touching.sum() == 2 * 6  # a pole is an edge midpoint of the icosahedron
    assert (pole[faces].sum(axis=1) <= 1).all()
    pole_vertices = faces[pole[faces]]
    assert np.unique(pole_vertices).size == pole_vertices.size == 12  # one copy each
    for face in faces[touching]:
        (at,) = np.flatnonzero(pole[face])
        others = np.delete(face, at)
        assert mesh.texcoords[face[at], 0] == pytest.approx(
            mesh.texcoords[others, 0].astype(np.float64).mean(), abs=1e-6
        )
        assert mesh.texcoords[face[at], 1] == (1.0 if p[face[at], 1] > 0 else 0.0)
    np.testing.assert_array_equal(np.abs(p[pole][:, 1]), 1.0)
    np.testing.assert_array_equal(mesh.normals[pole], mesh.positions[pole])


@pytest.mark.parametrize("level", [0, 2, 4])
def test_sphere_seam_copies_reach_past_one_only_for_triangles_spanning_it(level: int) -> None:
    mesh = builtin_mesh("sphere", level)
    u = mesh.texcoords[:, 0].astype(np.float64)
    past = np.flatnonzero(u > 1.0)
    assert past.size > 0
    index = {tuple(p): i for i, p in reversed(list(enumerate(mesh.positions.tolist())))}
    for i in past:
        original = index[tuple(mesh.positions[i].tolist())]
        assert original < i  # a copy of an earlier vertex, with its normal, a turn further
        np.testing.assert_array_equal(mesh.normals[i], mesh.normals[original])
        assert u[i] - 1.0 == pytest.approx(u[original], abs=1e-6)
        assert u[original] < 0.1  # just east of the seam
    faces = mesh.indices.reshape(-1, 3)
    uses = np.isin(faces, past).any(axis=1)
    assert (u[faces[uses]].min(axis=1) > 0.5).all()  # its triangles reach over from the west


def test_plane_texcoords_are_upright_seen_from_above() -> None:
    mesh = builtin_mesh("plane")
    corners = {tuple(p): tuple(t) for p, t in zip(mesh.positions.tolist(),
                                                  mesh.texcoords.tolist(), strict=True)}
    # Seen from +Y with -Z at the screen's top: the back-left corner is the image's top-left.
    assert corners == {
        (-1.0, 0.0, -1.0): (0.0, 1.0),
        (1.0, 0.0, -1.0): (1.0, 1.0),
        (1.0, 0.0, 1.0): (1.0, 0.0),
        (-1.0, 0.0, 1.0): (0.0, 0.0),
    }
    seen = screen_texcoords(mesh.positions, (0.0, 5.0, 0.0), (0.0, 0.0, -1.0))
    np.testing.assert_allclose(mesh.texcoords, seen, atol=1e-12)


# Each box face's view: from outside, head up +Y on the sides; the top seen from above with -Z
# up (as the plane), the bottom from below with +Z up.
BOX_VIEWS = {
    (1, 0, 0): (0, 1, 0), (-1, 0, 0): (0, 1, 0), (0, 0, 1): (0, 1, 0), (0, 0, -1): (0, 1, 0),
    (0, 1, 0): (0, 0, -1), (0, -1, 0): (0, 0, 1),
}  # fmt: skip


def test_box_faces_each_cover_the_unit_square_upright() -> None:
    mesh = builtin_mesh("box")
    faces = mesh.indices.reshape(-1, 3)
    areas = uv_signed_areas(mesh)
    for normal, up in BOX_VIEWS.items():
        on_face = (mesh.normals == normal).all(axis=1)
        assert on_face.sum() == 4
        square = {tuple(t) for t in mesh.texcoords[on_face].tolist()}
        assert square == {(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)}
        face_triangles = on_face[faces].all(axis=1)
        assert areas[face_triangles].sum() == pytest.approx(1.0)  # once over, no overlap
        eye = (5.0 * normal[0], 5.0 * normal[1], 5.0 * normal[2])
        seen = screen_texcoords(mesh.positions[on_face], eye, up)
        np.testing.assert_allclose(mesh.texcoords[on_face], seen, atol=1e-12)


@pytest.mark.parametrize("case", [c for c in CASES if c[0] in ("cylinder", "cone")], ids=case_id)
def test_caps_are_planar_and_upright_seen_from_outside(case: tuple[str, int | None]) -> None:
    mesh = builtin_mesh(*case)
    for y, up in ((1.0, (0.0, 0.0, -1.0)), (-1.0, (0.0, 0.0, 1.0))):
        cap = mesh.normals[:, 1] == y
        if case[0] == "cone" and y == 1.0:
            assert not cap.any()
            continue
        assert cap.sum() == case[1] + 1
        seen = screen_texcoords(mesh.positions[cap], (0.0, 5.0 * y, 0.0), up)
        np.testing.assert_allclose(mesh.texcoords[cap], seen, atol=1e-6)


def assert_seam_twins(mesh: MeshData, among: np.ndarray, axis: int, count: int) -> None:
    """Of the vertices ``among``, those with texture coordinate ``axis`` at 0 and at 1 pair
    up (sorted by the other coordinate): the same position, normal and other coordinate."""
    t = mesh.texcoords
    low = np.flatnonzero(among & (t[:, axis] == 0.0))
    high = np.flatnonzero(among & (t[:, axis] == 1.0))
    assert low.size == high.size == count
    low, high = low[np.argsort(t[low, 1 - axis])], high[np.argsort(t[high, 1 - axis])]
    np.testing.assert_array_equal(mesh.positions[low], mesh.positions[high])
    np.testing.assert_array_equal(mesh.normals[low], mesh.normals[high])
    np.testing.assert_array_equal(t[low, 1 - axis], t[high, 1 - axis])


@pytest.mark.parametrize("segments", [3, 17, 32])
def test_cylinder_side_texcoords_and_seam(segments: int) -> None:
    mesh = builtin_mesh("cylinder", segments)
    side = mesh.normals[:, 1] == 0.0
    p = mesh.positions[side].astype(np.float64)
    u, v = mesh.texcoords[side].astype(np.float64).T
    np.testing.assert_allclose(v, (p[:, 1] + 1.0) / 2.0)
    assert turn_distance(u, longitude_turns(p)).max() < 1e-6
    side_mesh = MeshData(mesh.positions, mesh.normals, mesh.texcoords,
                         mesh.indices.reshape(-1, 3)[wrapping_triangles("cylinder", mesh)],
                         mesh.center, mesh.radius)
    assert uv_signed_areas(side_mesh).sum() == pytest.approx(1.0)  # the square, once over
    assert_seam_twins(mesh, side, 0, 2)


@pytest.mark.parametrize("segments", [3, 17, 32])
def test_cone_side_texcoords_seam_and_apex(segments: int) -> None:
    mesh = builtin_mesh("cone", segments)
    p = mesh.positions.astype(np.float64)
    u, v = mesh.texcoords.astype(np.float64).T
    side = mesh.normals[:, 1] > 0.0
    np.testing.assert_allclose(v[side], (p[side, 1] + 1.0) / 2.0)
    apex = side & (p[:, 1] == 1.0)
    rim = side & ~apex
    assert turn_distance(u[rim], longitude_turns(p[rim])).max() < 1e-6
    np.testing.assert_allclose(np.sort(u[apex]), (np.arange(segments) + 0.5) / segments)
    faces = mesh.indices.reshape(-1, 3)
    for face in faces[apex[faces].any(axis=1)]:
        at = apex[face]
        assert at.sum() == 1
        assert u[face[at]][0] == pytest.approx(u[face[~at]].mean(), abs=1e-7)
        # the apex's normal points along its segment's middle, as its u says
        np.testing.assert_allclose(longitude_turns(mesh.normals[face[at]][0]), u[face[at]][0],
                                   atol=1e-6)
    assert_seam_twins(mesh, rim, 0, 1)


@pytest.mark.parametrize("segments", [3, 16, 40])
def test_torus_texcoords_are_its_two_angles_with_both_seams(segments: int) -> None:
    mesh = builtin_mesh("torus", segments)
    tube = max(8, segments // 2)
    p = mesh.positions.astype(np.float64)
    u, v = mesh.texcoords.astype(np.float64).T
    assert turn_distance(u, longitude_turns(p)).max() < 1e-6
    # around the tube from the outer equator, over the top (v = 1/4)
    minor = np.arctan2(p[:, 1], np.hypot(p[:, 0], p[:, 2]) - 1.0) / (2.0 * math.pi)
    assert turn_distance(v, minor).max() < 1e-6
    np.testing.assert_allclose(np.unique(u), np.arange(segments + 1) / segments, atol=1e-7)
    np.testing.assert_allclose(np.unique(v), np.arange(tube + 1) / tube, atol=1e-7)
    assert uv_signed_areas(mesh).sum() == pytest.approx(1.0)  # the square, once over
    every = np.ones(mesh.positions.shape[0], dtype=bool)
    assert_seam_twins(mesh, every, 0, tube + 1)
    assert_seam_twins(mesh, every, 1, segments + 1)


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


def test_load_obj_splits_computed_normals_at_creases() -> None:
    # Issue 20: every two faces of this tetrahedron meet at over CREASE_DEGREES, so each
    # corner gets its own face's normal (it was smoothed across them before).
    mesh = load_obj(DATA / "tetrahedron.obj")
    assert {tuple(p) for p in mesh.positions.tolist()} == TETRA
    assert mesh.positions.shape == (12, 3)  # split: a vertex per face corner
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-6)
    faces = mesh.indices.reshape(-1, 3)
    face_normals = outward_face_normals(mesh)
    for corner in range(3):
        np.testing.assert_allclose(mesh.normals[faces[:, corner]], face_normals, atol=1e-6)
    # the file is wound outward, so the winding rule holds for the loaded mesh too
    assert signed_volume(mesh) == pytest.approx(1.0 / 6.0)


def test_load_obj_smooth_normals_are_angle_weighted_like_trimesh(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # Values from trimesh 5.2's Trimesh.vertex_normals for this tetrahedron (hard-coded:
    # older trimesh needs scipy for that property); no crease, so smooth everywhere.
    monkeypatch.setattr(meshes, "CREASE_DEGREES", 180.0)
    mesh = load_obj(DATA / "tetrahedron.obj")
    a, b = 0.92102448, -0.27542142
    s = -1.0 / math.sqrt(3.0)
    expected = {
        (0.0, 0.0, 0.0): [s, s, s],
        (1.0, 0.0, 0.0): [a, b, b],
        (0.0, 1.0, 0.0): [b, a, b],
        (0.0, 0.0, 1.0): [b, b, a],
    }
    assert mesh.positions.shape == (4, 3)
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
    assert mesh.vertices().shape == (12,)  # a vertex per corner: split at the creases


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


TRIANGLE_VT = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\n"  # the third vt follows


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("", "no triangles"),
        ("hello, this is not an OBJ file\n", "no triangles"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no triangles"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "malformed OBJ data"),
        ("v a b c\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "malformed OBJ data"),
        ("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "non-finite vertex positions"),
        (f"{TRIANGLE_VT}vt nan 0\nf 1/1 2/2 3/3\n", "non-finite texture coordinates"),
        (f"{TRIANGLE_VT}vt 0 1e39\nf 1/1 2/2 3/3\n", "texture coordinates do not fit in float32"),
    ],
    ids=["empty", "prose", "points-only", "bad-index", "bad-number", "nan", "nan-vt", "huge-vt"],
)
def test_load_obj_errors_carry_the_path(tmp_path: Path, text: str, fragment: str) -> None:
    path = tmp_path / "bad.obj"
    path.write_text(text)
    with pytest.raises(MeshError, match=fragment) as info:
        load_obj(path)
    message = str(info.value)
    assert message.startswith(f"cannot read OBJ file {path}: ")
    assert "\n" not in message


def corner_texcoords(mesh: MeshData) -> dict[frozenset, dict[tuple, tuple]]:
    """Per triangle (keyed by its corner positions), each corner's texture coordinate."""
    out: dict[frozenset, dict[tuple, tuple]] = {}
    for face in mesh.indices.reshape(-1, 3):
        corners = {tuple(mesh.positions[i].tolist()): tuple(mesh.texcoords[i].tolist())
                   for i in face}
        out[frozenset(corners)] = corners
    return out


def test_load_obj_keeps_texcoords_per_face_corner() -> None:
    mesh = load_obj(UV_DATA / "seam.obj")
    assert mesh.warnings == ()
    assert mesh.indices.size == 6
    # the diagonal's ends are split (their two triangles give them different vt), the stray
    # vertex is gone
    assert mesh.positions.shape == (6, 3) and mesh.texcoords.shape == (6, 2)
    a, b, c, d = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 1.0, 0.0), (0.0, 1.0, 0.0)
    assert corner_texcoords(mesh) == {
        frozenset({a, b, c}): {a: (0.125, 0.25), b: (0.875, 0.25), c: (0.875, 0.75)},
        frozenset({a, c, d}): {a: (0.0, 0.5), c: (1.0, 0.5), d: (0.5, 1.0)},
    }
    np.testing.assert_array_equal(mesh.normals, np.tile([0, 0, 1], (6, 1)))  # the file's
    np.testing.assert_array_equal(mesh.vertices()["texcoord"], mesh.texcoords)


def test_load_obj_texcoords_survive_triangulation_and_drop_w() -> None:
    mesh = load_obj(UV_DATA / "quad.obj")
    assert mesh.warnings == ()
    assert mesh.indices.size == 6 and mesh.positions.shape == (4, 3)
    by_position = {tuple(p): tuple(t) for p, t in zip(mesh.positions.tolist(),
                                                       mesh.texcoords.tolist(), strict=True)}
    assert by_position == {
        (0.0, 0.0, 0.0): (0.0, 1.0),
        (1.0, 0.0, 0.0): (1.0, 1.0),
        (1.0, 0.0, 1.0): (1.0, 0.0),
        (0.0, 0.0, 1.0): (0.0, 0.0),
    }
    np.testing.assert_allclose(mesh.normals, np.tile([0, 1, 0], (4, 1)), atol=1e-6)


@pytest.mark.parametrize("name", ["tetrahedron.obj", "tetrahedron_normals.obj", "quad.obj"])
def test_load_obj_without_texcoords_gives_zeros_and_one_warning(name: str) -> None:
    path = DATA / name
    mesh = load_obj(path)
    assert mesh.texcoords.shape == (mesh.positions.shape[0], 2)
    np.testing.assert_array_equal(mesh.texcoords, 0.0)
    assert mesh.warnings == (f"OBJ file {path} has no texture coordinates (vt); they are all 0",)


def test_load_obj_warns_about_the_triangles_of_a_material_without_texcoords(
    tmp_path: Path,
) -> None:
    path = tmp_path / "half.obj"
    path.write_text(
        "o a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0.25 0.5\nvt 0.75 0.5\nvt 0.5 1\n"
        "usemtl red\nf 1/1 2/2 3/3\n"
        "o b\nv 0 0 5\nv 1 0 5\nv 1 1 5\nv 0 1 5\nusemtl blue\nf 4 5 6 7\n"
    )
    mesh = load_obj(path)
    assert mesh.indices.size == 9
    textured = mesh.positions[:, 2] == 0.0
    assert {tuple(t) for t in mesh.texcoords[textured].tolist()} == {
        (0.25, 0.5), (0.75, 0.5), (0.5, 1.0)
    }
    np.testing.assert_array_equal(mesh.texcoords[~textured], 0.0)
    (warning,) = mesh.warnings
    assert warning.startswith(f"OBJ file {path} has no usable texture coordinates (vt) on 2 of ")
    assert "of its 3 triangles" in warning and warning.endswith("they are 0 there")
    assert "\n" not in warning


def test_load_obj_with_vt_on_only_some_faces_of_a_group_says_they_are_not_usable(
    tmp_path: Path,
) -> None:
    # trimesh drops every vt of a group of faces (here the whole file) unless all refer to
    # existing ones: a file that has vt must not be reported as one without any.
    path = tmp_path / "some.obj"
    path.write_text(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n"
        "f 1/1 2/2 3/3\nf 2 4 3\n"
    )
    mesh = load_obj(path)
    np.testing.assert_array_equal(mesh.texcoords, 0.0)
    (warning,) = mesh.warnings
    assert "no usable texture coordinates (vt) on 2 of its 2 triangles" in warning
