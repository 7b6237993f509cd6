"""Bounding volume hierarchy over triangles: a binned-SAH build on the host, vectorized per level.

The tree is built breadth first: every node still open at one depth is split in one pass of array
operations (centroid bounds and bin statistics by ``reduceat``/``bincount`` over the contiguous
triangle ranges of the nodes), so Python loops over depth (≈ log₂ F levels), never over nodes.
Splits minimize the surface area heuristic over ``BINS`` bins per axis; a node whose centroids
all coincide is cut at its middle position; a node becomes a leaf when it holds at most
``LEAF_SIZE`` triangles or when no split beats testing its triangles directly.

Binary layout (``BVH.nodes``): node ``i`` is 8 float32 ``(min.x, min.y, min.z, a, max.x, max.y,
max.z, count)`` where ``a`` and ``count`` are int32 bit patterns; an inner node has ``count = 0``
and its children at ``a`` and ``a + 1``; a leaf holds triangles ``a .. a + count − 1`` of the BVH
order. Triangle ``k`` of that order is stored as its three vertices (9 float32) and its original
index.

Eight-wide layout (``BVH.wide_nodes``, what ``kernels/raycast.cl`` walks): the binary tree
collapsed so that each node holds up to ``WIDTH`` = 8 children, found by opening the child of
largest surface area until eight remain or all are leaves (Wald et al. 2008; Embree's BVH8).
Node ``i`` is ``NODE_FLOATS`` = 64 float32: ``lower.x[8], lower.y[8], lower.z[8], upper.x[8],
upper.y[8], upper.z[8]`` of the children, then eight int32 child items (bit patterns): ``≥ 0`` a
wide node, ``EMPTY`` an unused slot, otherwise a leaf ``−1 − (first·32 + count)``; the last 8
floats are zero (a node is 256 bytes, four cache lines). Wide node 0 is the root (a tree of one
leaf is one root with a single leaf child), so a box test of eight children costs a few float8
operations.

Leaves as Triangle4 blocks (``BVH.blocks``, Embree's layout), what the kernels test: a leaf's
``count`` (≤ 16) triangles, consecutive in the BVH order, fill the lanes of ``⌈count/4⌉``
consecutive blocks in that order, the last one padded. Block ``b`` is 40 float32: for vertex
``m`` = 0, 1, 2 and axis ``c`` = x, y, z, the four triangles' coordinate at ``(3m + c)·4 + lane``,
then the four lanes' BVH-order triangle indices (int32 bit patterns, ``−1`` in a padded lane; a
padded lane repeats the leaf's last triangle, finite numbers the kernel computes with and then
masks by ``count``). The leaves' blocks follow the order of their first triangles. So a ray meets
four triangles with float4 operations on 16-byte loads (``kernels/raycast.h``, ``hit_block``).
``BVH.wide_nodes`` keeps leaves as triangle ranges (``first`` a triangle index); the node array
the kernels walk (``block_leaf_nodes``, made when the tree is uploaded) is the same but for its
leaf items, ``−1 − (first block·32 + count)``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import InvalidDataError, UsageError

__all__ = [
    "BINS",
    "LEAF_SIZE",
    "MAX_LEAF_SIZE",
    "TRAVERSAL_COST",
    "INTERSECTION_COST",
    "MAX_DEPTH",
    "EMPTY",
    "BVH",
    "stack_size",
    "stack_sizes",
    "check_mesh_arrays",
    "METHODS",
    "build",
    "collapse_to_wide",
    "WIDTH",
    "NODE_FLOATS",
    "collapse_tree",
    "BLOCK_FLOATS",
    "triangle_blocks",
    "block_leaf_nodes",
    "morton_keys",
    "build_lbvh",
]

#: Bins per axis of the SAH split search.
BINS = 16
#: A node with at most this many triangles is a leaf.
LEAF_SIZE = 4
#: Largest leaf made when no split helps (beyond it, nodes are split whatever the SAH says).
MAX_LEAF_SIZE = 16
#: SAH costs of one node visit and one triangle test, relative.
TRAVERSAL_COST, INTERSECTION_COST = 1.0, 1.0
#: Deepest tree the traversal stack can walk (kernels/raycast.cl STACK_SIZE bounds it).
MAX_DEPTH = 60
#: Children per wide node, and float32 words per wide node (boxes, items, padding).
WIDTH, NODE_FLOATS = 8, 64
#: An unused child slot of a wide node.
EMPTY = -(2**31)


@dataclasses.dataclass(eq=False)
class BVH:
    """A built hierarchy: host arrays, and device buffers once a queue has used them.

    Attributes
    ----------
    nodes : (K, 8) float32 ndarray
        The flat node layout of the module docstring.
    triangles : (F, 9) float32 ndarray
        Vertices of the triangles in BVH order.
    triangle_ids : (F,) int32 ndarray
        Original index of each triangle of the BVH order.
    depth : int
        Levels of the tree (the root alone is depth 1).
    wide_nodes : (W, 64) float32 ndarray
        The eight-wide tree, its leaves BVH-order triangle ranges (module docstring).
    blocks : (B, 40) float32 ndarray
        The leaves' triangles as Triangle4 blocks (module docstring).
    """

    nodes: np.ndarray
    triangles: np.ndarray
    triangle_ids: np.ndarray
    depth: int
    wide_nodes: np.ndarray | None = None  # collapse_to_wide(nodes) when not given
    wide_depth: int = 0
    blocks: np.ndarray | None = None  # triangle_blocks(wide_nodes, triangles) when not given
    _device: dict = dataclasses.field(default_factory=dict, repr=False)

    def __post_init__(self):
        if self.wide_nodes is None:
            self.wide_nodes, self.wide_depth = collapse_to_wide(self.nodes)
        if self.blocks is None:
            self.blocks = triangle_blocks(self.wide_nodes, self.triangles)

    @property
    def stack_size(self) -> int:
        """Traversal stack entries this tree needs: 7 waiting siblings per wide level + 1, rounded
        up to a multiple of 64 (a small private stack is measurably faster on PoCL; the rounding
        keeps the program variants few: 64 serves trees up to 9 wide levels deep)."""
        return stack_size(self.wide_depth)

    @property
    def node_count(self) -> int:
        return len(self.nodes)

    @property
    def triangle_count(self) -> int:
        return len(self.triangle_ids)

    def node_fields(self):
        """``(lower (K, 3), upper (K, 3), first_or_child (K,), count (K,))`` of the node array."""
        ints = self.nodes.view(np.int32)
        return self.nodes[:, 0:3], self.nodes[:, 4:7], ints[:, 3], ints[:, 7]

    def device_buffers(self, queue):
        """``(block_leaf_nodes(wide_nodes), blocks, triangle_ids)`` as pyopencl buffers on
        ``queue``'s context, cached: what the kernels walk."""
        buffers = self._device.get(queue.context)
        if buffers is None:
            import pyopencl as cl

            flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
            buffers = tuple(
                cl.Buffer(queue.context, flags, hostbuf=np.ascontiguousarray(array))
                for array in (block_leaf_nodes(self.wide_nodes), self.blocks, self.triangle_ids)
            )
            self._device[queue.context] = buffers
        return buffers


