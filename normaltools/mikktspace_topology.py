"""MikkTSpace's exact part, done on the host for every backend: welding corners, degenerate
triangles, edge neighbours, the groups around each vertex, and the assembly of the per-corner
result from the group sums (steps 1, 2, 4, 5 and 7 of ``normaltools.reference.mikktspace``).

Integer and sort work, plus the float32 group sums added in corner order as the original adds
them; no OpenCL (the floating-point steps 3 and 6 run in ``kernels/mikktspace.cl`` or in the
reference). Both backends share this module, so the kernel-vs-reference tests cannot see a bug
in it: tests/test_mikktspace.py holds the whole result of both against the original C
(tests/oracles.py), and tests/test_mikktspace_topology.py this module's steps on their own,
each against a straightforward version (a dictionary weld, a loop pairing the edges, the pair
list and SciPy's components).

Written for speed at a million triangles, since the host steps are most of the time: the
vertices are welded rather than the corners (``weld_indexed``), sort keys carry their index in
their low bits so that NumPy sorts plain integers (``_sort_with_index``), and the groups are
label propagation over each corner's two partners (``_fan_components``). ``weld`` is the
corner-level weld the tests compare with.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .frame_rules import FrameStatus

__all__ = [
    "FAN_ROUNDS",
    "IndexedTopology",
    "Topology",
    "assemble",
    "corner_arrays",
    "degenerate_triangles",
    "groups",
    "indexed_topology",
    "neighbours",
    "row_classes",
    "topology",
    "vertex_arrays",
    "weld",
    "weld_indexed",
]


class Topology(NamedTuple):
    """The host-side (NumPy, exact) part of MikkTSpace for a triangle list of ``F`` faces."""

    #: (F·3, 3) float32 corner positions, normals and (F·3, 2) uv.
    positions: np.ndarray
    normals: np.ndarray
    uv: np.ndarray
    #: (F·3,) int64 welded vertex id: the lowest corner index of the class.
    vertex: np.ndarray
    #: (F,) bool: two corners at equal positions.
    degenerate: np.ndarray


def corner_arrays(positions, normals, uv, indices):
    """The per-corner float32 arrays, −0 turned to +0 (the original compares floats with ``==``)."""
    indices = np.asarray(indices).reshape(-1)
    pick = lambda a: np.asarray(a, dtype=np.float32)[indices] + np.float32(0.0)  # noqa: E731
    return pick(positions), pick(normals), pick(uv)


def weld(positions, normals, uv):
    """(C,) welded vertex id of every corner: the lowest corner index with equal p, n and uv.

    Sort-based: the corners are ordered by a 64-bit hash of their 32 bytes (one argsort), and
    equal keys checked bit for bit; should two different keys share a hash (never seen), the
    exact lexicographic sort of all eight words is used instead.
    """
    count = len(positions)
    if count == 0:
        return np.zeros(0, np.int64)
    key = np.ascontiguousarray(np.concatenate([positions, normals, uv], axis=1)).view(np.uint64)  # (C, 4)
    with np.errstate(over="ignore"):
        mix = np.uint64(0x9E3779B97F4A7C15)
        hashed = key[:, 0] * mix
        for column in range(1, 4):
            hashed = (hashed ^ (hashed >> np.uint64(29)) ^ key[:, column]) * mix
    order = np.argsort(hashed, kind="stable")
    ordered = key[order]
    same_hash = hashed[order][1:] == hashed[order][:-1]
    same_key = (ordered[1:] == ordered[:-1]).all(axis=1)
    if (same_hash & ~same_key).any():  # a collision: the exact sort
        order = np.lexsort(key.T[::-1])
        ordered = key[order]
        same_key = (ordered[1:] == ordered[:-1]).all(axis=1)
    starts = np.ones(count, bool)
    starts[1:] = ~same_key
    start_index = np.flatnonzero(starts)
    representative = np.minimum.reduceat(order, start_index)
    class_of = np.cumsum(starts) - 1
    vertex = np.empty(count, np.int64)
    vertex[order] = representative[class_of]
    return vertex


def vertex_arrays(positions, normals, uv):
    """The per-vertex float32 arrays, −0 turned to +0 (``corner_arrays`` before the gather)."""
    convert = lambda a: np.asarray(a, dtype=np.float32) + np.float32(0.0)  # noqa: E731
    return convert(positions), convert(normals), convert(uv)


def _sort_with_index(keys, bits):
    """``(sorted keys, order)`` of non-negative int64 ``keys`` below ``2**bits``, ties in index
    order — ``np.argsort(keys, kind="stable")`` — or None when key and index do not fit in 63 bits.

    The index is packed into the low bits and the values sorted (NumPy's vectorized sort of plain
    integers is several times faster than its argsort).
    """
    index_bits = max(1, int(len(keys) - 1).bit_length())
    if bits + index_bits > 63:
        return None
    packed = keys << np.int64(index_bits)
    packed |= np.arange(len(keys), dtype=np.int64)
    packed.sort()
    return packed >> np.int64(index_bits), packed & np.int64((1 << index_bits) - 1)


def row_classes(words):
    """(R,) class id of every row of the (R, W) uint64 array ``words``: rows with the same bits share
    one, numbered 0, 1, … in no particular order; and the number of classes.

    Sort-based as ``weld``: a 64-bit hash of each row, its top bits sorted with the row index
    beneath (``_sort_with_index``), equal neighbours checked word for word; should two different
    rows fall together (never seen), the exact lexicographic sort is used instead.

    Parameters
    ----------
    words : (R, W) uint64 ndarray

    Returns
    -------
    classes : (R,) int64
    count : int
        The number of classes.
    """
    count = len(words)
    if count == 0:
        return np.zeros(0, np.int64), 0
    with np.errstate(over="ignore"):
        mix = np.uint64(0x9E3779B97F4A7C15)
        hashed = words[:, 0] * mix
        for column in range(1, words.shape[1]):
            hashed = (hashed ^ (hashed >> np.uint64(29)) ^ words[:, column]) * mix
    index_bits = max(1, int(count - 1).bit_length())
    top = (hashed >> np.uint64(index_bits + 1)).view(np.int64)  # non-negative, 63 − index_bits bits
    sorted_with_index = _sort_with_index(top, 63 - index_bits)
    assert sorted_with_index is not None  # key and index bits make 63: they fit
    truncated, order = sorted_with_index
    ordered = words[order]
    same_key = (ordered[1:] == ordered[:-1]).all(axis=1)
    if (truncated[1:] == truncated[:-1])[~same_key].any():  # a collision: the exact sort
        order = np.lexsort(words.T[::-1])
        ordered = words[order]
        same_key = (ordered[1:] == ordered[:-1]).all(axis=1)
    starts = np.ones(count, bool)
    starts[1:] = ~same_key
    classes = np.empty(count, np.int64)
    classes[order] = np.cumsum(starts) - 1
    return classes, int(starts.sum())


def weld_indexed(positions, normals, uv, indices):
    """``weld`` of the corners of an indexed mesh, without building the (F·3, 8) corner keys:
    ``(vertex (F·3,) int64, same_position (F·3,) int64)``.

    Corners naming one input vertex are equal, so the vertices are classed (``row_classes``, V
    rows instead of F·3) and each class takes the lowest corner index naming one of its vertices.
    ``same_position`` numbers the classes of positions alone (for the degenerate test). ``vertex``
    equals ``weld(*corner_arrays(positions, normals, uv, indices))``.
    """
    p, n, t = vertex_arrays(positions, normals, uv)
    corners = np.asarray(indices).reshape(-1).astype(np.int64)
    corner_count = len(corners)
    if corner_count == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    as_words = lambda a: np.ascontiguousarray(a).view(np.uint32).astype(np.uint64)  # noqa: E731
    full, class_count = row_classes(np.ascontiguousarray(np.concatenate([p, n, t], axis=1)).view(np.uint64))
    position_class, _ = row_classes(as_words(p))
    corner_class = full[corners]
    lowest = np.full(class_count, corner_count, np.int64)
    np.minimum.at(lowest, corner_class, np.arange(corner_count, dtype=np.int64))
    return lowest[corner_class], position_class[corners]


def degenerate_triangles(same_position):
    """(F,) bool: two corners of the triangle in one class of ``weld_indexed``'s ``same_position``."""
    corner = same_position.reshape(-1, 3)
    return (corner[:, 0] == corner[:, 1]) | (corner[:, 0] == corner[:, 2]) | (corner[:, 1] == corner[:, 2])


