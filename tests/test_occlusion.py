"""Ambient occlusion, bent normals and thickness (``normaltools.occlusion``): the kernel against the
NumPy reference, and both against closed forms derived in docs/bake.md ("Ambient occlusion").

Monte-Carlo tolerances: ``MC_SIGMAS`` times the plain Monte-Carlo standard deviation of the mean
of M·R independent rays, √(p(1 − p)/(M·R)) for a fraction p. The direction set is stratified
(one ray per 1/R band of cos²θ) and rotated per point, which does better than independent rays
(the convergence test measures how much); where a tessellated mesh stands for a smooth surface,
the tolerance adds the band between the mesh's inscribed and circumscribed spheres, computed from
the mesh.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from normaltools import occlusion
from normaltools.errors import InvalidDataError, UsageError
from normaltools.raycast import build
from normaltools.reference import occlusion as reference
from normaltools.render.scenes import icosphere

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)

#: Standard deviations of plain Monte Carlo a closed-form test allows (module docstring).
MC_SIGMAS = 4.0


# --- meshes ----------------------------------------------------------------------------------------


def _grid(corner, edge_u, edge_v, cells):
    """A parallelogram corner + [0, 1]·edge_u + [0, 1]·edge_v split into cells × cells quads."""
    s = np.linspace(0.0, 1.0, cells + 1)
    u, v = np.meshgrid(s, s, indexing="ij")
    positions = np.asarray(corner) + u[..., None] * np.asarray(edge_u) + v[..., None] * np.asarray(edge_v)
    index = np.arange((cells + 1) ** 2).reshape(cells + 1, cells + 1)
    a, b, c, d = index[:-1, :-1], index[1:, :-1], index[1:, 1:], index[:-1, 1:]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return positions.reshape(-1, 3), faces


def _merge(*meshes):
    positions, faces, offset = [], [], 0
    for p, f in meshes:
        positions.append(p)
        faces.append(f + offset)
        offset += len(p)
    return np.concatenate(positions).astype(np.float32), np.concatenate(faces).astype(np.int32)


def _icosphere(level, radius=1.0, centre=(0.0, 0.0, 0.0)):
    """The library's icosphere (``render.scenes.icosphere``) as (positions, faces): 20·4^level triangles."""
    sphere = icosphere(level, radius=radius, centre=centre)
    return sphere.positions, sphere.indices