def stack_size(wide_depth: int) -> int:
    """``BVH.stack_size`` of a tree of ``wide_depth`` levels of wide nodes."""
    return ((WIDTH - 1) * wide_depth + 1 + 63) // 64 * 64


def stack_sizes() -> list[int]:
    """Every ``stack_size`` a tree can have, smallest first: a wide level holds at least one
    binary level, the SAH build stops at ``MAX_DEPTH`` and an LBVH's hierarchy splits at a later
    bit of its 62-bit keys on each level down, so no tree has more than 62 wide levels."""
    return sorted({stack_size(depth) for depth in range(1, max(MAX_DEPTH, 62) + 1)})


def check_mesh_arrays(positions, indices):
    """Positions as (V, 3) float32 and indices as (F, 3) int32, or a clear error."""
    positions = np.asarray(positions)
    indices = np.asarray(indices)
    if positions.ndim != 2 or positions.shape[1] != 3 or len(positions) == 0:
        raise UsageError(f"positions must be a non-empty (V, 3) array, not shape {positions.shape}")
    if indices.ndim != 2 or indices.shape[1] != 3 or len(indices) == 0:
        raise UsageError(f"indices must be a non-empty (F, 3) array, not shape {indices.shape}")
    if not np.issubdtype(indices.dtype, np.integer):
        raise UsageError(f"indices must be integers, not {indices.dtype}")
    if indices.min() < 0 or indices.max() >= len(positions):
        raise InvalidDataError(f"indices must lie in 0..{len(positions) - 1}")
    positions = positions.astype(np.float32)
    if not np.isfinite(positions).all():
        raise InvalidDataError("positions must be finite (found NaN or infinity)")
    if len(indices) >= 2**31 // 2:
        raise UsageError(f"{len(indices):,} triangles are more than one BVH holds")
    return positions, indices.astype(np.int32)