def topology(positions, normals, uv, indices) -> Topology:
    """Corner arrays, welding and degenerate triangles (steps 1 and 2)."""
    p, n, t = corner_arrays(positions, normals, uv, indices)
    vertex, same_position = weld_indexed(positions, normals, uv, indices)
    return Topology(p, n, t, vertex, degenerate_triangles(same_position))


class IndexedTopology(NamedTuple):
    """``Topology`` with the float32 arrays kept per vertex, for a backend that gathers the
    corners itself (``kernels/mikktspace.cl``): corner c is vertex ``indices[c]``."""

    #: (V, 3), (V, 3), (V, 2) float32, −0 turned to +0.
    positions: np.ndarray
    normals: np.ndarray
    uv: np.ndarray
    #: (F·3,) int32 vertex of every corner.
    indices: np.ndarray
    vertex: np.ndarray
    degenerate: np.ndarray


def indexed_topology(positions, normals, uv, indices) -> IndexedTopology:
    """Welding and degenerate triangles (steps 1 and 2) without the per-corner arrays."""
    p, n, t = vertex_arrays(positions, normals, uv)
    vertex, same_position = weld_indexed(p, n, t, indices)
    corners = np.ascontiguousarray(np.asarray(indices).reshape(-1), dtype=np.int32)
    return IndexedTopology(p, n, t, corners, vertex, degenerate_triangles(same_position))


