"""MikkTSpace's exact host part (``normaltools.mikktspace_topology``) against the original C.

Both backends share this module, so the kernel-vs-reference test cannot see a bug in it; the
original ``mikktspace.c`` (``tests/oracles.py``) can: corners one group holds get bit-identical
tangents from the original, corners of one welded vertex in two groups get different ones, and
every corner's sign is its triangle's orientation. The triangle terms the groups need come from
the closed form here (the sign of the uv area), not from the reference.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_mikktspace import grid_mesh, original_tangents

from normaltools import mikktspace_topology


def _host_steps(positions, normals, uv, indices):
    topo = mikktspace_topology.topology(positions, normals, uv, indices)
    good = ~topo.degenerate
    t = topo.uv.reshape(-1, 3, 2).astype(np.float64)
    t21, t31 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    area = t21[:, 0] * t31[:, 1] - t21[:, 1] * t31[:, 0]  # twice the signed uv area
    preserving = area > 0
    contributes = (area != 0) & good
    neighbour = mikktspace_topology.neighbours(topo.vertex, good)
    group, orientation = mikktspace_topology.groups(topo.vertex, neighbour, preserving, contributes, good)
    return topo, group, orientation


def _meshes():
    rng = np.random.default_rng(11)
    yield "grid", grid_mesh(6, 9, rng)
    yield "mirrored", grid_mesh(6, 10, rng, jitter=0.0, mirror=True, flip=False)
    yield "flipped-diagonals", grid_mesh(5, 7, rng, flip=True)


@pytest.mark.parametrize("name, mesh", list(_meshes()), ids=[name for name, _ in _meshes()])
def test_groups_are_the_originals(name, mesh):
    positions, normals, uv, indices = mesh
    theirs = original_tangents(positions, normals, uv, indices)
    topo, group, orientation = _host_steps(positions, normals, uv, indices)
    assert (group >= 0).all()
    bits = theirs.view(np.uint32)
    # one group, one tangent: the original's are bit-identical across each group
    first = np.unique(group, return_index=True)[1]
    representative = dict(zip(group[first], first))
    np.testing.assert_array_equal(bits, bits[[representative[g] for g in group]])
    # two groups at one welded vertex: the original gave them different tangents
    for vertex in np.unique(topo.vertex):
        at_vertex = np.unique(group[topo.vertex == vertex])
        tangents = {bits[representative[g]].tobytes() for g in at_vertex}
        assert len(tangents) == len(at_vertex), f"vertex {vertex}: groups {at_vertex}"
    # the sign of each corner is its triangle's orientation
    np.testing.assert_array_equal(np.where(np.repeat(orientation, 3) == 1, 1.0, -1.0), theirs[:, 3])


def test_welding_is_exact_equality_with_signed_zeros_equal():
    one_ulp_more = np.nextafter(np.float32(1), np.float32(2))
    positions = np.array([[0, 0, 0], [-0.0, 0, 0], [1, 0, 0], [0, 1, 0], [one_ulp_more, 0, 0]], np.float32)
    normals = np.tile(np.float32([0, 0, 1]), (5, 1))
    uv = positions[:, :2].copy()
    indices = np.array([[0, 2, 3], [1, 4, 3]], np.int32)
    topo = mikktspace_topology.topology(positions, normals, uv, indices)
    # corner 3 (vertex 1 = −0) welds to corner 0; corner 4 (1 + ulp) does not weld to corner 1
    np.testing.assert_array_equal(topo.vertex, [0, 1, 2, 0, 4, 2])
    assert not topo.degenerate.any()


def test_degenerate_triangles_are_those_with_two_equal_positions():
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0]], np.float32)
    normals = np.tile(np.float32([0, 0, 1]), (4, 1))
    uv = np.array([[0, 0], [1, 0], [0, 1], [0.5, 0.5]], np.float32)
    topo = mikktspace_topology.topology(positions, normals, uv, np.array([[0, 1, 2], [0, 1, 3], [2, 2, 0]]))
    np.testing.assert_array_equal(topo.degenerate, [False, True, True])


# --- the vectorized steps against straightforward versions ---------------------------------------


def _hostile_mesh(rng, rows=5, cols=7):
    """A grid with what welding and neighbours must survive: seam duplicates (equal bits, other
    indices), −0 beside +0, one ulp apart, degenerate and zero-uv-area triangles, repeated and
    flipped faces (edges of three or four triangles)."""
    positions, normals, uv, indices = grid_mesh(rows, cols, rng)
    positions, normals, uv = (np.asarray(a, np.float32) for a in (positions, normals, uv))
    vertex_count = len(positions)
    copies = rng.choice(vertex_count, vertex_count // 3, replace=False)
    positions, normals, uv = (np.concatenate([a, a[copies]]) for a in (positions, normals, uv))
    remap = np.arange(len(positions))
    remap[copies] = vertex_count + np.arange(len(copies))
    picked = rng.random(indices.shape) < 0.5
    indices = np.where(picked, remap[indices], indices)
    positions[1] = (0.0, -0.0, positions[1, 2])
    positions[2, 0] = np.nextafter(positions[3, 0], np.float32(np.inf))
    positions[2, 1:] = positions[3, 1:]
    positions[rng.choice(len(positions), 3, replace=False)] = positions[0]  # collapsed edges
    uv[indices[10:12].ravel()] = uv[indices[10, 0]]  # zero uv area: a quad's two triangles
    uv[indices[30, :2]] = uv[indices[30, 2]]
    extra = np.array([[0, 0, 5], [7, 8, 7]])
    indices = np.concatenate([indices, extra, indices[:4, ::-1], indices[4:6]]).astype(np.int32)
    return positions, normals, uv, indices


def _cases():
    rng = np.random.default_rng(21)
    yield "grid", grid_mesh(6, 9, rng)
    yield "mirrored", grid_mesh(6, 10, rng, jitter=0.0, mirror=True, flip=False)
    yield "hostile", _hostile_mesh(rng)
    yield "hostile-larger", _hostile_mesh(rng, 17, 23)
    p = rng.random((3, 3)).astype(np.float32)
    yield "one-triangle", (p, np.tile(np.float32([0, 0, 1]), (3, 1)), p[:, :2].copy(), np.array([[0, 1, 2]], np.int32))
    # random triangles over few distinct vertices: many welds, many non-manifold edges
    p = rng.integers(0, 3, (40, 3)).astype(np.float32)
    n = rng.integers(0, 2, (40, 3)).astype(np.float32)
    t = rng.integers(0, 2, (40, 2)).astype(np.float32)
    yield "random", (p, n, t, rng.integers(0, 40, (300, 3)).astype(np.int32))


CASES = list(_cases())


def _straightforward_weld(positions, normals, uv):
    """The lowest corner index with the same 32 bytes, by a dictionary."""
    lowest = {}
    keys = np.concatenate([positions, normals, uv], axis=1)
    return np.array([lowest.setdefault(row.tobytes(), corner) for corner, row in enumerate(keys)], np.int64)


@pytest.mark.parametrize("name, mesh", CASES, ids=[name for name, _ in CASES])
def test_weld_indexed_is_the_straightforward_weld(name, mesh):
    corners = mikktspace_topology.corner_arrays(*mesh)
    vertex, same_position = mikktspace_topology.weld_indexed(*mesh)
    np.testing.assert_array_equal(vertex, _straightforward_weld(*corners))
    np.testing.assert_array_equal(vertex, mikktspace_topology.weld(*corners))
    positions = corners[0]
    same = (positions[:, None, :] == positions[None, :, :]).all(axis=2)
    np.testing.assert_array_equal(same_position[:, None] == same_position[None, :], same)
    assert vertex.dtype == np.int64


def _straightforward_neighbours(vertex, good):
    """Every directed edge of a good triangle, in ascending (triangle, edge) order, paired with the
    first later unpaired edge running the other way between the same two welded vertices."""
    v = vertex.reshape(-1, 3)
    by_edge = {}
    for f in np.flatnonzero(good):
        for i in range(3):
            a, b = v[f, i], v[f, (i + 1) % 3]
            by_edge.setdefault((min(a, b), max(a, b)), []).append((f, i, a))
    neighbour = np.full((len(good), 3), -1, np.int64)
    neighbour_edge = np.full((len(good), 3), -1, np.int64)
    for members in by_edge.values():
        for k, (f, i, a) in enumerate(members):
            if neighbour[f, i] != -1:
                continue
            for g, j, b in members[k + 1 :]:
                if b != a and neighbour[g, j] == -1:
                    neighbour[f, i], neighbour_edge[f, i] = g, j
                    neighbour[g, j], neighbour_edge[g, j] = f, i
                    break
    return neighbour, neighbour_edge


@pytest.mark.parametrize("name, mesh", CASES, ids=[name for name, _ in CASES])
def test_neighbours_are_the_straightforward_pairing(name, mesh):
    topo = mikktspace_topology.topology(*mesh)
    good = ~topo.degenerate
    neighbour, neighbour_edge = mikktspace_topology.neighbours(topo.vertex, good)
    expected, expected_edge = _straightforward_neighbours(topo.vertex, good)
    np.testing.assert_array_equal(neighbour, expected)
    np.testing.assert_array_equal(neighbour_edge, expected_edge)
    assert neighbour.dtype == np.int64 and neighbour.shape == (len(good), 3)


def _corner_pairs(neighbour, neighbour_edge):
    """The corner pairs ``groups`` joins, as it builds them: each shared edge once, its two ends
    (left[k], right[k]) for the edges' first corners, then their second; and the edge count."""
    f, i = np.nonzero(neighbour >= 0)
    g = neighbour[f, i]
    once = f < g
    f, i, g = f[once], i[once], g[once]
    j = neighbour_edge[f, i]
    left = np.concatenate([3 * f + i, 3 * f + (i + 1) % 3])
    right = np.concatenate([3 * g + (j + 1) % 3, 3 * g + j])
    return left, right, len(f)