def _inradius(positions, faces, centre):
    """The distance from ``centre`` to the nearest face plane: the polyhedron holds that ball."""
    a, b, c = (positions[faces[:, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return float(np.abs(((a - centre) * normal).sum(axis=1)).min())


def _dome(radius, rings=16, segments=48):
    """A closed hemispherical dome over the plane z = 0, centre at the origin: latitude rings on the
    sphere (the last at z = 0) and a floor fan whose centre vertex is the origin."""
    theta = np.linspace(0, np.pi / 2, rings + 1)[1:]
    phi = np.arange(segments) * 2 * np.pi / segments
    ring = np.stack([np.sin(theta)[:, None] * np.cos(phi), np.sin(theta)[:, None] * np.sin(phi)], -1)
    points = np.concatenate([ring, np.cos(theta)[:, None, None] * np.ones((1, segments, 1))], -1).reshape(-1, 3)
    positions = np.concatenate([[[0, 0, 1]], points, [[0, 0, 0]]]) * radius
    index = 1 + np.arange(rings * segments).reshape(rings, segments)
    nxt = np.roll(index, -1, axis=1)
    faces = [np.stack([np.zeros(segments, int), index[0], nxt[0]], 1)]
    faces.append(np.stack([index[:-1], index[1:], nxt[1:]], -1).reshape(-1, 3))
    faces.append(np.stack([index[:-1], nxt[1:], nxt[:-1]], -1).reshape(-1, 3))
    faces.append(np.stack([np.full(segments, len(positions) - 1), nxt[-1], index[-1]], 1))
    return np.asarray(positions, np.float32), np.concatenate(faces).astype(np.int32)


def _floor_and_wall(size=4.0, cells=16):
    """The floor z = 0 for 0 <= x <= size, |y| <= size, and the wall x = 0 up to z = size."""
    floor = _grid((0, -size, 0), (size, 0, 0), (0, 2 * size, 0), cells)
    wall = _grid((0, -size, 0), (0, 2 * size, 0), (0, 0, size), cells)
    return _merge(floor, wall)


def _wall_ao(x, distance):
    a = np.minimum(np.asarray(x) / distance, 1.0)
    return 1 - (np.arccos(a) - a * np.sqrt(1 - a * a)) / np.pi


def _up(count):
    return np.tile(np.float32([0, 0, 1]), (count, 1))


# --- the direction set ---------------------------------------------------------------------------------


@pytest.mark.parametrize("normal", [(0, 0, 1), (0, 0, -1), (1, 0, 0), (0, 0, -1 + 1e-7), (0.6, 0, -0.8)])
def test_directions_are_cosine_weighted_unit_and_above_the_tangent_plane(normal):
    """The reference's set (the kernel's is compared with it below): unit vectors with d·n > 0 and
    the moments of the cosine-weighted density, E[cos θ] = 2/3 and E[cos²θ] = 1/2 (cos²θ uniform,
    and exactly so on the stratified set), E[d − (d·n)n] = 0; the Duff basis is orthonormal at
    n = (0, 0, −1), where the classic construction divides by 1 + n_z = 0."""
    n = np.asarray(normal, np.float64)
    n /= np.linalg.norm(n)
    b1, b2 = reference.duff_basis(n[None])
    basis = np.stack([b1[0], b2[0], n])
    np.testing.assert_allclose(basis @ basis.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(basis) == pytest.approx(1.0)
    rays = 4096
    d = reference.directions(np.tile(n, (8, 1)), rays, seed=3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=2), 1.0, atol=1e-12)
    cos = d @ n
    assert cos.min() > 0
    assert np.abs(cos.mean(axis=1) - 2 / 3).max() < 1e-3
    assert np.abs((cos**2).mean(axis=1) - 0.5).max() < 1 / rays
    assert np.abs((d - cos[..., None] * n).mean(axis=1)).max() < 2e-3


def test_rotations_differ_per_point_and_seed_and_the_set_is_stratified():
    """One ray per 1/R band of u₁ = 1 − cos²θ at every point; the rotation changes with the point
    index and the seed; the hash is PCG's (a known value: pcg(0) from the paper's constants)."""
    assert int(reference.pcg_hash(0)) == 129708002
    d = reference.directions(np.tile([0.0, 0, 1], (50, 1)), 37, seed=0)
    bands = np.floor((1 - d[..., 2] ** 2) * 37 + 1e-9).astype(int)
    assert all(sorted(row) == list(range(37)) for row in bands)
    r0, r1 = reference.rotations(np.arange(1000), 0), reference.rotations(np.arange(1000), 1)
    assert len(np.unique(r0, axis=0)) == 1000 and not np.isclose(r0, r1).all(axis=1).any()


# --- kernel against reference ----------------------------------------------------------------------------


def _soup(rng, count=240):
    centres = rng.uniform(-1, 1, (count, 1, 3))
    return (centres + rng.normal(0, 0.15, (count, 3, 3))).reshape(-1, 3).astype(np.float32), np.arange(
        3 * count, dtype=np.int32
    ).reshape(-1, 3)


def _compare_ao(queue, bvh, points, normals, **options):
    kernel = occlusion.ambient_occlusion(bvh, points, normals, queue=queue, **options)
    numpy = occlusion.ambient_occlusion(bvh, points, normals, backend="numpy", **options)
    rays = options["rays"]
    assert kernel.ao.dtype == np.float32 and kernel.bent.dtype == np.float32 and kernel.bent.shape == points.shape
    flipped = np.rint(np.abs(kernel.ao - numpy.ao) * rays)
    np.testing.assert_allclose(flipped, np.abs(kernel.ao - numpy.ao) * rays, atol=1e-3)  # whole rays
    # A ray flips only where float32 and float64 directions fall on two sides of an edge or of
    # `distance`: at most 1 in 2000 rays here (measured: none in these cases).
    assert flipped.sum() <= 2 + points.shape[0] * rays / 2000, flipped.sum()
    same = flipped == 0
    assert np.abs(kernel.bent[same] - numpy.bent[same]).max() < 1e-4
    np.testing.assert_allclose(np.linalg.norm(kernel.bent, axis=1), 1, atol=1e-6)
    return kernel, numpy


@pytest.mark.parametrize(
    "rays, distance, seed, offset",
    [(64, 0.4, 0, None), (13, 2.0, 12345, None), (1, 0.8, 7, 0.01), (100, 0.1, 2**32 - 1, 0.0)],
    ids=["64-rays", "13-rays", "1-ray", "100-rays-no-offset"],
)
def test_kernel_matches_reference_on_a_random_soup(queue, rng, rays, distance, seed, offset):
    positions, indices = _soup(rng)
    bvh = build(positions, indices)
    points = rng.uniform(-1, 1, (97, 3)).astype(np.float32)
    normals = rng.normal(size=(97, 3)).astype(np.float32)  # not unit: the function normalizes
    options = dict(rays=rays, distance=distance, seed=seed, offset=offset)
    kernel, numpy = _compare_ao(queue, bvh, points, normals, **options)
    assert 0 < kernel.ao.mean() < 1  # the case exercises both outcomes
    thick_k = occlusion.thickness(bvh, points, normals, queue=queue, **options)
    thick_n = occlusion.thickness(bvh, points, normals, backend="numpy", **options)
    assert thick_k.dtype == np.float32 and thick_k.shape == (97,)
    # Per ray, t in float32 against float64: 1e-6 relative; a flipped ray moves the mean by < D/R.
    close = np.abs(thick_k - thick_n) <= 1e-5 * distance
    assert np.count_nonzero(~close) <= 1 and (np.abs(thick_k - thick_n) <= distance / rays).all()


def test_kernel_matches_reference_on_grid_vertices_and_edges(queue):
    """Structured: the floor and wall, points on grid vertices, edge midpoints and the crease's
    neighbourhood, normals the floor's; batches split the points (the hash takes the global index)."""
    positions, indices = _floor_and_wall(size=2.0, cells=8)
    bvh = build(positions, indices)
    x, y = np.meshgrid(np.arange(1, 9) * 0.125, np.arange(-4, 5) * 0.125)
    points = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1).astype(np.float32)
    calls = []
    options = dict(rays=48, distance=0.75, seed=5)
    kernel, numpy = _compare_ao(queue, bvh, points, _up(len(points)), **options)
    batched = occlusion.ambient_occlusion(
        bvh, points, _up(len(points)), queue=queue, progress=lambda *a: calls.append(a), **options
    )
    np.testing.assert_array_equal(batched.ao, kernel.ao)
    assert calls[-1] == (len(points), len(points))


def test_batches_draw_the_same_directions_as_one_pass(queue, monkeypatch):
    positions, indices = _floor_and_wall(size=2.0, cells=4)
    bvh = build(positions, indices)
    points = np.stack([np.linspace(0.01, 1, 50), np.zeros(50), np.zeros(50)], 1).astype(np.float32)
    whole = occlusion.ambient_occlusion(bvh, points, _up(50), rays=16, distance=1.0, queue=queue)
    monkeypatch.setattr(occlusion, "BATCH", 16 * 7)
    calls = []
    parts = occlusion.ambient_occlusion(
        bvh, points, _up(50), rays=16, distance=1.0, queue=queue, progress=lambda *a: calls.append(a)
    )
    np.testing.assert_array_equal(parts.ao, whole.ao)
    np.testing.assert_array_equal(parts.bent, whole.bent)
    assert calls == [(min(50, k), 50) for k in range(7, 57, 7)]


# --- closed forms ----------------------------------------------------------------------------------------


@pytest.mark.stability
def test_an_open_plane_is_unoccluded(backend, rng):
    """AO = 1 exactly at any distance (every ray leaves the plane upwards), the bent normal is n
    within Monte Carlo, points on grid vertices and edges included; thickness = D (nothing below)."""
    positions, indices = _merge(_grid((-4, -4, 0), (8, 0, 0), (0, 8, 0), 8))
    bvh = build(positions, indices)
    vertices = np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1]), -1).reshape(-1, 2)
    on_edges = np.concatenate([vertices, vertices + [0.5, 0], vertices + [0.25, 0.25]])
    points = np.concatenate([on_edges, rng.uniform(-2, 2, (20, 2))])
    points = np.concatenate([points, np.zeros((len(points), 1))], 1).astype(np.float32)
    for distance in (0.01, 3.0, 100.0):
        result = occlusion.ambient_occlusion(
            bvh, points, _up(len(points)), rays=64, distance=distance, **backend.options
        )
        np.testing.assert_array_equal(result.ao, 1.0)
        assert (result.bent[:, 2] > 0.97).all()
    thick = occlusion.thickness(bvh, points, _up(len(points)), rays=16, distance=2.0, **backend.options)
    np.testing.assert_array_equal(thick, np.float32(2.0))


