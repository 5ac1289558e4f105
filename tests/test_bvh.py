"""The BVH builder (scene/bvh.py): its structural invariants on random boxes, and a
reference nearest-hit traversal of mesh BVHs written here against brute force over all
the triangles."""

from __future__ import annotations

import gc
import math
import weakref

import numpy as np
import pytest
from conftest import hang_guard
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from wgshlb.scene.bvh import (
    MAX_BINS,
    SMALL_NODE_SIZE,
    Bvh,
    build_bvh,
    levels,
    mesh_bvh,
    triangle_bounds,
)
from wgshlb.scene.meshes import MeshData, builtin_mesh

# ----------------------------------------------------------------------------- structure


def centroids(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The builder's centroids: (lower + upper) / 2 in float64."""
    return (np.asarray(lower, np.float64) + np.asarray(upper, np.float64)) / 2


def check_structure(bvh: Bvh, lower: np.ndarray, upper: np.ndarray, leaf_size: int) -> int:
    """Assert every documented invariant of `bvh` over the boxes; returns its depth."""
    lower, upper = np.asarray(lower, np.float32), np.asarray(upper, np.float32)
    primitives, nodes = lower.shape[0], bvh.count.shape[0]
    assert bvh.lower.dtype == bvh.upper.dtype == np.float32
    assert bvh.first.dtype == bvh.count.dtype == bvh.order.dtype == np.uint32
    assert bvh.lower.shape == bvh.upper.shape == (nodes, 3)
    assert bvh.first.shape == (nodes,) and bvh.order.shape == (primitives,)
    for array in (bvh.lower, bvh.upper, bvh.first, bvh.count, bvh.order):
        assert not array.flags.writeable
    if primitives == 0:
        assert nodes == 1 and bvh.count[0] == 0 and (bvh.lower[0] > bvh.upper[0]).all()
        return 1
    assert np.array_equal(np.sort(bvh.order), np.arange(primitives))

    first, count = bvh.first.astype(np.int64), bvh.count.astype(np.int64)
    leaf = count > 0
    inner = np.flatnonzero(~leaf)
    assert nodes == 2 * int(leaf.sum()) - 1
    # Every node but the root is exactly one inner node's child, placed after its parent:
    # a tree, whose depth is then finite.
    left = first[inner]
    assert (left > inner).all() and (left + 1 < nodes).all()
    assert np.array_equal(np.sort(np.concatenate([left, left + 1])), np.arange(1, nodes))
    # Each inner box holds its children's, and is no larger (so boxes are exact).
    for child in (left, left + 1):
        assert (bvh.lower[inner] <= bvh.lower[child]).all()
        assert (bvh.upper[inner] >= bvh.upper[child]).all()
    assert np.array_equal(bvh.lower[inner], np.minimum(bvh.lower[left], bvh.lower[left + 1]))
    assert np.array_equal(bvh.upper[inner], np.maximum(bvh.upper[left], bvh.upper[left + 1]))

    # The leaves' ranges of `order` tile it, and each leaf's box is its primitives' box.
    leaves = np.flatnonzero(leaf)
    by_first = leaves[np.argsort(first[leaves])]
    starts = first[by_first]
    assert starts[0] == 0
    assert np.array_equal(starts[1:], (starts + count[by_first])[:-1])
    assert starts[-1] + count[by_first[-1]] == primitives
    ordered = bvh.order.astype(np.int64)
    assert np.array_equal(bvh.lower[by_first], np.minimum.reduceat(lower[ordered], starts))
    assert np.array_equal(bvh.upper[by_first], np.maximum.reduceat(upper[ordered], starts))

    center = centroids(lower, upper)
    for node in leaves[count[leaves] > leaf_size]:  # only where nothing can separate them
        prims = ordered[first[node]:first[node] + count[node]]
        assert (center[prims] == center[prims[0]]).all()

    depth = np.zeros(nodes, np.int64)
    for node, child in zip(inner, left, strict=True):  # parents come before children
        depth[child:child + 2] = depth[node] + 1
    return int(depth.max()) + 1


KINDS = ("uniform", "clustered", "duplicates", "integers", "flat", "nested", "ulps",
         "subnormal")


def random_boxes(kind: str, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        center = rng.uniform(-10, 10, (count, 3))
        half = rng.exponential(0.5, (count, 3))
    elif kind == "clustered":
        center = rng.normal(rng.uniform(-100, 100, (4, 3))[rng.integers(0, 4, count)],
                            10.0 ** rng.integers(-4, 2, (count, 1)))
        half = rng.exponential(0.1, (count, 3))
    elif kind == "duplicates":  # a few distinct boxes, each many times
        pool = rng.uniform(-5, 5, (max(1, count // 20), 3))
        center = pool[rng.integers(0, pool.shape[0], count)]
        half = np.full((count, 3), 0.25)
    elif kind == "integers":  # many coinciding centroids, with boxes of different sizes
        center = rng.integers(0, 3, (count, 3)).astype(np.float64)
        half = rng.integers(0, 3, (count, 3)) * 0.5
    elif kind == "flat":  # zero extent along one axis, as axis-aligned triangles have
        center = rng.uniform(-1, 1, (count, 3))
        center[:, 1] = 0.0
        half = rng.exponential(0.2, (count, 3))
        half[:, 1] = 0.0
    elif kind == "nested":  # one centroid, boxes of every size around it
        center = np.zeros((count, 3))
        half = rng.exponential(1.0, (count, 3))
    else:  # distinct centroids that float32 binning cannot all tell apart
        ulps = kind == "ulps"
        unit = np.finfo(np.float32).eps if ulps else np.finfo(np.float32).smallest_subnormal
        start = np.float32(1.0 if ulps else 0.0)
        ends = start + rng.permutation(count).astype(np.float32) * unit
        return np.full((count, 3), start), np.repeat(ends, 3).reshape(count, 3)
    return (center - half).astype(np.float32), (center + half).astype(np.float32)


@settings(max_examples=200, deadline=None)
@given(kind=st.sampled_from(KINDS), count=st.integers(0, 400), seed=st.integers(0, 2**32 - 1),
       leaf_size=st.integers(1, 8), bins=st.integers(2, 24))
def test_structure_of_random_boxes(kind: str, count: int, seed: int, leaf_size: int,
                                   bins: int) -> None:
    lower, upper = random_boxes(kind, count, seed)
    bvh = build_bvh(lower, upper, leaf_size=leaf_size, bins=bins)
    depth = check_structure(bvh, lower, upper, leaf_size)
    assert depth <= max(1, count)


finite32 = st.floats(width=32, allow_nan=False, allow_infinity=False)


@settings(max_examples=150, deadline=None)
@given(corners=st.integers(0, 150).flatmap(
    lambda n: hnp.arrays(np.float32, (2, n, 3), elements=finite32)))
def test_structure_of_arbitrary_floats(corners: np.ndarray) -> None:
    """Any finite float32 boxes: huge, tiny, subnormal, zero-sized, repeated."""
    lower, upper = corners.min(axis=0), corners.max(axis=0)
    check_structure(build_bvh(lower, upper), lower, upper, 4)


def test_empty_input_is_one_empty_leaf() -> None:
    bvh = build_bvh(np.zeros((0, 3)), np.zeros((0, 3)))
    check_structure(bvh, np.zeros((0, 3)), np.zeros((0, 3)), 4)
    assert (bvh.lower[0] == np.inf).all() and (bvh.upper[0] == -np.inf).all()
    assert bvh.first[0] == 0


@pytest.mark.parametrize("count", [1, 4])
def test_up_to_leaf_size_primitives_make_a_root_leaf(count: int) -> None:
    lower, upper = random_boxes("uniform", count, 1)
    bvh = build_bvh(lower, upper)
    assert bvh.count.tolist() == [count] and bvh.first.tolist() == [0]
    assert np.array_equal(bvh.lower[0], lower.min(axis=0))
    assert np.array_equal(bvh.upper[0], upper.max(axis=0))


@pytest.mark.parametrize("count", [5, SMALL_NODE_SIZE + 1, 3000])
def test_identical_centroids_make_one_leaf(count: int) -> None:
    """Nothing separates them, so the build stops there, whatever the leaf size."""
    lower, upper = random_boxes("nested", count, 2)
    bvh = build_bvh(lower, upper)
    assert bvh.count.tolist() == [count]


@pytest.mark.parametrize("kind", ["ulps", "subnormal"])
@pytest.mark.parametrize("count", [SMALL_NODE_SIZE, 1000])
def test_centroids_ulps_apart_are_still_separated(kind: str, count: int) -> None:
    lower, upper = random_boxes(kind, count, 3)
    assert np.unique(centroids(lower, upper)[:, 0]).size == count
    bvh = build_bvh(lower, upper, leaf_size=1)
    check_structure(bvh, lower, upper, 1)
    assert bvh.count.max() == 1


def test_centroids_at_adjacent_floats_are_separated() -> None:
    """Sums lower + upper one float64 ulp apart, 1 + 2^-52 and 1 + 2^-51: their middle
    rounds (to even) onto the greater."""
    lower = np.array([[2.0**-52, 0, 0], [2.0**-51, 0, 0]], np.float32)
    upper = np.array([[1, 0, 0], [1, 0, 0]], np.float32)
    with hang_guard():
        bvh = build_bvh(lower, upper, leaf_size=1)
    check_structure(bvh, lower, upper, 1)
    assert bvh.count.tolist() == [0, 1, 1]


def leaf_primitives(bvh: Bvh, node: int) -> np.ndarray:
    """All primitives below `node`."""
    stack, found = [node], []
    while stack:
        node = stack.pop()
        first, count = int(bvh.first[node]), int(bvh.count[node])
        if count:
            found.append(bvh.order[first:first + count])
        else:
            stack += [first, first + 1]
    return np.concatenate(found)


def test_sah_separates_distant_clusters() -> None:
    rng = np.random.default_rng(4)
    center = np.concatenate([rng.normal(0, 1, (300, 3)), rng.normal([50, 0, 0], 1, (200, 3))])
    lower, upper = (center - 0.1).astype(np.float32), (center + 0.1).astype(np.float32)
    bvh = build_bvh(lower, upper)
    left = int(bvh.first[0])
    assert sorted(leaf_primitives(bvh, child).size for child in (left, left + 1)) == [200, 300]
    assert bvh.upper[left, 0] < bvh.lower[left + 1, 0]


def test_build_is_deterministic() -> None:
    lower, upper = random_boxes("clustered", 5000, 5)
    one, two = build_bvh(lower, upper), build_bvh(lower, upper)
    for name in ("lower", "upper", "first", "count", "order"):
        assert np.array_equal(getattr(one, name), getattr(two, name))


@pytest.mark.parametrize(("lower", "upper", "options", "message"), [
    (np.zeros((3, 2)), np.zeros((3, 2)), {}, "shape"),
    (np.zeros((3, 3)), np.zeros((4, 3)), {}, "shape"),
    (np.zeros((3, 3)), np.full((3, 3), np.inf), {}, "finite"),
    (np.full((3, 3), np.nan), np.zeros((3, 3)), {}, "finite"),
    (np.zeros((3, 3)), np.ones((3, 3)), {"leaf_size": 0}, "leaf_size"),
    (np.zeros((3, 3)), np.ones((3, 3)), {"leaf_size": True}, "leaf_size"),
    (np.zeros((3, 3)), np.ones((3, 3)), {"bins": 1}, "bins"),
    (np.zeros((3, 3)), np.ones((3, 3)), {"bins": 4.0}, "bins"),
    (np.zeros((3, 3)), np.ones((3, 3)), {"bins": MAX_BINS + 1}, "bins"),
])
def test_invalid_input_is_refused(lower: np.ndarray, upper: np.ndarray, options: dict,
                                  message: str) -> None:
    with pytest.raises(ValueError, match=message):
        build_bvh(lower, upper, **options)


def test_triangle_bounds() -> None:
    rng = np.random.default_rng(6)
    positions = rng.normal(size=(50, 3)).astype(np.float32)
    indices = rng.integers(0, 50, 60).astype(np.uint32)
    lower, upper = triangle_bounds(positions, indices)
    corners = positions[indices.reshape(-1, 3)]
    assert np.array_equal(lower, corners.min(axis=1))
    assert np.array_equal(upper, corners.max(axis=1))
    with pytest.raises(ValueError, match="multiple of 3"):
        triangle_bounds(positions, indices[:-1])


@pytest.mark.parametrize(("kind", "tessellation"), [
    ("sphere", 2), ("torus", None), ("box", None), ("plane", None), ("cylinder", 16),
    ("cone", 12),
])
def test_structure_of_builtin_meshes(kind: str, tessellation: int | None) -> None:
    mesh = builtin_mesh(kind, tessellation)
    check_structure(mesh_bvh(mesh), *triangle_bounds(mesh.positions, mesh.indices), 4)


def soup(triangles: int, seed: int) -> MeshData:
    """Random triangles of widely varying size, overlapping, some nearly degenerate."""
    rng = np.random.default_rng(seed)
    centers = rng.uniform(-1, 1, (triangles, 1, 3))
    size = 10.0 ** rng.uniform(-2.5, 0, (triangles, 1, 1))
    positions = (centers + size * rng.normal(size=(triangles, 3, 3))).reshape(-1, 3)
    center = (positions.min(axis=0) + positions.max(axis=0)) / 2
    radius = float(np.linalg.norm(positions - center, axis=1).max()) if triangles else 0.0
    return MeshData(positions=positions, normals=np.zeros_like(positions),
                    texcoords=np.zeros((positions.shape[0], 2)),
                    indices=np.arange(positions.shape[0]), center=center, radius=radius)


def test_mesh_bvh_is_cached_while_the_mesh_lives() -> None:
    mesh = soup(100, 7)
    bvh = mesh_bvh(mesh)
    assert mesh_bvh(mesh) is bvh
    assert mesh_bvh(soup(100, 7)) is not bvh
    check_structure(bvh, *triangle_bounds(mesh.positions, mesh.indices), 4)
    gone = weakref.ref(bvh)
    del mesh, bvh
    gc.collect()
    assert gone() is None


# ----------------------------------------------------------------------------- rays


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # Written out, so that a triangle's result is bitwise the same alone or among others.
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def moller_trumbore(origin: np.ndarray, direction: np.ndarray, v0: np.ndarray,
                    e1: np.ndarray, e2: np.ndarray) -> np.ndarray:
    """Distance along the ray to each triangle (both faces), inf where it misses."""
    p = np.cross(direction, e2)
    det = dot(e1, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = 1.0 / det
        s = origin - v0
        u = dot(s, p) * inverse
        q = np.cross(s, e1)
        v = dot(direction, q) * inverse
        t = dot(e2, q) * inverse
        hit = (det != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return np.where(hit, t, np.inf)


# The slab test widens each box's interval by this much: float rounding must not cull a
# box a ray grazes, and a real miss is far larger.
SLACK = 1e-9


def traverse(bvh: Bvh, corners: tuple[np.ndarray, ...], origin: np.ndarray,
             direction: np.ndarray) -> tuple[float, int]:
    """Nearest hit (distance, triangle) by a stack traversal, nearer child first, as the
    module docstring describes it; (inf, -1) for none."""
    inverse = 1.0 / direction
    lower, upper = bvh.lower.astype(np.float64), bvh.upper.astype(np.float64)

    def entry(node: int) -> float:
        t0, t1 = (lower[node] - origin) * inverse, (upper[node] - origin) * inverse
        near = max(float(np.minimum(t0, t1).max()), 0.0)
        far = float(np.maximum(t0, t1).min())
        return near if near <= far + SLACK * (1.0 + abs(far)) else math.inf

    best_t, best = math.inf, -1
    stack = [(near, 0) for near in [entry(0)] if near < math.inf]
    while stack:
        near, node = stack.pop()
        if near > best_t * (1.0 + SLACK):
            continue
        first, count = int(bvh.first[node]), int(bvh.count[node])
        if count:
            prims = bvh.order[first:first + count].astype(np.int64)
            t = moller_trumbore(origin, direction, *(c[prims] for c in corners))
            k = int(np.argmin(t))
            if t[k] < best_t:
                best_t, best = float(t[k]), int(prims[k])
            continue
        children = sorted([(entry(first), first), (entry(first + 1), first + 1)], reverse=True)
        stack += [(t, child) for t, child in children if t < math.inf]  # farther first
    return best_t, best


def random_rays(mesh: MeshData, seed: int, count: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """Rays from inside the mesh's bounding sphere, aimed at its triangles from outside,
    passing it by (certain misses), and from anywhere around it."""
    rng = np.random.default_rng(seed)
    center, radius = mesh.center, max(mesh.radius, 1e-3)

    def unit(n: int) -> np.ndarray:
        v = rng.normal(size=(n, 3))
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    quarter = count // 4
    inside = center + 0.5 * radius * unit(quarter) * rng.random((quarter, 1))
    inside_dir = unit(quarter)
    outside = center + 3 * radius * unit(quarter)
    picked = rng.integers(0, mesh.indices.size // 3, quarter)
    triangles = mesh.positions[mesh.indices.reshape(-1, 3)[picked]].astype(np.float64)
    weights = rng.dirichlet([1, 1, 1], quarter)[:, :, None]
    aimed_dir = (weights * triangles).sum(axis=1) - outside
    far = 3 * radius * unit(quarter)
    side = np.cross(far, unit(quarter))
    side = 1.5 * radius * side / np.linalg.norm(side, axis=1, keepdims=True)
    passing_dir = side - far  # from center + far toward center + side: misses the sphere
    rest = count - 3 * quarter
    anywhere = center + 2 * radius * rng.uniform(-1, 1, (rest, 3))
    origins = np.concatenate([inside, outside, center + far, anywhere])
    directions = np.concatenate([inside_dir, aimed_dir, passing_dir, unit(rest)])
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return origins, directions


def check_rays(mesh: MeshData, bvh: Bvh, seed: int) -> None:
    positions = mesh.positions.astype(np.float64)
    triangles = positions[mesh.indices.reshape(-1, 3).astype(np.int64)]
    corners = (triangles[:, 0], triangles[:, 1] - triangles[:, 0],
               triangles[:, 2] - triangles[:, 0])
    hits = 0
    for origin, direction in zip(*random_rays(mesh, seed), strict=True):
        every = moller_trumbore(origin, direction, *corners)
        t, triangle = traverse(bvh, corners, origin, direction)
        nearest = float(every.min()) if every.size else math.inf
        if math.isinf(nearest):
            assert (t, triangle) == (math.inf, -1)
            continue
        hits += 1
        # Exact: each triangle's distance is computed the same way in both.
        assert t == nearest
        # Another triangle only where the two are hit at the same distance (a shared edge).
        assert triangle == int(np.argmin(every)) or every[triangle] == nearest
    assert hits > 0  # the aimed rays hit something


@pytest.mark.parametrize(("kind", "tessellation"), [
    ("sphere", 2), ("torus", None), ("box", None), ("plane", None), ("cylinder", 16),
    ("cone", 12),
])
@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_traversal_of_builtin_meshes_matches_brute_force(kind: str, tessellation: int | None,
                                                         seed: int) -> None:
    mesh = builtin_mesh(kind, tessellation)
    check_rays(mesh, mesh_bvh(mesh), seed)


@settings(max_examples=80, deadline=None)
@given(triangles=st.integers(1, 300), seed=st.integers(0, 2**32 - 1),
       leaf_size=st.sampled_from([None, 1, 3, 8]))
def test_traversal_of_triangle_soups_matches_brute_force(triangles: int, seed: int,
                                                         leaf_size: int | None) -> None:
    mesh = soup(triangles, seed)
    if leaf_size is None:
        bvh = mesh_bvh(mesh)
    else:
        bvh = build_bvh(*triangle_bounds(mesh.positions, mesh.indices), leaf_size=leaf_size,
                        bins=2 + seed % 15)
    check_rays(mesh, bvh, seed)


@settings(max_examples=30, deadline=None)
@given(count=st.integers(1, 300), seed=st.integers(0, 2**32 - 1))
def test_levels_is_the_deepest_leafs_depth(count: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    low = rng.uniform(-5, 5, (count, 3)).astype(np.float32)
    bvh = build_bvh(low, low + rng.uniform(0, 1, (count, 3)).astype(np.float32), leaf_size=2)

    def depth(node: int) -> int:  # the plain recursion
        if bvh.count[node] > 0:
            return 1
        return 1 + max(depth(int(bvh.first[node])), depth(int(bvh.first[node]) + 1))

    assert levels(bvh) == depth(0)