def neighbours(vertex, good):
    """Step 4: (F, 3) int64 neighbour across edge i (corner i → i+1) of each good triangle, or −1,
    and (F, 3) the number of that edge in the neighbour."""
    face_count = len(good)
    # flat views: entry 3·f + i is edge i of triangle f, the directed edge leaving corner 3·f + i
    result = np.full(3 * face_count, -1, np.int64)
    result_edge = np.full(3 * face_count, -1, np.int64)
    corner = np.flatnonzero(np.repeat(good, 3))
    following = corner + 1
    following[corner % 3 == 2] -= 3
    # the welded vertices numbered densely, so that the edge key and its index fit one int64
    used = np.zeros(len(vertex), bool)
    used[vertex] = True
    dense = np.cumsum(used) - 1
    a = dense[vertex[corner]]
    b = dense[vertex[following]]
    # one int64 key (low, high); the stable sort keeps the corners ascending within a key
    span = np.int64(max(1, int(used.sum())))
    key = np.minimum(a, b) * span + np.maximum(a, b)
    packed = _sort_with_index(key, int(span * span - 1).bit_length())
    if packed is None:
        order = np.argsort(key, kind="stable")
        key = key[order]
    else:
        key, order = packed
    a, corner = a[order], corner[order]
    starts = np.ones(len(key), bool)
    starts[1:] = key[1:] != key[:-1]
    start_index = np.flatnonzero(starts)
    sizes = np.diff(np.append(start_index, len(key)))
    # the common case: an edge used by exactly two triangles in opposite directions
    pair = start_index[sizes == 2]
    opposite = pair[a[pair] != a[pair + 1]]
    first, second = corner[opposite], corner[opposite + 1]
    result[first], result[second] = second // 3, first // 3
    result_edge[first], result_edge[second] = second % 3, first % 3
    # butterflies: greedy pairing in ascending triangle order, as the original
    for start, size in zip(start_index[sizes > 2].tolist(), sizes[sizes > 2].tolist()):
        members = range(start, start + size)
        for i in members:
            if result[corner[i]] != -1:
                continue
            for j in members:
                if j > i and a[j] != a[i] and result[corner[j]] == -1:
                    result[corner[i]], result[corner[j]] = corner[j] // 3, corner[i] // 3
                    result_edge[corner[i]], result_edge[corner[j]] = corner[j] % 3, corner[i] % 3
                    break
    return result.reshape(-1, 3), result_edge.reshape(-1, 3)