def test_floor_beside_an_infinite_wall(queue):
    """AO = 1 − (acos a − a√(1 − a²))/π, a = min(x/D, 1): → ½ at the crease, 1 beyond x = D.
    The wall reaches farther than D from every point, so it is infinite for these rays."""
    positions, indices = _floor_and_wall(size=4.0, cells=16)
    bvh = build(positions, indices)
    distance, per_x, rays = 1.0, 64, 256
    xs = np.array([1e-3, 0.05, 0.2, 0.5, 0.8, 0.99, 1.2])
    y = np.linspace(-1, 1, per_x)
    points = np.stack([np.repeat(xs, per_x), np.tile(y, len(xs)), np.zeros(len(xs) * per_x)], 1).astype(np.float32)
    ao = occlusion.ambient_occlusion(bvh, points, _up(len(points)), rays=rays, distance=distance, queue=queue).ao
    measured = ao.reshape(len(xs), per_x).mean(axis=1)
    exact = _wall_ao(xs, distance)
    sigma = np.sqrt(exact * (1 - exact) / (per_x * rays))
    assert (np.abs(measured - exact) <= MC_SIGMAS * sigma + 1e-6).all(), np.c_[xs, measured, exact]
    assert measured[0] == pytest.approx(0.5, abs=0.01)


