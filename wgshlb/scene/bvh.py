"""Bounding volume hierarchies for the ray tracer, built with vectorized numpy: one Bvh per
mesh over its triangles (mesh_bvh, cached) and one over the actors' boxes each frame. The
layout, traversal, cost model, binning and leaf rule: README, "Ray tracing" ("The BVH").
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np

from wgshlb import budget
from wgshlb.scene.meshes import MeshData

__all__ = ["MAX_BINS", "SMALL_NODE_SIZE", "Bvh", "build_bvh", "mesh_bvh", "triangle_bounds"]

#: Nodes of more than leaf_size but at most this many primitives are split at the midpoint.
SMALL_NODE_SIZE = 64

#: More bins buy nothing and cost memory: a level's bins take 3 bins cells per node.
MAX_BINS = 256

# Node and primitive indices are stored as uint32, and a tree has up to 2P - 1 nodes.
_MAX_PRIMITIVES = 2**31

_FLOAT32_MAX = float(np.finfo(np.float32).max)

# The most cells of a level's 3-D grids of bins that stay in cache (see _bin_boxes).
_GRID_CELLS = 1 << 18


@dataclass(frozen=True)
class Bvh:
    """A bounding volume hierarchy (see the module docstring for layout and traversal).
    The arrays are read-only."""

    lower: np.ndarray  # (N, 3) float32, each node's box min
    upper: np.ndarray  # (N, 3) float32, each node's box max
    first: np.ndarray  # (N,) uint32: leaf -> first index in `order`; inner -> left child
    count: np.ndarray  # (N,) uint32: leaf -> primitive count (>= 1); inner -> 0
    order: np.ndarray  # (P,) uint32: primitive indices in leaf order, each exactly once


# A pass's primitives still to split, the ids of their nodes, and the index of each
# primitive's node in those ids.
_Nodes = tuple[np.ndarray, np.ndarray, np.ndarray]


class _Builder:
    """The tree's topology as it grows; :meth:`finish` adds the boxes.

    Primitives never move during the build: each pass holds the primitives of the nodes
    it splits with each's node, and :meth:`finish` groups them by leaf once.
    """

    def __init__(self, lower: np.ndarray, upper: np.ndarray, leaf_size: int, bins: int):
        self.lower, self.upper = lower, upper  # (3, P) float32 each
        self.leaf_size, self.bins = leaf_size, bins
        primitives = lower.shape[1]
        self.first = np.zeros(2 * primitives - 1, dtype=np.int64)
        self.count = np.zeros(2 * primitives - 1, dtype=np.int64)
        self.leaf_of = np.zeros(primitives, dtype=np.int64)
        self.nodes = 1
        # (parents, their first child): one entry per pass, for the boxes bottom up.
        self.splits: list[tuple[np.ndarray, int]] = []

    def leaves(self, ids: np.ndarray, sizes: np.ndarray, prims: np.ndarray,
               node_of: np.ndarray) -> None:
        self.count[ids] = sizes
        self.leaf_of[prims] = node_of

    def split(self, ids: np.ndarray, sizes: np.ndarray, left_sizes: np.ndarray,
              prims: np.ndarray, seg: np.ndarray, right: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Give every node of ``ids`` two adjacent children, the primitives with ``right``
        set going to the second; children of at most leaf_size primitives become leaves.
        Returns the other children's ids and sizes, which primitives are theirs (a mask),
        and the index of each of those primitives' child among them."""
        base = self.nodes
        self.nodes += 2 * ids.size
        self.first[ids] = base + 2 * np.arange(ids.size)
        self.splits.append((ids, base))
        children = np.arange(base, self.nodes)
        child = 2 * seg + right
        child_sizes = np.stack([left_sizes, sizes - left_sizes], axis=1).ravel()
        leaf = child_sizes <= self.leaf_size
        if not leaf.any():
            return children, child_sizes, np.ones(child.size, dtype=bool), child
        done = leaf[child]
        self.leaves(children[leaf], child_sizes[leaf], prims[done], children[child[done]])
        inner = ~leaf
        return children[inner], child_sizes[inner], ~done, (np.cumsum(inner) - 1)[child[~done]]

    def binned_sah(self) -> list[_Nodes]:
        """Split from the root down by binned SAH, one tree level per pass. Returns what is
        left to :meth:`midpoint_splits`: the nodes of at most SMALL_NODE_SIZE primitives,
        and those whose centroids fall into one bin along every axis."""
        bins = self.bins
        prims = np.arange(self.lower.shape[1])
        # Quarter sums, so that no difference of two overflows float32; binning is
        # scale-free, and float32 halves the traffic of the per-primitive passes.
        centroids = self.lower * np.float32(0.25) + self.upper * np.float32(0.25)
        # Lower corners and negated upper ones: np.minimum gives both bounds of a bin.
        corners = np.concatenate([self.lower, -self.upper])
        seg = np.zeros(prims.size, dtype=np.int64)
        ids = np.zeros(1, dtype=np.int64)
        sizes = np.array([prims.size])
        cmin = centroids.min(axis=1, keepdims=True)  # (3, S) centroid bounds per node
        cmax = centroids.max(axis=1, keepdims=True)
        rest: list[_Nodes] = []
        while ids.size:
            nodes = ids.size
            binned = _bin_indices(centroids, seg, cmin, cmax, bins)
            boxes, counts = _bin_boxes(binned, seg, nodes, bins, corners)
            axis, plane, left_sizes = _best_planes(boxes, counts)
            # Per node and axis, the last bin on the left: its plane's on the chosen axis,
            # the last bin on the others.
            last_left = np.full((3, nodes), bins - 1, dtype=np.int32)
            last_left[axis, np.arange(nodes)] = plane
            right = binned[0] > last_left[0][seg]
            for axis_bins, axis_last in zip(binned[1:], last_left[1:], strict=True):
                right |= axis_bins > axis_last[seg]

            splits = plane >= 0
            if not splits.all():  # all of a node's centroids in one bin along every axis
                held = splits[seg]
                rest.append((prims[~held], ids[~splits], (np.cumsum(~splits) - 1)[seg[~held]]))
                prims, right, seg = prims[held], right[held], (np.cumsum(splits) - 1)[seg[held]]
                centroids, corners = (np.compress(held, a, axis=1) for a in (centroids, corners))
                ids, sizes, left_sizes = ids[splits], sizes[splits], left_sizes[splits]
            ids, sizes, kept, seg = self.split(ids, sizes, left_sizes, prims, seg, right)
            small = sizes <= SMALL_NODE_SIZE
            if small.any():
                to_small = small[seg]
                rest.append((prims[kept][to_small], ids[small],
                             (np.cumsum(small) - 1)[seg[to_small]]))
                kept[kept] = ~to_small
                seg = (np.cumsum(~small) - 1)[seg[~to_small]]
                ids, sizes = ids[~small], sizes[~small]
            if not kept.all():
                prims = prims[kept]
                centroids, corners = (np.compress(kept, a, axis=1) for a in (centroids, corners))
            cmin = np.full((3, ids.size), np.inf, dtype=np.float32)
            cmax = np.full((3, ids.size), -np.inf, dtype=np.float32)
            for axis_min, axis_max, values in zip(cmin, cmax, centroids, strict=True):
                np.minimum.at(axis_min, seg, values)
                np.maximum.at(axis_max, seg, values)
        return rest

    def midpoint_splits(self, prims: np.ndarray, ids: np.ndarray, seg: np.ndarray) -> None:
        """Split the given nodes and their descendants at the middle of their centroids'
        bounds along its longest axis, one tree level per pass."""
        # Twice the centroids, exact.
        centroids = np.take(self.lower, prims, axis=1).astype(np.float64)
        centroids += np.take(self.upper, prims, axis=1)
        sizes = np.bincount(seg, minlength=ids.size)
        while ids.size:
            nodes = ids.size
            cmin = np.full((3, nodes), np.inf)
            cmax = np.full((3, nodes), -np.inf)
            for axis_min, axis_max, values in zip(cmin, cmax, centroids, strict=True):
                np.minimum.at(axis_min, seg, values)
                np.maximum.at(axis_max, seg, values)
            axis = np.argmax(cmax - cmin, axis=0)
            low, high = cmin[axis, np.arange(nodes)], cmax[axis, np.arange(nodes)]
            middle = (low + high) * 0.5
            # Where low and high are adjacent floats the middle can round up onto high:
            # then split just above low.
            middle = np.where(middle < high, middle, low)
            right = centroids.ravel()[axis[seg] * seg.size + np.arange(seg.size)] > middle[seg]

            same = low == high  # the longest axis has no extent: identical centroids
            if same.any():
                at = same[seg]
                self.leaves(ids[same], sizes[same], prims[at], ids[seg[at]])
                prims, right, seg = prims[~at], right[~at], (np.cumsum(~same) - 1)[seg[~at]]
                centroids = np.compress(~at, centroids, axis=1)
                ids, sizes = ids[~same], sizes[~same]
            left_sizes = sizes - np.bincount(seg[right], minlength=ids.size)
            ids, sizes, kept, seg = self.split(ids, sizes, left_sizes, prims, seg, right)
            prims, centroids = prims[kept], np.compress(kept, centroids, axis=1)

    def finish(self) -> Bvh:
        nodes = self.nodes
        first, count = self.first[:nodes], self.count[:nodes]
        leaves = np.flatnonzero(count)
        first[leaves] = np.cumsum(count[leaves]) - count[leaves]
        lower = np.full((3, nodes), np.inf, dtype=np.float32)
        upper = np.full((3, nodes), -np.inf, dtype=np.float32)
        for node_min, node_max, prim_min, prim_max in zip(lower, upper, self.lower, self.upper,
                                                          strict=True):
            np.minimum.at(node_min, self.leaf_of, prim_min)
            np.maximum.at(node_max, self.leaf_of, prim_max)
        # A pass's children are split only by later passes: fill boxes from the last up.
        for parents, base in reversed(self.splits):
            left = base + 2 * np.arange(parents.size)
            lower[:, parents] = np.minimum(lower[:, left], lower[:, left + 1])
            upper[:, parents] = np.maximum(upper[:, left], upper[:, left + 1])
        # Leaves in id order, as `first` counts them: a sort of (leaf, primitive) pairs
        # packed into one integer each is a plain sort, much faster than an argsort.
        pairs = self.leaf_of.astype(np.uint64) << np.uint64(32)
        pairs |= np.arange(pairs.size, dtype=np.uint64)
        pairs.sort()
        order = pairs & np.uint64(0xFFFFFFFF)
        return _frozen(lower.T, upper.T, first, count, order)