def _components(count, left, right):
    """Connected components of ``count`` nodes joined by the pairs (left[k], right[k])."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(left), np.int8), (left, right)), shape=(count, count))
    return connected_components(graph, directed=False)[1]


#: Rounds of label propagation ``_fan_components`` tries before it hands over to ``_components``.
FAN_ROUNDS = 24


def _fan_components(first, second, start=None):
    """``_components`` of nodes with at most two partners each: node k is joined to ``first[k]``
    and ``second[k]`` (itself where it has none; every join listed at both ends). Returns a label
    per node that is the lowest node of its component.

    Each round gives every node the lowest label of itself and its two partners, then the label
    of its label (pointer jumping, so a fan of k corners takes about log k rounds); the labels
    only decrease, stay inside the component, and stop changing exactly when each component
    carries its lowest node. ``start`` may be this function's labels for a subset of the joins
    (a finer partition: each label a node of the component at or below its node), which then
    settle in fewer rounds. A component too long to settle in ``FAN_ROUNDS`` rounds (a vertex
    with thousands of triangles) is left to SciPy's connected components.
    """
    count = len(first)
    label = np.arange(count, dtype=first.dtype) if start is None else start
    for _ in range(FAN_ROUNDS):
        lower = np.minimum(label, np.minimum(label[first], label[second]))
        lower = lower[lower]
        if np.array_equal(lower, label):
            return label
        label = lower
    node = np.arange(count)
    joined = np.concatenate([first != node, second != node])
    component = _components(count, np.tile(node, 2)[joined], np.concatenate([first, second])[joined])
    lowest = np.full(count, count, first.dtype)
    np.minimum.at(lowest, component, node.astype(first.dtype))
    return lowest[component]


def groups(vertex, neighbour, preserving, contributes, good):
    """Step 5: (C,) group id per corner (−1 for corners no group reaches) and the final per-triangle
    orientation (non-contributing triangles adopt theirs).

    ``neighbour`` is ``neighbours``'s pair. Two triangles f, g sharing edge i of f (corners
    i → i+1) and edge j of g (j → j+1, the reverse) link the corners at both ends: (f, i) with
    (g, j+1) and (f, i+1) with (g, j); these are exactly the fan neighbours of the original's
    traversal around each vertex. So corner c = 3f + i has two partners at most: across the edge
    leaving it (edge i) and across the edge arriving at it (edge i − 1).
    """
    neighbour, neighbour_edge = (np.asarray(a).reshape(-1) for a in neighbour)
    face_count = len(good)
    corner_count = 3 * face_count
    orientation = np.where(contributes, preserving.astype(np.int8), np.int8(-1))  # −1: not yet known
    orientation[~good] = -1
    corner = np.arange(corner_count, dtype=np.int64)
    face = corner // 3
    arriving = corner + 2
    arriving[corner % 3 != 0] -= 3  # edge i − 1 of the same triangle
    # (face across, partner corner) through the edge leaving each corner and the edge arriving at it
    across = (neighbour, neighbour[arriving])
    partner = (
        np.where(neighbour >= 0, 3 * neighbour + (neighbour_edge + 1) % 3, corner),
        np.where(across[1] >= 0, 3 * across[1] + neighbour_edge[arriving], corner),
    )
    undecided = good & (orientation < 0)
    seeded = np.flatnonzero(np.repeat(contributes & good, 3))
    big = np.int64(corner_count)
    label = candidates = None
    while True:
        own = orientation[face]
        linked = [
            np.where((own >= 0) & (own == orientation[np.maximum(other, 0)]) & (other >= 0), mate, corner)
            for other, mate in zip(across, partner)
        ]
        # a round of adoption only adds joins: the last round's labels are a finer partition
        label = _fan_components(*linked, start=label)
        seed = np.full(corner_count, big)
        np.minimum.at(seed, label[seeded], seeded)
        if not undecided.any():
            break
        # undecided triangles next to a seeded group adopt the orientation of the lowest seed
        # (through the joins from the lower-numbered triangle, as the pairs are listed)
        if candidates is None:  # the corners facing an undecided triangle of a higher number
            candidates = [np.flatnonzero((other > face) & undecided[np.maximum(other, 0)]) for other in across]
        best = np.full(face_count, big)
        for other, near in zip(across, candidates):
            facing = other[near]
            pending = (orientation[facing] < 0) & (own[near] >= 0) & (seed[label[near]] < big)
            np.minimum.at(best, facing[pending], seed[label[near[pending]]])
        decided = np.flatnonzero(best < big)
        if not len(decided):
            break
        orientation[decided] = orientation[best[decided] // 3]
        undecided[decided] = False
    group = np.where(seed[label] < big, seed[label], -1)
    group[~np.repeat(good, 3)] = -1
    return group, orientation


def assemble(topo, group, orientation, weighted, contributes, finish):
    """Steps 7 and 2: group sums (``finish`` normalizes: reference or kernel), degenerate copies.
    ``topo`` is a ``Topology`` or an ``IndexedTopology`` (its ``vertex`` and ``degenerate``).

    Returns ``(tangents (C, 4) float32, status (C,) uint8)``.
    """
    corner_count = len(topo.vertex)
    reached = group >= 0
    everywhere = bool(reached.all())
    pick = (lambda a: a) if everywhere else (lambda a: a[reached])  # noqa: E731
    # the groups numbered densely (a group's id is its seed corner) before anything is summed
    is_group = np.zeros(corner_count, bool)
    is_group[group[reached]] = True
    ids = np.flatnonzero(is_group)
    row = np.full(corner_count, len(ids), np.int64)  # a corner's group number; unreached: the last row
    row[reached] = (np.cumsum(is_group) - 1)[pick(group)]
    member = pick(np.repeat(contributes, 3))
    sums = np.zeros((3, len(ids)), np.float32)
    for axis in range(3):  # float32, in corner order, as the original (one component at a time)
        np.add.at(sums[axis], pick(row)[member], pick(weighted[:, axis])[member])
    unit, nonzero = finish(np.ascontiguousarray(sums.T))
    # one row per group and one for the corners no group reaches, handed out in one gather; a
    # group joins only triangles of one orientation, so its sign is its seed's
    table = np.empty((len(ids) + 1, 4), np.float32)
    table[:-1, :3] = unit
    table[:-1, 3] = np.where(orientation[ids // 3] == 1, np.float32(1.0), np.float32(-1.0))
    table[-1] = (1.0, 0.0, 0.0, -1.0)
    status_table = np.append(
        np.where(nonzero, np.uint8(0), np.uint8(FrameStatus.TANGENT_PARALLEL)), np.uint8(FrameStatus.NO_CONTRIBUTION)
    )
    tangents = table[row]
    status = status_table[row]
    # degenerate triangles: copy from the first good corner with the same welded vertex
    good_corner = np.repeat(~topo.degenerate, 3)
    if not good_corner.all():
        first = np.full(corner_count, corner_count, np.int64)
        good_index = np.flatnonzero(good_corner)
        np.minimum.at(first, topo.vertex[good_index], good_index)
        first[first == corner_count] = -1
        bad = np.flatnonzero(~good_corner)
        source = first[topo.vertex[bad]]
        found = source >= 0
        tangents[bad[found]] = tangents[source[found]]
        status[bad[found]] = status[source[found]]
        tangents[bad[~found]] = (1.0, 0.0, 0.0, -1.0)
        status[bad[~found]] = int(FrameStatus.NO_CONTRIBUTION)
    # mirrored uv: report the corners whose welded vertex carries both signs (they are split)
    positive, negative = np.zeros(corner_count, bool), np.zeros(corner_count, bool)
    positive[topo.vertex[tangents[:, 3] > 0]] = True
    negative[topo.vertex[tangents[:, 3] < 0]] = True
    mirrored = positive & negative
    if mirrored.any():
        status[mirrored[topo.vertex]] |= np.uint8(FrameStatus.MIRRORED_UV)
    return tangents, status
