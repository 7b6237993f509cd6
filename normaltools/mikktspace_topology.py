"""MikkTSpace's exact part, done on the host for every backend: welding corners, degenerate
triangles, edge neighbours, the groups around each vertex, and the assembly of the per-corner
result from the group sums (steps 1, 2, 4, 5 and 7 of ``normaltools.reference.mikktspace``).

Integer and sort work, plus the float32 group sums added in corner order as the original adds
them; no OpenCL (the floating-point steps 3 and 6 run in ``kernels/mikktspace.cl`` or in the
reference). Both backends share this module, so the kernel-vs-reference tests cannot see a bug
in it: tests/test_mikktspace.py holds the whole result of both against the original C
(tests/oracles.py), and tests/test_mikktspace_topology.py this module's steps on their own.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .frame_rules import FrameStatus

__all__ = ["Topology", "assemble", "corner_arrays", "groups", "neighbours", "topology", "weld"]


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


def topology(positions, normals, uv, indices) -> Topology:
    """Corner arrays, welding and degenerate triangles (steps 1 and 2)."""
    p, n, t = corner_arrays(positions, normals, uv, indices)
    vertex = weld(p, n, t)
    tri = p.reshape(-1, 3, 3)
    degenerate = (
        (tri[:, 0] == tri[:, 1]).all(axis=1)
        | (tri[:, 0] == tri[:, 2]).all(axis=1)
        | (tri[:, 1] == tri[:, 2]).all(axis=1)
    )
    return Topology(p, n, t, vertex, degenerate)


def neighbours(vertex, good):
    """Step 4: (F, 3) int64 neighbour across edge i (corner i → i+1) of each good triangle, or −1,
    and (F, 3) the number of that edge in the neighbour."""
    face_count = len(good)
    result = np.full((face_count, 3), -1, np.int64)
    result_edge = np.full((face_count, 3), -1, np.int64)
    v = vertex.reshape(-1, 3)
    faces = np.repeat(np.flatnonzero(good), 3)
    edge = np.tile(np.arange(3), int(good.sum()))
    a = v[faces, edge]
    b = v[faces, (edge + 1) % 3]
    low, high = np.minimum(a, b), np.maximum(a, b)
    # one int64 key (low, high); the stable sort keeps the faces ascending within a key
    order = np.argsort(low * np.int64(len(vertex)) + high, kind="stable")
    low, high, a, faces, edge = low[order], high[order], a[order], faces[order], edge[order]
    starts = np.ones(len(low), bool)
    starts[1:] = (low[1:] != low[:-1]) | (high[1:] != high[:-1])
    group = np.cumsum(starts) - 1
    sizes = np.bincount(group) if len(group) else np.zeros(0, np.int64)
    size = sizes[group] if len(group) else np.zeros(0, np.int64)
    # the common case: an edge used by exactly two triangles in opposite directions
    pair = np.flatnonzero(starts & (size == 2))
    opposite = pair[a[pair] != a[pair + 1]]
    result[faces[opposite], edge[opposite]] = faces[opposite + 1]
    result[faces[opposite + 1], edge[opposite + 1]] = faces[opposite]
    result_edge[faces[opposite], edge[opposite]] = edge[opposite + 1]
    result_edge[faces[opposite + 1], edge[opposite + 1]] = edge[opposite]
    # butterflies: greedy pairing in ascending triangle order, as the original
    for start in np.flatnonzero(starts & (size > 2)):
        members = range(start, start + int(size[start]))
        for i in members:
            if result[faces[i], edge[i]] != -1:
                continue
            for j in members:
                if j > i and a[j] != a[i] and result[faces[j], edge[j]] == -1:
                    result[faces[i], edge[i]] = faces[j]
                    result[faces[j], edge[j]] = faces[i]
                    result_edge[faces[i], edge[i]] = edge[j]
                    result_edge[faces[j], edge[j]] = edge[i]
                    break
    return result, result_edge


def _components(count, left, right):
    """Connected components of ``count`` nodes joined by the pairs (left[k], right[k])."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(left), np.int8), (left, right)), shape=(count, count))
    return connected_components(graph, directed=False)[1]