def _surface_area(lower, upper):
    extent = np.maximum(upper - lower, 0)
    return 2 * (extent[..., 0] * extent[..., 1] + extent[..., 1] * extent[..., 2] + extent[..., 2] * extent[..., 0])


def _prefix_boxes(counts, lower, upper, reverse):
    """Running counts and boxes over the bins (last axis but one), from the left or the right."""
    if reverse:
        counts, lower, upper = counts[..., ::-1], lower[..., ::-1, :], upper[..., ::-1, :]
    counts = np.cumsum(counts, axis=-1)
    lower = np.minimum.accumulate(lower, axis=-2)
    upper = np.maximum.accumulate(upper, axis=-2)
    if reverse:
        counts, lower, upper = counts[..., ::-1], lower[..., ::-1, :], upper[..., ::-1, :]
    return counts, lower, upper


#: BVH builders.
METHODS = {
    "lbvh": "linear BVH (Karras 2012): Morton order, hierarchy kernel; ≈ 5× faster to build (default)",
    "sah": "binned surface area heuristic on the host (NumPy): traversal as fast as the LBVH's on the "
    "torus (measured), slower to build; may traverse faster on irregular meshes",
}


def build(positions, indices, *, method="lbvh", backend=None, queue=None) -> BVH:
    """A BVH over the triangles ``positions[indices]``, eight-wide for the traversal kernel.

    Parameters
    ----------
    positions : (V, 3) array_like
        Vertex positions (stored as float32).
    indices : (F, 3) array_like of int
        Triangles; degenerate ones are kept (no ray hits them).
    method : {"lbvh", "sah"}
        See ``METHODS`` (measured by ``normaltools bench --only rendering``: on the 50k-triangle
        torus the two trees trace 1024² rays equally fast within the noise, and the LBVH builds ≈ 5× faster).
    backend : {"auto", "opencl", "numpy"}, optional
        Where the LBVH hierarchy is built (the SAH build is NumPy).
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    BVH
    """
    if method == "lbvh":
        return build_lbvh(positions, indices, backend=backend, queue=queue)
    if method != "sah":
        raise UsageError(f"method must be one of {', '.join(METHODS)}, not {method!r}")
    return _build_sah(positions, indices)