def _sphere_case(d, beta, r=1.0, level=3):
    centre = d * np.array([math.sin(beta), 0.0, math.cos(beta)])
    positions, faces = _icosphere(level, r, centre)
    return positions.astype(np.float32), faces.astype(np.int32), centre, _inradius(positions, faces, centre)


def _cap_bent(c, n, alpha):
    """The closed form: the cosine-weighted mean of the unoccluded hemisphere, (2/3)n minus the
    cap's ∫ d (d·n) dω/π = [A (c·n) c + B (n − (c·n) c)]/π, μ = cos α, A = 2π(1 − μ³)/3,
    B = π(1 − μ) − A/2; normalized."""
    mu = math.cos(alpha)
    a = 2 * math.pi * (1 - mu**3) / 3
    b = math.pi * (1 - mu) - a / 2
    cn = float(c @ n)
    m = 2 / 3 * n - (a * cn * c + b * (n - cn * c)) / math.pi
    return m / np.linalg.norm(m)


@pytest.mark.parametrize("beta_degrees", [0, 35, 60])
def test_a_sphere_above_the_point(queue, beta_degrees):
    """A sphere of radius r, centre at d > r at angle β from n, its cap wholly above the horizon
    (β + asin(r/d) < 90°), D = d + r ≥ √(d² − r²): AO = 1 − cos β (r/d)²; the bent normal is n
    on the normal and tilts away from the centre by the cap's closed form (``_cap_bent``). The
    icosphere lies between its inscribed ball (radius from the mesh) and the sphere: the AO lies
    between the two balls' values, and so (the tolerance assumes) does the bent normal."""
    d, r, beta = 3.0, 1.0, math.radians(beta_degrees)
    positions, faces, centre, inner = _sphere_case(d, beta, r)
    bvh = build(positions, faces)
    count, rays = 256, 1024
    points = np.zeros((count, 3), np.float32)
    result = occlusion.ambient_occlusion(bvh, points, _up(count), rays=rays, distance=d + r, offset=0.0, queue=queue)
    outer_ao, inner_ao = 1 - math.cos(beta) * (r / d) ** 2, 1 - math.cos(beta) * (inner / d) ** 2
    sigma = math.sqrt(outer_ao * (1 - outer_ao) / (count * rays))
    measured = float(result.ao.mean())
    assert outer_ao - MC_SIGMAS * sigma <= measured <= inner_ao + MC_SIGMAS * sigma, (measured, outer_ao, inner_ao)
    n, c = np.array([0.0, 0, 1]), centre / d
    outer, inner_bent = _cap_bent(c, n, math.asin(r / d)), _cap_bent(c, n, math.asin(inner / d))
    bent = result.bent.astype(np.float64).mean(axis=0)
    bent /= np.linalg.norm(bent)
    # Per ray the component across n has variance E[sin²θ]/2 = 1/4; the mean vector's length ≈ 2/3.
    angle_sigma = 0.5 / math.sqrt(count * rays) / (2 / 3)
    band = math.acos(min(1.0, float(outer @ inner_bent)))
    error = math.acos(min(1.0, float(bent @ outer)))
    assert error <= MC_SIGMAS * angle_sigma + band, (error, angle_sigma, band)
    if beta_degrees == 0:
        assert outer @ n == pytest.approx(1.0)
    else:  # the tilt is away from the centre and far larger than the tolerance
        assert bent[0] < 0 and math.acos(float(outer @ n)) > 5 * (MC_SIGMAS * angle_sigma + band)


