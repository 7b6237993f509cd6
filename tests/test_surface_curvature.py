"""Mean curvature of meshes (normaltools.surface_curvature) against closed forms: a sphere +1/R,
the torus's H = ½(κ_s + κ_t) at each vertex (docs/conventions.md "Torus"), a plane 0, a cylinder
1/(2R); and the cavity mask."""

from __future__ import annotations

import numpy as np
import pytest

from normaltools.errors import UsageError
from normaltools.render.scenes import icosphere
from normaltools.surface_curvature import cavity_from_curvature, default_cavity_scale, vertex_mean_curvature
from normaltools.torus import tessellate_torus


def _icosphere(level, radius):
    """The library's icosphere (``render.scenes.icosphere``) as (positions, faces), vertices on the sphere."""
    sphere = icosphere(level, radius=radius)
    return sphere.positions, sphere.indices


def _grid(rows, cols):
    j, i = np.mgrid[0:rows, 0:cols]
    index = j * cols + i
    a, b, c, d = index[:-1, :-1], index[:-1, 1:], index[1:, :-1], index[1:, 1:]
    return np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])


def test_sphere_is_plus_one_over_r_with_an_error_that_falls_with_subdivision():
    radius = 2.5
    errors = []
    for level in (2, 3, 4):
        positions, faces = _icosphere(level, radius)
        curvature = vertex_mean_curvature(positions, faces)
        assert curvature.dtype == np.float32 and curvature.shape == (len(positions),)
        errors.append(float(np.abs(curvature - 1 / radius).max()))
    assert errors[0] < 1e-3 / radius
    assert errors[2] < errors[0]
    # Inside out (clockwise triangles): the sign follows the normals, −1/R.
    inverted = vertex_mean_curvature(positions, faces[:, ::-1])
    np.testing.assert_allclose(inverted, -1 / radius, rtol=1e-3)


def test_torus_at_each_vertex_with_seams_welded_second_order():
    major, minor = 1.0, 0.6  # M < 2N: H < 0 on the inner equator, ½(1/N − 1/(M − N))
    errors = []
    for segments in ((48, 24), (96, 48)):
        torus = tessellate_torus(major, minor, segments=segments, dtype=np.float64)
        _, t = torus.parameters.T
        cos = np.cos(2 * np.pi * t)
        exact = 0.5 * (cos / (major + minor * cos) + 1 / minor)  # ½(κ_s + κ_t), outward normal
        spacing = 2 * np.pi * (major + minor) / segments[0]
        for normals in (None, torus.normals):
            curvature = vertex_mean_curvature(torus.positions, torus.indices, normals)
            error = float(np.abs(curvature - exact).max())
            assert error < 0.6 * spacing**2, segments  # measured 0.53·spacing² at both sizes
            # Seam copies share the value of the welded surface.
            assert np.array_equal(curvature, curvature[torus.weld])
        errors.append(error)
        # The sign changes across the tube: concave on the inner equator, convex on the outer one.
        assert curvature[np.isclose(t, 0.5)].max() < 0 < curvature[np.isclose(t, 0.0)].min()
    assert errors[1] < 0.3 * errors[0]  # second order: a quarter per halving of the spacing


def test_plane_is_zero_and_its_boundary_takes_the_interior_value():
    rng = np.random.default_rng(1)
    x, y = np.meshgrid(np.linspace(0, 1, 9), np.linspace(0, 2, 7))
    positions = np.stack([x, y, np.zeros_like(x)], -1).reshape(-1, 3)
    positions[:, :2] += rng.uniform(-0.02, 0.02, (len(positions), 2))  # irregular, still flat
    tilt = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    curvature = vertex_mean_curvature(positions @ tilt.T, _grid(7, 9))
    assert np.abs(curvature).max() < 1e-9


def test_cylinder_is_one_over_two_r():
    radius, segments, rows = 0.75, 64, 9
    angle = 2 * np.pi * np.arange(segments + 1) / segments  # a duplicated seam column
    z = np.linspace(0, 2, rows)
    a, zz = np.meshgrid(angle, z)
    positions = np.stack([radius * np.cos(a), radius * np.sin(a), zz], -1).reshape(-1, 3)
    positions[np.isclose(a, 2 * np.pi).ravel()] = positions[np.isclose(a, 0).ravel()]  # bit-identical seam
    faces = _grid(rows, segments + 1)  # counter-clockwise seen from outside
    curvature = vertex_mean_curvature(positions, faces)
    spacing = 2 * np.pi * radius / segments
    np.testing.assert_allclose(curvature, 1 / (2 * radius), atol=spacing**2 / radius**3)


@pytest.mark.stability
def test_degenerate_triangles_isolated_vertices_and_zero_area_meshes_are_finite():
    positions, faces = _icosphere(2, 1.0)
    # A collinear triangle, a triangle on one point, and an isolated vertex added to a sphere.
    extra = np.array([[3.0, 0, 0], [4.0, 0, 0], [5.0, 0, 0], [9.0, 9, 9]])
    positions = np.concatenate([positions, extra, positions[:1]])
    base = len(positions) - 5
    faces = np.concatenate([faces, [[base, base + 1, base + 2], [0, 0, 0], [0, 0, len(positions) - 1]]])
    curvature = vertex_mean_curvature(positions, faces)
    assert np.isfinite(curvature).all()
    np.testing.assert_allclose(curvature[:base], 1.0, rtol=2e-3)  # the sphere is untouched
    assert np.array_equal(curvature[base:-1], np.zeros(4, np.float32))  # no area, isolated: 0
    # A mesh with no area at all, and one with no triangles.
    flat = np.zeros((3, 3))
    assert np.array_equal(vertex_mean_curvature(flat, [[0, 1, 2]]), np.zeros(3, np.float32))
    assert np.array_equal(vertex_mean_curvature(np.ones((4, 3)), np.zeros((0, 3), int)), np.zeros(4, np.float32))
    # Zero normals give no sign: 0.
    positions, faces = _icosphere(1, 1.0)
    assert np.array_equal(
        vertex_mean_curvature(positions, faces, np.zeros_like(positions)), np.zeros(len(positions), np.float32)
    )


def test_cavity_mask_is_half_on_flat_dark_in_creases_and_saturates_at_the_scale():
    curvature = np.array([0.0, -1.0, -2.0, 1.0, 0.5, -np.inf, np.nan], np.float32)
    mask = cavity_from_curvature(curvature, 1.0)
    assert mask.dtype == np.float32
    np.testing.assert_array_equal(mask, [0.5, 0.0, 0.0, 1.0, 0.75, 0.0, 0.5])
    assert cavity_from_curvature(np.float32(-0.5), 1.0) == 0.25
    positions = np.array([[0, 0, 0], [3, 4, 0]])
    assert default_cavity_scale(positions) == pytest.approx(0.05)
    for bad in (0, -1, np.nan, True, "1"):
        with pytest.raises(UsageError):
            cavity_from_curvature(curvature, bad)