def _build_sah(positions, indices) -> BVH:
    positions, indices = check_mesh_arrays(positions, indices)
    corners = positions[indices]  # (F, 3, 3)
    tri_lower = corners.min(axis=1)
    tri_upper = corners.max(axis=1)
    centroids = (tri_lower.astype(np.float64) + tri_upper) * 0.5
    count_all = len(indices)
    order = np.arange(count_all, dtype=np.int64)

    capacity = 2 * count_all
    lower = np.empty((capacity, 3), np.float32)
    upper = np.empty((capacity, 3), np.float32)
    first = np.zeros(capacity, np.int32)
    count = np.zeros(capacity, np.int32)
    node_total = 1
    # Open nodes at the current depth: id, start into ``order``, triangle count.
    open_ids = np.array([0])
    open_start = np.array([0])
    open_count = np.array([count_all])
    depth = 0
    while len(open_ids):
        depth += 1
        segment = np.repeat(np.arange(len(open_ids)), open_count)
        positions_open = _ranges(open_start, open_count)
        triangles = order[positions_open]
        offsets = np.concatenate([[0], np.cumsum(open_count)[:-1]])
        lower[open_ids] = np.minimum.reduceat(tri_lower[triangles], offsets, axis=0)
        upper[open_ids] = np.maximum.reduceat(tri_upper[triangles], offsets, axis=0)
        c = centroids[triangles]
        c_low = np.minimum.reduceat(c, offsets, axis=0)
        c_high = np.maximum.reduceat(c, offsets, axis=0)
        extent = c_high - c_low

        nodes = len(open_ids)
        scale = np.where(extent > 0, BINS / np.where(extent > 0, extent, 1), 0)
        bins = np.clip(((c - c_low[segment]) * scale[segment]).astype(np.int64), 0, BINS - 1)
        costs = np.full((nodes, 3, BINS - 1), np.inf)
        for axis in range(3):
            key = segment * BINS + bins[:, axis]
            bin_count = np.bincount(key, minlength=nodes * BINS).reshape(nodes, BINS)
            bin_lower = np.full((nodes * BINS, 3), np.inf, np.float32)
            bin_upper = np.full((nodes * BINS, 3), -np.inf, np.float32)
            # Per-bin boxes: sort by bin, reduce each run (faster than ufunc.at).
            by_bin = np.argsort(key, kind="stable")
            sorted_key = key[by_bin]
            starts = np.flatnonzero(np.concatenate([[True], sorted_key[1:] != sorted_key[:-1]]))
            occupied = sorted_key[starts]
            bin_lower[occupied] = np.minimum.reduceat(tri_lower[triangles[by_bin]], starts, axis=0)
            bin_upper[occupied] = np.maximum.reduceat(tri_upper[triangles[by_bin]], starts, axis=0)
            bin_lower = bin_lower.reshape(nodes, BINS, 3)
            bin_upper = bin_upper.reshape(nodes, BINS, 3)
            left_n, left_lo, left_hi = _prefix_boxes(bin_count, bin_lower, bin_upper, False)
            right_n, right_lo, right_hi = _prefix_boxes(bin_count, bin_lower, bin_upper, True)
            left_n, right_n = left_n[:, :-1], right_n[:, 1:]
            cost = (
                _surface_area(left_lo[:, :-1], left_hi[:, :-1]) * left_n
                + _surface_area(right_lo[:, 1:], right_hi[:, 1:]) * right_n
            )
            valid = (left_n > 0) & (right_n > 0) & (extent[:, axis : axis + 1] > 0)
            costs[:, axis] = np.where(valid, cost, np.inf)
        flat = costs.reshape(nodes, -1)
        best = np.argmin(flat, axis=1)
        best_cost = flat[np.arange(nodes), best]
        best_axis, best_bin = best // (BINS - 1), best % (BINS - 1)
        area = np.maximum(_surface_area(lower[open_ids], upper[open_ids]), 1e-30)
        split_cost = TRAVERSAL_COST + INTERSECTION_COST * best_cost / area
        leaf_cost = INTERSECTION_COST * open_count
        has_split = np.isfinite(best_cost)
        make_leaf = (open_count <= LEAF_SIZE) | ((split_cost >= leaf_cost) & (open_count <= MAX_LEAF_SIZE))
        if depth >= MAX_DEPTH - 1 and not make_leaf.all():
            raise InvalidDataError("the BVH grew deeper than the traversal stack allows")
        # Leaves keep their range.
        first[open_ids[make_leaf]] = open_start[make_leaf]
        count[open_ids[make_leaf]] = open_count[make_leaf]

        # Partition the split nodes: SAH side, or the middle position where no SAH split exists.
        split = ~make_leaf
        local = np.arange(len(triangles)) - offsets[segment]
        by_sah = bins[np.arange(len(triangles)), best_axis[segment]] > best_bin[segment]
        by_middle = local >= open_count[segment] // 2
        right_side = np.where(has_split[segment], by_sah, by_middle)
        moving = split[segment]
        key = segment * 2 + right_side
        region = positions_open[moving]
        order[region] = triangles[moving][np.argsort(key[moving], kind="stable")]

        right_counts = np.bincount(segment[moving & right_side], minlength=nodes)
        left_counts = open_count - right_counts
        splitting = np.flatnonzero(split)
        children = node_total + 2 * np.arange(len(splitting))
        first[open_ids[splitting]] = children
        count[open_ids[splitting]] = 0
        node_total += 2 * len(splitting)
        open_ids = np.stack([children, children + 1], axis=1).ravel()
        open_start = np.stack([open_start[splitting], open_start[splitting] + left_counts[splitting]], axis=1).ravel()
        open_count = np.stack([left_counts[splitting], right_counts[splitting]], axis=1).ravel()

    nodes = np.empty((node_total, 8), np.float32)
    nodes[:, 0:3] = lower[:node_total]
    nodes[:, 4:7] = upper[:node_total]
    ints = nodes.view(np.int32)
    ints[:, 3] = first[:node_total]
    ints[:, 7] = count[:node_total]
    triangles = np.ascontiguousarray(corners[order].reshape(-1, 9))
    return BVH(nodes=nodes, triangles=triangles, triangle_ids=order.astype(np.int32), depth=depth)


