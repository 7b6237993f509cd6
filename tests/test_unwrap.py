"""uv for meshes without (normaltools.unwrap, xatlas): the surface kept corner for corner, uv in
one page with v up, and the islands at least the padding apart (rasterized with bake.rasterize_uv)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from normaltools.bake import rasterize_uv
from normaltools.errors import InvalidDataError, UsageError
from normaltools.frames import Mesh, flat_normals_mesh
from normaltools.torus import tessellate_torus

pytest.importorskip("xatlas")
from normaltools.unwrap import unwrap  # noqa: E402


@pytest.fixture(scope="module")
def torus():
    plain = tessellate_torus(1.0, 0.3, segments=(24, 12), backend="numpy")
    return Mesh(positions=plain.positions, indices=plain.indices, normals=plain.normals)


def _islands(mesh):
    """Each triangle's island: connected components of triangles sharing a corner (the same uv
    and position: vertices split only for their normals or a seam of the input are one)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    rows = np.concatenate([mesh.uv, mesh.positions], axis=1)
    _, corner = np.unique(rows, axis=0, return_inverse=True)
    corners = corner.reshape(-1)[mesh.indices]
    edges = np.concatenate([corners[:, [0, 1]], corners[:, [1, 2]]])
    count = int(corners.max()) + 1
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(count, count))
    _, label = connected_components(graph, directed=False)
    return label[corners[:, 0]]


def _smallest_gap(mesh, size):
    """The fewest empty texels between two islands' conservatively covered texels (Chebyshev);
    islands closer than one texel apart (or overlapping) give 0 or less."""
    triangle, _ = rasterize_uv(mesh.uv, mesh.indices, size, size, backend="numpy")
    island = np.where(triangle >= 0, _islands(mesh)[np.maximum(triangle, 0)], -1)
    gaps = []
    for label in np.unique(island[island >= 0]):
        mine = island == label
        others = (island >= 0) & ~mine
        if others.any():
            gaps.append(int(ndimage.distance_transform_cdt(~mine, metric="chessboard")[others].min()) - 1)
    return min(gaps)


@pytest.mark.parametrize(("size", "padding"), [(64, 2), (37, 1), (96, 4)])
def test_islands_are_at_least_twice_the_padding_apart_in_one_page(torus, size, padding):
    mesh = unwrap(torus, size=size, padding=padding)
    assert mesh.uv.dtype == np.float32 and mesh.tangents is None
    assert mesh.uv.min() >= 0 and mesh.uv.max() <= 1
    # The surface is the input's corner for corner (positions and normals of each corner).
    assert np.array_equal(mesh.positions[mesh.indices], torus.positions[torus.indices])
    assert np.array_equal(mesh.normals[mesh.indices], torus.normals[torus.indices])
    assert mesh.vertex_count > torus.vertex_count  # split along the charts' seams
    assert _smallest_gap(mesh, size) >= 2 * padding  # each chart padded: every dilation ring is free
    assert np.array_equal(unwrap(torus, size=size, padding=padding).uv, mesh.uv)  # reproducible


def test_a_mesh_split_per_face_is_unwrapped_as_one_surface(torus):
    """Flat normals split every triangle: xatlas sees the welded surface, not 576 one-triangle charts."""
    flat = flat_normals_mesh(torus)
    mesh = unwrap(flat, size=64, padding=2)
    assert np.array_equal(mesh.normals[mesh.indices], flat.normals[flat.indices])
    assert len(np.unique(_islands(mesh))) < 20


def test_bad_arguments(torus):
    for size, padding in ((0, 2), (64, -1), (True, 1), (64, 1.5)):
        with pytest.raises(UsageError):
            unwrap(torus, size=size, padding=padding)
    with pytest.raises(InvalidDataError, match="no triangles"):
        unwrap(Mesh(positions=np.zeros((3, 3), np.float32), indices=np.zeros((0, 3), np.int32)), size=8, padding=1)