@pytest.mark.stability
def test_the_centre_of_a_closed_dome(backend):
    """AO = 0 for D > R (every ray meets the dome; the bent normal is then exactly n) and 1 for
    D < R: here D beyond the dome's circumscribed radius, and D inside its inscribed one (from the
    mesh). The point is the floor fan's centre vertex."""
    radius = 2.0
    positions, faces = _dome(radius, rings=6, segments=16)
    bvh = build(positions, faces)
    inner = _inradius(positions.astype(np.float64), faces[:-16], np.zeros(3))  # the dome, not the floor fan
    points = np.zeros((3, 3), np.float32)
    normals = np.float32([[0, 0, 1], [0, 0, 1], [0.1, 0, 1]])
    occluded = occlusion.ambient_occlusion(bvh, points, normals, rays=32, distance=radius * 1.01, **backend.options)
    np.testing.assert_array_equal(occluded.ao, 0.0)
    unit = normals / np.linalg.norm(normals.astype(np.float64), axis=1, keepdims=True)
    np.testing.assert_array_equal(occluded.bent, unit.astype(np.float32))  # n itself, as given (made unit)
    free = occlusion.ambient_occlusion(bvh, points, normals, rays=32, distance=inner * 0.99, **backend.options)
    np.testing.assert_array_equal(free.ao, 1.0)