def _ranges(starts, counts):
    """Concatenated ``arange(s, s + c)`` for each pair, without a Python loop."""
    total = int(np.sum(counts))
    offsets = np.repeat(np.asarray(starts) - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    return np.arange(total) + offsets


def _leaf_item(first, count):
    return -1 - (int(first) * 32 + int(count))


def collapse_to_wide(nodes):
    """The eight-wide node array of a binary node array (layout in the module docstring) and the
    wide tree's depth (levels of wide nodes)."""
    ints = nodes.view(np.int32)
    first, count = ints[:, 3], ints[:, 7]
    return collapse_tree(nodes[:, 0:3], nodes[:, 4:7], first, first + 1, first, count)


def collapse_tree(lower, upper, left, right, first, count):
    """Collapse any binary tree to the eight-wide layout; node 0 is the root, node k is a leaf of
    triangles ``first[k] .. first[k] + count[k] − 1`` where ``count[k] > 0``, else its children
    are ``left[k]`` and ``right[k]``. Returns ``(wide_nodes, wide_depth)``.

    Breadth first, one level of wide nodes at a time (vectorized): each wide node starts from its
    binary node's children (or the leaf itself) and, while it has fewer than eight, replaces its
    inner child of largest surface area (the first on ties) by that child's two children; inner
    children become the next level's wide nodes in slot order, so wide nodes are numbered in
    breadth-first order.
    """
    if first.max(initial=0) >= 2**26 or count.max(initial=0) >= 32:
        raise InvalidDataError("too many triangles for the wide node encoding")
    left = np.asarray(left, np.int64)
    right = np.asarray(right, np.int64)
    count = np.asarray(count)
    first = np.asarray(first)
    # only inner nodes' areas are ever compared (leaves are never expanded): the rest stay 0
    area = np.zeros(len(count), np.float64)
    expandable = np.flatnonzero(count == 0)
    area[expandable] = _surface_area(lower[expandable].astype(np.float64), upper[expandable].astype(np.float64))
    records = []
    level_nodes = np.zeros(1, np.int64)  # binary nodes that become this level's wide nodes
    next_index = 1  # wide index of the next level's first node
    depth = 0
    while len(level_nodes):
        depth += 1
        n = len(level_nodes)
        children = np.full((n, WIDTH), -1, np.int64)
        leaf = count[level_nodes] > 0
        children[leaf, 0] = level_nodes[leaf]
        children[~leaf, 0] = left[level_nodes[~leaf]]
        children[~leaf, 1] = right[level_nodes[~leaf]]
        size = np.where(leaf, 1, 2)
        for _ in range(WIDTH - 2):
            valid = children >= 0
            inner = valid & (count[np.maximum(children, 0)] == 0)
            grow = (size < WIDTH) & inner.any(axis=1)
            if not grow.any():
                break
            scores = np.where(inner, area[np.maximum(children, 0)], -np.inf)
            position = np.argmax(scores, axis=1)
            rows = np.flatnonzero(grow)
            widest = children[rows, position[rows]]
            expanded = children[rows].copy()
            slots = np.arange(WIDTH)
            pos = position[rows][:, None]
            # [.. before, left, right, after ..]: entries after the position move right by one
            shifted = np.where(slots[None, :] > pos + 1, expanded[:, np.maximum(slots - 1, 0)], expanded)
            shifted[np.arange(len(rows)), position[rows]] = left[widest]
            shifted[np.arange(len(rows)), position[rows] + 1] = right[widest]
            children[rows] = shifted
            size[rows] += 1
        valid = children >= 0
        safe = np.maximum(children, 0)
        is_leaf = valid & (count[safe] > 0)
        is_inner = valid & ~is_leaf
        record = np.zeros((n, NODE_FLOATS), np.float32)
        for axis in range(3):
            record[:, axis * WIDTH : (axis + 1) * WIDTH] = np.where(valid, lower[safe, axis], 0)
            record[:, (3 + axis) * WIDTH : (4 + axis) * WIDTH] = np.where(valid, upper[safe, axis], 0)
        inner_order = np.cumsum(is_inner.ravel()).reshape(n, WIDTH) - 1 + next_index
        leaf_item = -1 - (first[safe].astype(np.int64) * 32 + count[safe].astype(np.int64))
        items = np.where(is_leaf, leaf_item, np.where(is_inner, inner_order, EMPTY)).astype(np.int32)
        record.view(np.int32)[:, _ITEMS] = items
        records.append(record)
        level_nodes = children[is_inner]  # row-major: node order, then slot order
        next_index += len(level_nodes)
    return np.concatenate(records), depth


#: Where a wide node's child items lie among its words.
_ITEMS = slice(6 * WIDTH, 7 * WIDTH)

#: float32 words of one Triangle4 block: 36 coordinates (3 vertices × 3 axes × 4 lanes), 4 indices.
BLOCK_FLOATS = 40


def _leaf_blocks(items):
    """The leaves among wide-node ``items`` (int32, triangle-range leaves) and where their blocks
    go: ``(is_leaf mask, first triangle, count, first block)``, the leaves' blocks consecutive in
    the order of their first triangle (so consecutive leaves of the BVH order lie side by side)."""
    is_leaf = (items < 0) & (items != EMPTY)
    code = -1 - items[is_leaf].astype(np.int64)
    first, count = code >> 5, code & 31
    if len(code) and count.max() > 16:
        raise InvalidDataError("a leaf holds more than 16 triangles (four Triangle4 blocks)")
    order = np.argsort(first, kind="stable")
    first_block = np.empty_like(first)
    first_block[order] = np.concatenate([[0], np.cumsum((count[order] + 3) // 4)[:-1]])
    return is_leaf, first, count, first_block


def triangle_blocks(wide_nodes, triangles):
    """The Triangle4 blocks of a wide tree's leaves (layout in the module docstring), (B, 40)
    float32: ``wide_nodes`` with leaves of BVH-order triangle ranges, ``triangles`` (F, 9) in that
    order. Lane l of a leaf's block j holds its triangle 4j + l, or (padding) its last one."""
    _, first, count, first_block = _leaf_blocks(np.asarray(wide_nodes).view(np.int32)[:, _ITEMS])
    leaf_blocks = (count + 3) // 4
    total = int(leaf_blocks.sum())
    owner = np.repeat(np.arange(len(first)), leaf_blocks)  # the leaf of each block, in item order
    starts = np.concatenate([[0], np.cumsum(leaf_blocks)[:-1]])
    within = np.arange(total) - starts[owner]  # block j of its leaf
    row = first_block[owner] + within
    offset = 4 * within[:, None] + np.arange(4)[None, :]  # (blocks, 4): the leaf's triangle
    real = offset < count[owner][:, None]
    tri = first[owner][:, None] + np.minimum(offset, count[owner][:, None] - 1)
    blocks = np.empty((total, BLOCK_FLOATS), np.float32)
    corners = np.asarray(triangles, np.float32).reshape(-1, 9)[tri]  # (blocks, 4 lanes, 9)
    blocks[row, :36] = corners.transpose(0, 2, 1).reshape(total, 36)  # (vertex, axis) then lane
    blocks.view(np.int32)[row, 36:40] = np.where(real, tri, -1)
    return blocks


def block_leaf_nodes(wide_nodes):
    """What the kernels walk: a copy of ``wide_nodes`` whose leaf items name their Triangle4
    blocks, ``−1 − (first block·32 + count)`` (module docstring)."""
    nodes = np.array(wide_nodes, np.float32, copy=True)
    items = nodes.view(np.int32)[:, _ITEMS]
    is_leaf, _, count, first_block = _leaf_blocks(items)
    if len(count) and first_block.max() >= 2**26:
        raise InvalidDataError("too many triangles for the Triangle4 leaf encoding")
    items[is_leaf] = (-1 - (first_block * 32 + count)).astype(np.int32)
    return nodes


# --- LBVH (Karras 2012) ---------------------------------------------------------------------------


def morton_keys(centroids, lower, upper):
    """64-bit sort keys: the 30-bit Morton code of each centroid in the scene box (10 bits per
    axis), shifted up 32, plus the triangle index (so every key is distinct, as Karras needs)."""
    extent = np.where(upper > lower, upper - lower, 1.0)
    cells = np.clip(((centroids - lower) / extent * 1024).astype(np.int64), 0, 1023).astype(np.uint64)

    def spread(x):  # 10 bits → every third bit of 30
        x = (x | (x << np.uint64(16))) & np.uint64(0x030000FF)
        x = (x | (x << np.uint64(8))) & np.uint64(0x0300F00F)
        x = (x | (x << np.uint64(4))) & np.uint64(0x030C30C3)
        x = (x | (x << np.uint64(2))) & np.uint64(0x09249249)
        return x

    code = (spread(cells[:, 0]) << np.uint64(2)) | (spread(cells[:, 1]) << np.uint64(1)) | spread(cells[:, 2])
    return (code << np.uint64(32)) | np.arange(len(centroids), dtype=np.uint64)


def _refit_boxes(leaf_lower, leaf_upper, child_left, child_right, node_first, node_size, leaf_size):
    """The boxes of the nodes of a binary tree over sorted leaves that a collapse can reach.

    Generic nodes are the ``len(child_left)`` inner nodes (root 0; children index this same
    numbering) then one leaf per row of ``leaf_lower``; node k covers leaves ``node_first[k] ..
    + node_size[k] − 1``. A node of at most ``leaf_size`` leaves takes the min/max of its leaves
    directly (it becomes a leaf of the wide tree, and the nodes below it are never read: their
    rows are left unset); every larger node is its two children's union, one tree level at a time
    (vectorized), deepest first. Min and max are exact, so each box is its leaves' min/max whatever
    the order. Returns ``(lower, upper)``, one row per node."""
    inner = len(child_left)
    lower = np.empty((inner + len(leaf_lower), 3), leaf_lower.dtype)
    upper = np.empty_like(lower)
    levels = []
    small = []
    level = np.zeros(1, np.int64)
    while len(level):
        large = node_size[level] > leaf_size
        small.append(level[~large])
        level = level[large]
        if len(level):
            levels.append(level)
            level = np.concatenate([child_left[level], child_right[level]])
    direct = np.concatenate(small)
    start, count = node_first[direct], node_size[direct]
    lower[direct], upper[direct] = leaf_lower[start], leaf_upper[start]
    for offset in range(1, leaf_size):
        more = np.flatnonzero(count > offset)
        rows, leaves = direct[more], start[more] + offset
        lower[rows] = np.minimum(lower[rows], leaf_lower[leaves])
        upper[rows] = np.maximum(upper[rows], leaf_upper[leaves])
    for level in reversed(levels):
        left, right = child_left[level], child_right[level]
        lower[level] = np.minimum(lower[left], lower[right])
        upper[level] = np.maximum(upper[left], upper[right])
    return lower, upper


def build_lbvh(positions, indices, *, backend=None, queue=None) -> BVH:
    """A linear BVH (Karras 2012): triangles sorted by the Morton code of their centroid, the
    hierarchy from the sorted codes (``kernels/raycast.cl`` ``lbvh_hierarchy`` on OpenCL, the same
    search in NumPy otherwise), subtrees of at most ``LEAF_SIZE`` triangles made leaves, boxes refitted bottom
    up (``_refit_boxes``), then collapsed eight-wide like the SAH tree.
    """
    from .. import runtime

    def numpy():
        from ..reference.raycast import karras_hierarchy

        return karras_hierarchy(keys)

    positions, indices = check_mesh_arrays(positions, indices)
    corners = positions[indices]
    # the corners' min and max pairwise (the same values as min(axis=1), without a strided reduce)
    tri_lower = np.minimum(np.minimum(corners[:, 0], corners[:, 1]), corners[:, 2])
    tri_upper = np.maximum(np.maximum(corners[:, 0], corners[:, 1]), corners[:, 2])
    centroids = (tri_lower.astype(np.float64) + tri_upper) * 0.5
    keys = morton_keys(centroids, centroids.min(axis=0), centroids.max(axis=0))
    order = np.argsort(keys)
    keys = np.ascontiguousarray(keys[order])
    count_all = len(keys)
    triangles = np.ascontiguousarray(corners[order].reshape(-1, 9))
    if count_all == 1:
        nodes = np.zeros((1, 8), np.float32)
        nodes[0, 0:3], nodes[0, 4:7] = tri_lower[0], tri_upper[0]
        nodes.view(np.int32)[0, 3], nodes.view(np.int32)[0, 7] = 0, 1
        return BVH(nodes=nodes, triangles=triangles, triangle_ids=order.astype(np.int32), depth=1)
    left, right, first, last = runtime.dispatch(
        backend, queue, opencl=lambda queue: _karras_opencl(queue, keys), numpy=numpy
    )
    # Generic nodes: internal 0 .. n−2, then leaves n−1 .. 2n−2 (one triangle each).
    inner = count_all - 1
    sorted_lower, sorted_upper = tri_lower[order], tri_upper[order]
    child_left = np.where(left >= 0, left, inner + (-1 - left))
    child_right = np.where(right >= 0, right, inner + (-1 - right))
    node_first = np.concatenate([first, np.arange(count_all)])
    size = np.concatenate([last - first + 1, np.ones(count_all, np.int64)])
    node_count = np.where(size <= LEAF_SIZE, size, 0)
    lower, upper = _refit_boxes(sorted_lower, sorted_upper, child_left, child_right, node_first, size, LEAF_SIZE)
    wide, wide_depth = collapse_tree(
        lower,
        upper,
        np.concatenate([child_left, -np.ones(count_all, np.int64)]),
        np.concatenate([child_right, -np.ones(count_all, np.int64)]),
        node_first,
        node_count,
    )
    nodes = np.zeros((0, 8), np.float32)  # the binary layout is not kept for an LBVH
    return BVH(
        nodes=nodes,
        triangles=triangles,
        triangle_ids=order.astype(np.int32),
        depth=wide_depth,
        wide_nodes=wide,
        wide_depth=wide_depth,
    )


def _karras_opencl(queue, keys):
    import pyopencl as cl

    from .. import runtime

    inner = len(keys) - 1
    mf = cl.mem_flags
    key_buffer = cl.Buffer(queue.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=keys)
    outputs = [np.empty(inner, np.int32) for _ in range(4)]
    buffers = [cl.Buffer(queue.context, mf.WRITE_ONLY, a.nbytes) for a in outputs]
    kernel = runtime.get_kernel(queue.context, "raycast", "lbvh_hierarchy")
    kernel.set_args(key_buffer, np.int32(len(keys)), *buffers)
    cl.enqueue_nd_range_kernel(queue, kernel, ((inner + 63) // 64 * 64,), None)
    for host, buffer in zip(outputs, buffers):
        cl.enqueue_copy(queue, host, buffer)
    queue.finish()
    return tuple(a.astype(np.int64) for a in outputs)