def groups(vertex, neighbour, preserving, contributes, good):
    """Step 5: (C,) group id per corner (−1 for corners no group reaches) and the final per-triangle
    orientation (non-contributing triangles adopt theirs).

    ``neighbour`` is ``neighbours``'s pair. Two triangles f, g sharing edge i of f (corners
    i → i+1) and edge j of g (j → j+1, the reverse) link the corners at both ends: (f, i) with
    (g, j+1) and (f, i+1) with (g, j); these are exactly the fan neighbours of the original's
    traversal around each vertex.
    """
    neighbour, neighbour_edge = neighbour
    face_count = len(good)
    corner_count = 3 * face_count
    orientation = np.where(contributes, preserving.astype(np.int8), np.int8(-1))  # −1: not yet known
    orientation[~good] = -1
    f, i = np.nonzero(neighbour >= 0)
    g = neighbour[f, i]
    once = f < g
    f, i, g = f[once], i[once], g[once]
    j = neighbour_edge[f, i]
    left = np.concatenate([3 * f + i, 3 * f + (i + 1) % 3])
    right = np.concatenate([3 * g + (j + 1) % 3, 3 * g + j])
    corner_face = left // 3
    other_face = right // 3
    while True:
        same = (orientation[corner_face] >= 0) & (orientation[corner_face] == orientation[other_face])
        label = _components(corner_count, left[same], right[same])
        seeded = np.flatnonzero(np.repeat(contributes & good, 3))
        big = np.int64(corner_count)
        seed = np.full(corner_count, big)
        np.minimum.at(seed, label[seeded], seeded)
        # undecided triangles next to a seeded group adopt the orientation of the lowest seed
        pending = (orientation[other_face] < 0) & (orientation[corner_face] >= 0) & (seed[label[left]] < big)
        if not pending.any():
            break
        best = np.full(face_count, big)
        np.minimum.at(best, other_face[pending], seed[label[left[pending]]])
        decided = np.flatnonzero(best < big)
        seed_face = best[decided] // 3
        orientation[decided] = orientation[seed_face]
    group = np.where(seed[label] < big, seed[label], -1)
    group[~np.repeat(good, 3)] = -1
    return group, orientation


def assemble(topo, group, orientation, weighted, contributes, finish):
    """Steps 7 and 2: group sums (``finish`` normalizes: reference or kernel), degenerate copies.

    Returns ``(tangents (C, 4) float32, status (C,) uint8)``.
    """
    corner_count = len(topo.vertex)
    member = (group >= 0) & np.repeat(contributes, 3)
    sums = np.zeros((corner_count, 3), np.float32)
    np.add.at(sums, group[member], weighted[member])  # float32, in corner order, as the original
    tangents = np.zeros((corner_count, 4), np.float32)
    tangents[:, 0] = 1.0
    tangents[:, 3] = -1.0
    status = np.full(corner_count, int(FrameStatus.NO_CONTRIBUTION), np.uint8)
    reached = group >= 0
    # normalize once per group (a group's id is its seed corner), then hand out to the corners
    is_group = np.zeros(corner_count, bool)
    is_group[group[reached]] = True
    ids = np.flatnonzero(is_group)
    unit, nonzero = finish(sums[ids])
    slot = np.zeros(corner_count, np.int64)
    slot[ids] = np.arange(len(ids))
    which = slot[group[reached]]
    tangents[reached, :3] = unit[which]
    tangents[reached, 3] = np.where(np.repeat(orientation, 3)[reached] == 1, 1.0, -1.0)
    status[reached] = np.where(nonzero[which], 0, int(FrameStatus.TANGENT_PARALLEL))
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
    signs = np.zeros((corner_count, 2), bool)
    signs[topo.vertex[tangents[:, 3] > 0], 0] = True
    signs[topo.vertex[tangents[:, 3] < 0], 1] = True
    mirrored = signs[topo.vertex].all(axis=1)
    status[mirrored] |= int(FrameStatus.MIRRORED_UV)
    return tangents, status