def _bin_indices(centroids: np.ndarray, seg: np.ndarray, cmin: np.ndarray, cmax: np.ndarray,
                 bins: int) -> np.ndarray:
    """(3, A) bin of each centroid along each axis, the bins dividing its node's centroid
    bounds; a node's least centroid falls into bin 0, its greatest into bin bins - 1."""
    extent = (cmax - cmin).astype(np.float64)
    scale = np.divide(bins, extent, out=np.zeros_like(extent), where=extent > 0)
    # Extents under bins / FLOAT32_MAX would overflow a float32 scale; clamped, such a
    # node's centroids just leave its upper bins empty.
    scale = np.minimum(scale, _FLOAT32_MAX).astype(np.float32)
    binned = np.empty(centroids.shape, dtype=np.int32)
    work = np.empty(seg.size, dtype=np.float32)
    for out, values, low, factor in zip(binned, centroids, cmin, scale, strict=True):
        np.subtract(values, low[seg], out=work)
        work *= factor[seg]
        out[...] = work
    np.minimum(binned, bins - 1, out=binned)
    return binned


def _bin_boxes(binned: np.ndarray, seg: np.ndarray, nodes: int, bins: int,
               corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each bin's box, (6, 3 axes, bins, S) as in :func:`_half_area`, and primitive count,
    (3, bins, S), for S nodes: nodes last, so that passes over the bins run along them."""
    # While nodes are few, bin all three axes at once into a grid of cells and reduce it
    # along two axes for each: a third of the scattered updates, as long as the grid has
    # no more cells than primitives and stays in cache.
    grid3 = nodes * bins**3 <= min(seg.size, _GRID_CELLS)
    groups = ((0, 1, 2),) if grid3 else ((0,), (1,), (2,))
    boxes = np.empty((6, 3, bins, nodes), dtype=np.float32)
    counts = np.empty((3, bins, nodes), dtype=np.int64)
    for axes in groups:
        keys = binned[axes[0]].astype(np.int64)
        for axis in axes[1:]:
            keys *= bins
            keys += binned[axis]
        keys *= nodes
        keys += seg
        shape = (bins,) * len(axes) + (nodes,)
        cells = np.bincount(keys, minlength=math.prod(shape)).reshape(shape)
        grid = np.full((6, cells.size), np.inf, dtype=np.float32)
        for row, values in zip(grid, corners, strict=True):
            np.minimum.at(row, keys, values)
        grid = grid.reshape(6, *shape)
        for i, axis in enumerate(axes):
            others = tuple(j for j in range(len(axes)) if j != i)
            counts[axis] = cells.sum(axis=others)
            boxes[:, axis] = grid.min(axis=tuple(j + 1 for j in others))
    return boxes, counts


def _half_area(box: np.ndarray) -> np.ndarray:
    """Half the surface area of boxes stored as (lower x, y, z, -upper x, y, z) rows, in
    float64: float32 areas overflow for coordinates past ~1e19."""
    size = np.add(box[3:], box[:3], dtype=np.float64)  # lower - upper: the signs cancel
    return size[1] * (size[0] + size[2]) + size[2] * size[0]


def _best_planes(boxes: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, ...]:
    """The cheapest plane per node from its bins (see :func:`_bin_boxes`). Returns each
    node's axis, plane (the last bin on the left; -1 where no plane has primitives on both
    sides) and left count."""
    # Prefix and suffix boxes over the bins: a loop over bins, each step a pass over all
    # nodes (np.minimum.accumulate along an outer axis is several times slower).
    left, right = boxes.copy(), boxes.copy()
    for step in range(1, boxes.shape[2]):
        np.minimum(left[:, :, step - 1], left[:, :, step], out=left[:, :, step])
        np.minimum(right[:, :, -step], right[:, :, -step - 1], out=right[:, :, -step - 1])
    left, right = left[:, :, :-1], right[:, :, 1:]  # either side of each plane
    left_sizes = np.cumsum(counts, axis=1)[:, :-1]
    right_sizes = counts.sum(axis=1, keepdims=True) - left_sizes
    with np.errstate(invalid="ignore"):  # 0 primitives times an empty box's infinite area
        cost = left_sizes * _half_area(left) + right_sizes * _half_area(right)
    cost = np.where((left_sizes > 0) & (right_sizes > 0), cost, np.inf)
    planes, nodes = cost.shape[1], cost.shape[2]
    flat = cost.reshape(3 * planes, nodes)
    best = np.argmin(flat, axis=0)
    axis, plane = np.divmod(best, planes)
    sizes = left_sizes[axis, plane, np.arange(nodes)]
    plane[np.isinf(flat[best, np.arange(nodes)])] = -1
    return axis, plane, sizes


def _frozen(lower: np.ndarray, upper: np.ndarray, first: np.ndarray, count: np.ndarray,
            order: np.ndarray) -> Bvh:
    arrays = (
        np.ascontiguousarray(lower, dtype=np.float32),
        np.ascontiguousarray(upper, dtype=np.float32),
        np.ascontiguousarray(first, dtype=np.uint32),
        np.ascontiguousarray(count, dtype=np.uint32),
        np.ascontiguousarray(order, dtype=np.uint32),
    )
    for array in arrays:
        array.setflags(write=False)
    return Bvh(*arrays)


def _check_count(name: str, value: object, least: int, most: int | None = None) -> int:
    valid = isinstance(value, int | np.integer) and not isinstance(value, bool) \
        and least <= value and (most is None or value <= most)
    if not valid:
        bounds = f"from {least} to {most}" if most is not None else f"of at least {least}"
        raise ValueError(f"{name} must be an integer {bounds}, got {value!r}")
    return int(value)


def build_bvh(lower: np.ndarray, upper: np.ndarray, leaf_size: int = 4, bins: int = 16) -> Bvh:
    """A BVH over primitives given by their boxes, ``lower`` and ``upper`` (P, 3) each,
    finite (converted to float32); primitive i is row i.

    SAH with binned centroids, ``bins`` (2 to :data:`MAX_BINS`) bins per axis and all three
    axes evaluated, split into leaves of at most ``leaf_size`` primitives; a node whose
    centroids all coincide becomes a leaf whatever its size. Nodes of at most
    :data:`SMALL_NODE_SIZE` primitives are split at their centroids' midpoint instead (see
    the module docstring). Raises ValueError for invalid arguments.
    """
    leaf_size = _check_count("leaf_size", leaf_size, 1)
    bins = _check_count("bins", bins, 2, MAX_BINS)
    lower = np.asarray(lower, dtype=np.float32)
    upper = np.asarray(upper, dtype=np.float32)
    if lower.ndim != 2 or lower.shape[1] != 3 or upper.shape != lower.shape:
        raise ValueError(f"lower and upper must both have shape (P, 3), got {lower.shape} "
                         f"and {upper.shape}")
    primitives = lower.shape[0]
    if primitives >= _MAX_PRIMITIVES:
        raise ValueError(f"at most {_MAX_PRIMITIVES - 1} primitives, got {primitives}")
    if not (np.isfinite(lower).all() and np.isfinite(upper).all()):
        raise ValueError("primitive boxes must be finite")
    if primitives == 0:
        empty = np.zeros(1, dtype=np.uint32)
        return _frozen(np.full((1, 3), np.inf), np.full((1, 3), -np.inf), empty, empty,
                       np.zeros(0, dtype=np.uint32))
    # Component-major: each coordinate a contiguous row for the per-primitive passes.
    builder = _Builder(np.ascontiguousarray(lower.T), np.ascontiguousarray(upper.T),
                       leaf_size, bins)
    everything = np.arange(primitives)
    root = np.zeros(1, dtype=np.int64)
    if primitives <= leaf_size:
        builder.leaves(root, np.array([primitives]), everything, root)
    elif primitives <= SMALL_NODE_SIZE:
        builder.midpoint_splits(everything, root, np.zeros(primitives, dtype=np.int64))
    else:
        rest = builder.binned_sah()
        if rest:
            # Each batch's node indices count from the end of the batches before it.
            offsets = np.cumsum([0] + [ids.size for _, ids, _ in rest[:-1]])
            builder.midpoint_splits(
                np.concatenate([prims for prims, _, _ in rest]),
                np.concatenate([ids for _, ids, _ in rest]),
                np.concatenate([seg + at for (_, _, seg), at in zip(rest, offsets, strict=True)]),
            )
    return builder.finish()


def triangle_bounds(positions: np.ndarray, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3) lower and upper corners of each triangle of an indexed mesh: ``positions``
    (N, 3), ``indices`` flat, three per triangle."""
    positions = np.asarray(positions, dtype=np.float32)
    indices = np.asarray(indices).reshape(-1)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3), got {positions.shape}")
    if indices.size % 3:
        raise ValueError(f"index count must be a multiple of 3, got {indices.size}")
    corners = np.take(positions, indices.reshape(-1, 3).T, axis=0)  # (3 corners, T, 3)
    lower = np.minimum(np.minimum(corners[0], corners[1]), corners[2])
    upper = np.maximum(np.maximum(corners[0], corners[1]), corners[2])
    return lower, upper