def test_rms_error_falls_at_least_as_fast_as_one_over_root_n(queue):
    """The floor at a = x/D = ½ beside the wall (exact planes: no tessellation error): the RMS error
    over points and seeds against the closed form, for N = 16 … 256 rays, falls with a fitted
    log-log slope of at most −½ (plain Monte Carlo's); the stratified set does better."""
    positions, indices = _floor_and_wall(size=4.0, cells=4)
    bvh = build(positions, indices)
    exact = float(_wall_ao(0.5, 1.0))
    points = np.stack([np.full(64, 0.5), np.linspace(-1, 1, 64), np.zeros(64)], 1).astype(np.float32)
    counts = np.array([16, 32, 64, 128, 256])
    rms = []
    for rays in counts:
        errors = [
            occlusion.ambient_occlusion(bvh, points, _up(64), rays=int(rays), distance=1.0, seed=seed, queue=queue).ao
            - exact
            for seed in range(8)
        ]
        rms.append(float(np.sqrt(np.mean(np.square(errors)))))
    slope = np.polyfit(np.log(counts), np.log(rms), 1)[0]
    assert slope <= -0.5, (slope, rms)


@pytest.mark.parametrize("t", [0.25, 0.6])
def test_slab_thickness(backend, t):
    """A slab of thickness t ≤ D below the point: the fraction of inward rays meeting the far side
    within D is 1 − (t/D)² (1 − AO of the rays about −n), and the mean distance with misses
    counted as D is 2t − t²/D, with t the distance from the offset origin (t − offset)."""
    distance, size = 1.0, 3.0
    top = _grid((-size, -size, 0), (2 * size, 0, 0), (0, 2 * size, 0), 6)
    bottom = _grid((-size, -size, -t), (2 * size, 0, 0), (0, 2 * size, 0), 6)
    positions, indices = _merge(top, bottom)
    bvh = build(positions, indices)
    count, rays = (24, 64) if backend.name == "numpy" else (128, 256)
    points = np.stack([np.linspace(-1, 1, count), np.linspace(1, -1, count), np.zeros(count)], 1).astype(np.float32)
    normals = _up(count)
    offset = occlusion.default_offset(bvh)
    inner = t - offset
    thick = occlusion.thickness(bvh, points, normals, rays=rays, distance=distance, **backend.options)
    exact_mean = 2 * inner - inner**2 / distance
    # A ray's distance lies in [t, D]: its standard deviation is at most (D − t)/2.
    sigma = (distance - inner) / 2 / math.sqrt(count * rays)
    assert abs(float(thick.mean()) - exact_mean) <= MC_SIGMAS * sigma, (thick.mean(), exact_mean)
    hit = 1 - occlusion.ambient_occlusion(bvh, points, -normals, rays=rays, distance=distance, **backend.options).ao
    exact_hit = 1 - (inner / distance) ** 2
    sigma = math.sqrt(exact_hit * (1 - exact_hit) / (count * rays))
    assert abs(float(hit.mean()) - exact_hit) <= MC_SIGMAS * sigma, (hit.mean(), exact_hit)


def test_default_distance_and_offset_follow_the_bounding_box():
    positions = np.float32([[0, 0, 0], [3, 0, 0], [0, 4, 0], [0, 0, 12], [1, 1, 1]])
    assert occlusion.default_distance(positions) == pytest.approx(0.1 * 13)
    bvh = build(positions[:3], np.int32([[0, 1, 2]]))
    assert occlusion.default_offset(bvh) == pytest.approx(1e-5 * 5)
    with pytest.raises(InvalidDataError):
        occlusion.default_distance(np.zeros((3, 3)))
    with pytest.raises(InvalidDataError):
        occlusion.default_distance(np.zeros((0, 3)))


# --- stability ---------------------------------------------------------------------------------------