def _fan_pairs(mesh):
    """The corner pairs ``groups`` links, as it builds them, with their slots."""
    topo = mikktspace_topology.topology(*mesh)
    left, right, edges = _corner_pairs(*mikktspace_topology.neighbours(topo.vertex, ~topo.degenerate))
    return len(topo.vertex), left, right, np.repeat(np.int64([0, 1]), edges)


def _partners(count, left, right, slot):
    """Each node's partner at slot 0 and slot 1 (itself where it has none)."""
    partner = np.tile(np.arange(count), 2)
    partner[slot * count + left] = right
    partner[(1 - slot) * count + right] = left
    return partner[:count], partner[count:]


@pytest.mark.parametrize("rounds", [mikktspace_topology.FAN_ROUNDS, 1], ids=["propagation", "scipy-fallback"])
@pytest.mark.parametrize("name, mesh", CASES, ids=[name for name, _ in CASES])
def test_fan_components_are_connected_components(name, mesh, rounds, monkeypatch):
    monkeypatch.setattr(mikktspace_topology, "FAN_ROUNDS", rounds)
    count, left, right, slot = _fan_pairs(mesh)
    keep = np.random.default_rng(len(left)).random(len(left)) < 0.8  # as groups does: a subset
    label = mikktspace_topology._fan_components(*_partners(count, left[keep], right[keep], slot[keep]))
    expected = mikktspace_topology._components(count, left[keep], right[keep])
    # the same partition, each component labelled by its lowest node
    lowest = np.full(count, count)
    np.minimum.at(lowest, expected, np.arange(count))
    np.testing.assert_array_equal(label, lowest[expected])
    # started from the labels of a subset of the joins: the same
    fewer = keep & (np.arange(len(left)) % 2 == 0)
    start = mikktspace_topology._fan_components(*_partners(count, left[fewer], right[fewer], slot[fewer]))
    np.testing.assert_array_equal(
        mikktspace_topology._fan_components(*_partners(count, left[keep], right[keep], slot[keep]), start=start),
        lowest[expected],
    )