# Weak: a mesh the scene drops takes its tree with it.
_mesh_bvhs: weakref.WeakKeyDictionary[MeshData, Bvh] = weakref.WeakKeyDictionary()


# Bytes per triangle a mesh's BVH keeps (its tree, and the ray tracer's packed triangles
# and nodes, on the CPU and the GPU) and passes through while it is built (the binned SAH's
# temporaries): measured on a level-8 sphere and a torus of 1M triangles (README, "Memory
# budget"), rounded up.
BVH_KEPT_PER_TRIANGLE = 150
BVH_BUILDING_PER_TRIANGLE = 200


def mesh_bvh(mesh: MeshData) -> Bvh:
    """The BVH over a mesh's triangles (primitive i is triangle i), built on first use and
    cached for as long as the mesh lives; its memory is reserved first on the active
    budget (wgshlb.budget, which raises BudgetError)."""
    bvh = _mesh_bvhs.get(mesh)
    if bvh is None:
        triangles = mesh.indices.size // 3
        budget.reserve(("bvh", mesh), f"the BVH of a mesh of {triangles} triangles",
                       BVH_KEPT_PER_TRIANGLE * triangles, BVH_BUILDING_PER_TRIANGLE * triangles)
        bvh = build_bvh(*triangle_bounds(mesh.positions, mesh.indices))
        _mesh_bvhs[mesh] = bvh
    return bvh


def levels(bvh: Bvh) -> int:
    """The number of node levels from the root to the deepest leaf (1 for a lone leaf):
    what bounds a traversal stack, which holds at most this many nodes at a time."""
    frontier = np.zeros(1, np.intp)
    count = 0
    while len(frontier):
        count += 1
        inner = frontier[bvh.count[frontier] == 0]
        frontier = np.concatenate([bvh.first[inner], bvh.first[inner] + 1]).astype(np.intp)
    return count
