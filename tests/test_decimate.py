"""A low mesh from the high one (normaltools.decimate): the decimated torus's count, its distance
to the true torus, and the count a view needs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from normaltools.errors import UsageError
from normaltools.frames import Mesh
from normaltools.torus import tessellate_torus

pytest.importorskip("fast_simplification")
from normaltools.decimate import auto_triangle_count, decimate, edge_curvature  # noqa: E402

M, N = 1.0, 0.3


@pytest.fixture(scope="module")
def high():
    torus = tessellate_torus(M, N, segments=(192, 96), dtype=np.float64, backend="numpy")
    return Mesh(positions=torus.positions, indices=torus.indices)  # seam vertices duplicated


def _distance_to_torus(points):
    """Distance from points to the true torus (closed form)."""
    return np.abs(np.hypot(np.hypot(points[:, 0], points[:, 1]) - M, points[:, 2]) - N)


def _surface_points(mesh):
    corners = mesh.positions[mesh.indices]
    return np.concatenate([mesh.positions, corners.mean(axis=1), (corners[:, 0] + corners[:, 1]) / 2])


def _area(mesh):
    corners = mesh.positions[mesh.indices]
    return 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1).sum()


def test_the_decimated_torus_has_the_count_and_stays_on_the_surface(high):
    low = decimate(high, 2000)
    assert abs(low.triangle_count - 2000) <= 4
    assert low.normals is None and low.uv is None and low.indices.dtype == np.int32
    # Closed manifold kept: every edge in exactly two triangles (the seams were welded first).
    edges = np.sort(np.concatenate([low.indices[:, [0, 1]], low.indices[:, [1, 2]], low.indices[:, [2, 0]]]), axis=1)
    assert (np.unique(edges, axis=0, return_counts=True)[1] == 2).all()
    # One side of the Hausdorff distance: every vertex, centroid and edge midpoint within κh²/6
    # of the true torus (equilateral triangles of the same total area, κ = 1/N: 0.0076; measured
    # 0.0063); the other: the area within 1 % of 4π²MN.
    area = 4 * math.pi**2 * M * N
    edge_squared = area / low.triangle_count * 4 / math.sqrt(3)
    assert _distance_to_torus(_surface_points(low)).max() < edge_squared / N / 6
    assert _area(low) == pytest.approx(area, rel=1e-2)


def test_the_auto_count_keeps_the_error_under_a_pixel_and_falls_with_distance(high):
    diagonal = float(np.linalg.norm(high.positions.max(axis=0) - high.positions.min(axis=0)))
    counts = []
    for distance in (1, 2, 4, 8):
        view_distance = distance * diagonal
        count = auto_triangle_count(high, view_distance=view_distance, fov=60, pixel_error=1, size=1080)
        counts.append(count)
        error = 2 * view_distance * math.tan(math.radians(30)) / 1080  # one pixel, in length
        low = decimate(high, count)
        assert _distance_to_torus(_surface_points(low)).max() < error, distance  # measured 0.6–0.9 px
    assert counts == sorted(counts, reverse=True) and counts[0] > 2 * counts[2]
    # The count is inversely proportional to the error allowed (until clipped).
    assert counts[0] / counts[1] == pytest.approx(2, rel=0.01)
    assert auto_triangle_count(high) == counts[0]  # default: one diagonal away
    assert auto_triangle_count(high, view_distance=1e-6) == high.triangle_count
    assert auto_triangle_count(high, view_distance=1e9) == 12


def test_edge_curvature_is_the_torus_largest_principal_curvature(high):
    # κ_max = max(1/N, |cos 2πt|/(M + N cos 2πt)) = 1/N everywhere on this torus.
    assert np.median(edge_curvature(high)) == pytest.approx(1 / N, rel=0.02)


def test_bad_arguments(high):
    for count in (0, -3, 2.5, True):
        with pytest.raises(UsageError):
            decimate(high, count)
    for arguments in ({"view_distance": 0}, {"pixel_error": -1}, {"fov": 180}, {"size": 0}):
        with pytest.raises(UsageError):
            auto_triangle_count(high, **arguments)
    assert decimate(high, 10**9).triangle_count == high.triangle_count
