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