@pytest.mark.stability
def test_grazing_normals(backend):
    """A shading normal tilted γ from the plane's: the rays below the plane are occluded, the
    cosine-weighted measure of that lune is (1 − cos γ)/2, so AO = (1 + cos γ)/2 (a Nusselt
    projection: the great circle of the plane projects to a half-ellipse of axes 1 and cos γ). Up
    to 86.4° (cos γ > 1/16, the tmin rule) this holds; beyond, and at 90° (the origin in the plane),
    rays start beneath the tmin and pass: AO is finite in [(1 + cos γ)/2, 1], the bent normal unit."""
    positions, indices = _merge(_grid((-4, -4, 0), (8, 0, 0), (0, 8, 0), 4))
    bvh = build(positions, indices)
    count, rays = (8, 64) if backend.name == "numpy" else (64, 256)
    points = np.zeros((count, 3), np.float32)
    points[:, 0] = np.linspace(-1, 1, count)
    for degrees in (30, 80, 89, 90):
        gamma = math.radians(degrees)
        normals = np.tile(np.float32([math.sin(gamma), 0, math.cos(gamma)]), (count, 1))
        result = occlusion.ambient_occlusion(bvh, points, normals, rays=rays, distance=1.0, **backend.options)
        assert np.isfinite(result.ao).all() and np.isfinite(result.bent).all()
        np.testing.assert_allclose(np.linalg.norm(result.bent, axis=1), 1, atol=1e-6)
        exact = (1 + math.cos(gamma)) / 2
        sigma = math.sqrt(exact * (1 - exact) / (count * rays))
        if math.cos(gamma) > occlusion.TMIN_FRACTION:
            assert abs(float(result.ao.mean()) - exact) <= MC_SIGMAS * sigma, (degrees, result.ao.mean(), exact)
        else:
            assert exact - MC_SIGMAS * sigma <= result.ao.mean() <= 1.0


@pytest.mark.stability
def test_zero_length_and_non_finite_inputs_are_refused():
    positions, indices = _merge(_grid((-1, -1, 0), (2, 0, 0), (0, 2, 0), 2))
    bvh = build(positions, indices)
    points = np.zeros((3, 3), np.float32)
    normals = _up(3)
    for function in (occlusion.ambient_occlusion, occlusion.thickness):
        bad_normals = normals.copy()
        bad_normals[1] = 0
        with pytest.raises(InvalidDataError, match="zero length .*point 1"):
            function(bvh, points, bad_normals, distance=1.0)
        for array in ("points", "normals"):
            values = {"points": points.copy(), "normals": normals.copy()}
            values[array][2, 1] = np.nan
            with pytest.raises(InvalidDataError, match=f"{array} must be finite"):
                function(bvh, values["points"], values["normals"], distance=1.0)
        for distance in (0.0, -1.0, math.nan, math.inf):
            with pytest.raises(UsageError, match="distance must be finite and > 0"):
                function(bvh, points, normals, distance=distance)
        for rays in (0, -3, 2.5, occlusion.MAX_RAYS + 1):
            with pytest.raises(UsageError, match="rays must be a whole number"):
                function(bvh, points, normals, rays=rays, distance=1.0)
        for offset in (-1e-3, math.nan):
            with pytest.raises(UsageError, match="offset must be finite"):
                function(bvh, points, normals, distance=1.0, offset=offset)
        with pytest.raises(UsageError, match="seed"):
            function(bvh, points, normals, distance=1.0, seed=-1)
        with pytest.raises(UsageError, match="one shape"):
            function(bvh, points, normals[:2], distance=1.0)