def _groups_by_pairs(neighbour, preserving, contributes, good):
    """``groups`` as first written: the list of joined corner pairs, SciPy's components, the
    adoption repeated until no undecided triangle borders a seeded group."""
    neighbour, neighbour_edge = neighbour
    face_count = len(good)
    corner_count = 3 * face_count
    orientation = np.where(contributes, preserving.astype(np.int8), np.int8(-1))
    orientation[~good] = -1
    left, right, _ = _corner_pairs(neighbour, neighbour_edge)
    corner_face, other_face = left // 3, right // 3
    big = corner_count
    seeded = np.flatnonzero(np.repeat(contributes & good, 3))
    while True:
        same = (orientation[corner_face] >= 0) & (orientation[corner_face] == orientation[other_face])
        label = mikktspace_topology._components(corner_count, left[same], right[same])
        seed = np.full(corner_count, big)
        np.minimum.at(seed, label[seeded], seeded)
        pending = (orientation[other_face] < 0) & (orientation[corner_face] >= 0) & (seed[label[left]] < big)
        if not pending.any():
            break
        best = np.full(face_count, big)
        np.minimum.at(best, other_face[pending], seed[label[left[pending]]])
        decided = np.flatnonzero(best < big)
        orientation[decided] = orientation[best[decided] // 3]
    group = np.where(seed[label] < big, seed[label], -1)
    group[~np.repeat(good, 3)] = -1
    return group, orientation


@pytest.mark.parametrize("name, mesh", CASES, ids=[name for name, _ in CASES])
def test_groups_are_the_pairwise_groups(name, mesh):
    topo, group, orientation = _host_steps(*mesh)
    good = ~topo.degenerate
    t = topo.uv.reshape(-1, 3, 2).astype(np.float64)
    area = (t[:, 1, 0] - t[:, 0, 0]) * (t[:, 2, 1] - t[:, 0, 1]) - (t[:, 1, 1] - t[:, 0, 1]) * (t[:, 2, 0] - t[:, 0, 0])
    neighbour = mikktspace_topology.neighbours(topo.vertex, good)
    expected_group, expected_orientation = _groups_by_pairs(neighbour, area > 0, (area != 0) & good, good)
    np.testing.assert_array_equal(group, expected_group)
    np.testing.assert_array_equal(orientation, expected_orientation)


@pytest.mark.parametrize("name, mesh", CASES, ids=[name for name, _ in CASES])
def test_the_exact_fallbacks_give_the_same(name, mesh, monkeypatch):
    """A hash collision in the weld (the exact lexicographic sort takes over) and edge keys too
    wide to pack (the stable argsort), forced by standing in for the packed sort."""
    corners = mikktspace_topology.corner_arrays(*mesh)
    topo = mikktspace_topology.topology(*mesh)
    good = ~topo.degenerate
    expected = mikktspace_topology.neighbours(topo.vertex, good)
    # every row's hash made equal: each pair of different neighbours looks like a collision
    monkeypatch.setattr(
        mikktspace_topology, "_sort_with_index", lambda keys, bits: (np.zeros_like(keys), np.arange(len(keys))[::-1])
    )
    vertex, _ = mikktspace_topology.weld_indexed(*mesh)
    np.testing.assert_array_equal(vertex, _straightforward_weld(*corners))
    monkeypatch.setattr(mikktspace_topology, "_sort_with_index", lambda keys, bits: None)
    for got, want in zip(mikktspace_topology.neighbours(topo.vertex, good), expected):
        np.testing.assert_array_equal(got, want)