@pytest.mark.stability
def test_empty_input_and_a_single_ray(backend):
    """N = 0: empty (0,) and (0, 3) float32 arrays, no kernel call; rays = 1: AO is 0 or 1 and the
    bent normal is that ray or n."""
    positions, faces = _dome(1.0, rings=4, segments=8)
    bvh = build(positions, faces)
    empty = occlusion.ambient_occlusion(bvh, np.zeros((0, 3)), np.zeros((0, 3)), distance=1.0, **backend.options)
    assert empty.ao.shape == (0,) and empty.bent.shape == (0, 3)
    assert empty.ao.dtype == empty.bent.dtype == np.float32
    thick = occlusion.thickness(bvh, np.zeros((0, 3)), np.zeros((0, 3)), distance=1.0, **backend.options)
    assert thick.shape == (0,) and thick.dtype == np.float32
    points = np.float32([[0, 0, 0.1], [0, 0, 0.1]])
    one = occlusion.ambient_occlusion(bvh, points, _up(2), rays=1, distance=0.5, **backend.options)
    np.testing.assert_array_equal(one.ao, 1.0)
    assert (one.bent[:, 2] > 0).all() and not np.allclose(one.bent, _up(2))
    shut = occlusion.ambient_occlusion(bvh, points, _up(2), rays=1, distance=5.0, **backend.options)
    np.testing.assert_array_equal(shut.ao, 0.0)
    np.testing.assert_array_equal(shut.bent, _up(2))


@pytest.mark.stability
def test_downward_normals_and_the_duff_singularity(backend):
    """n = (0, 0, −1) and n_z = −1 + 10⁻⁷ (1 + n_z = 0 breaks the classic basis): a plane seen from
    below is open (AO = 1 exactly) and a slab's thickness below a ceiling is finite and ≤ D."""
    positions, indices = _merge(_grid((-4, -4, 0), (8, 0, 0), (0, 8, 0), 4))
    bvh = build(positions, indices)
    normals = np.float32([[0, 0, -1], [0, 1e-4, -1], [1e-7, 0, -1]])
    points = np.zeros((3, 3), np.float32)
    result = occlusion.ambient_occlusion(bvh, points, normals, rays=64, distance=1.0, **backend.options)
    np.testing.assert_array_equal(result.ao, 1.0)
    assert (result.bent[:, 2] < -0.9).all()
    thick = occlusion.thickness(bvh, points, -normals, rays=64, distance=1.0, **backend.options)
    np.testing.assert_array_equal(thick, np.float32(1.0))  # n = +z: rays about (0, 0, −1), open below


@pytest.mark.stability
def test_a_point_on_the_concave_crease(backend):
    """The point on the floor–wall edge. With the bisecting normal n = (1, 0, 1)/√2 (what
    interpolated normals give there) the origin leaves both faces and the rays towards either are
    occluded: two disjoint lunes of tilt 45°, each (1 − cos 45°)/2 (the grazing-normal closed form),
    so AO = cos 45° = 1/√2. With the floor's own normal the origin lies in the wall's plane and
    the rays into the wall start at t = 0 ≤ tmin: the wall does not occlude, AO = 1 (documented in
    docs/bake.md, "Offset and tmin"); finite either way."""
    positions, indices = _floor_and_wall(size=2.0, cells=4)
    bvh = build(positions, indices)
    count, rays = (8, 64) if backend.name == "numpy" else (64, 256)
    points = np.stack([np.zeros(count), np.linspace(-0.5, 0.5, count), np.zeros(count)], 1).astype(np.float32)
    bisecting = np.tile(np.float32([1, 0, 1]), (count, 1))
    result = occlusion.ambient_occlusion(bvh, points, bisecting, rays=rays, distance=1.0, **backend.options)
    exact = math.sqrt(0.5)
    sigma = math.sqrt(exact * (1 - exact) / (count * rays))
    assert abs(float(result.ao.mean()) - exact) <= MC_SIGMAS * sigma, result.ao.mean()
    floor_normal = occlusion.ambient_occlusion(bvh, points, _up(count), rays=rays, distance=1.0, **backend.options)
    np.testing.assert_array_equal(floor_normal.ao, 1.0)
