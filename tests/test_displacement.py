"""Displacement of the torus: exact normals against finite differences, averaged normals converging
at second order, seams without cracks, prefiltering against aliasing, folding detected, kernel
against reference, and the bump-mapped twin."""

from __future__ import annotations

import math

import numpy as np
import pytest
from comparison import assert_angles_below, assert_close, assert_equal

from normaltools.displacement import (
    DEGENERATE_NORMAL,
    bump_and_displacement,
    bump_strength,
    displace_torus,
    height_values,
    vertex_spacing,
)
from normaltools.errors import InvalidDataError, UsageError
from normaltools.frames import tangent_to_world
from normaltools.height_prefilter import prefilter_sigma
from normaltools.reference import displacement as reference
from normaltools.reference import torus as reference_torus
from normaltools.torus import tessellate_torus
from normaltools.vectors import angle_degrees

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)


def smooth_height(rows=16, columns=32, dtype=np.float32):
    """A periodic map with a few low frequencies (texel centres), values in [0, 1]."""
    r, c = np.mgrid[0:rows, 0:columns] + 0.5
    h = 0.5 + 0.3 * np.sin(2 * np.pi * c / columns) * np.cos(4 * np.pi * r / rows)
    h += 0.2 * np.cos(2 * np.pi * (3 * c / columns + r / rows))
    return h.astype(dtype)


def test_exact_normal_is_the_cross_product_of_the_displaced_partials(rng):
    """Finite differences of P' = P + k h N in s and t give the normal the closed form predicts."""
    height = smooth_height(dtype=np.float64)
    parameters = rng.uniform(0, 1, (300, 2))
    keywords = dict(major=1.0, minor=0.3, scale=0.08, uv_scale=(2, 1))
    _, normals, tangents, *_ = reference.displace_torus_points(parameters, height, **keywords)
    step = 1e-6

    def moved(ds, dt):
        return reference.displace_torus_points(parameters + [ds, dt], height, **keywords)[0]

    partial_s = (moved(step, 0) - moved(-step, 0)) / (2 * step)
    partial_t = (moved(0, step) - moved(0, -step)) / (2 * step)
    assert normals.dtype == np.float64
    assert_angles_below(normals, np.cross(partial_s, partial_t), 1e-5, what="N' against P'_s × P'_t")
    assert_angles_below(tangents, partial_s - np.sum(partial_s * normals, -1, keepdims=True) * normals, 1e-5)


def test_bspline_derivatives_match_finite_differences(rng):
    height = rng.uniform(0, 1, (9, 13))
    u, v = rng.uniform(-1, 2, (2, 200))
    h, h_u, h_v = reference.sample_height(height, u, v)
    step = 1e-6
    assert_close(
        h_u,
        (reference.sample_height(height, u + step, v)[0] - reference.sample_height(height, u - step, v)[0])
        / (2 * step),
        atol=1e-5,
    )
    assert_close(
        h_v,
        (reference.sample_height(height, u, v + step)[0] - reference.sample_height(height, u, v - step)[0])
        / (2 * step),
        atol=1e-5,
    )
    # Partition of unity: a constant map samples to that constant, with zero derivatives.
    constant = reference.sample_height(np.full((5, 7), 0.25), u, v)
    assert_close(constant[0], np.full(200, 0.25), atol=1e-15)
    assert_close(constant[1], np.zeros(200), atol=1e-12)


def test_averaged_normals_converge_to_the_exact_normal_at_second_order(backend):
    height = smooth_height()
    errors = []
    for n in (16, 32, 64, 128):
        mesh = tessellate_torus(1.0, 0.3, segments=(2 * n, n), **backend.options)
        displaced = displace_torus(mesh, height, scale=0.05, prefilter=False, **backend.options)
        assert displaced.averaged_normals.dtype == np.float32
        errors.append(angle_degrees(displaced.averaged_normals, displaced.mesh.normals).max())
    orders = [math.log2(coarse / fine) for coarse, fine in zip(errors, errors[1:])]
    assert all(1.9 < order < 2.1 for order in orders), (errors, orders)


@pytest.mark.stability
@pytest.mark.parametrize("uv_scale", [(1, 1), (3, 2), (-2, 1)], ids=str)
def test_seams_are_bit_identical_and_heights_repeat(backend, uv_scale):
    mesh = tessellate_torus(1.0, 0.3, segments=(13, 7), uv_scale=uv_scale, **backend.options)
    height = smooth_height(11, 17)
    displaced = displace_torus(mesh, height, scale=0.05, prefilter=False, **backend.options)
    weld = mesh.weld
    for name in ("positions", "normals", "tangents"):
        field = getattr(displaced.mesh, name)
        assert field.dtype == np.float32
        assert_equal(field, field[weld], what=f"{name} of seam duplicates")
    assert_equal(displaced.averaged_normals, displaced.averaged_normals[weld])
    assert_equal(displaced.displacement, displaced.displacement[weld])
    # Repeat wrapping: sampling at the duplicates' own uv (u = a, v = b) gives the same bits.
    values = height_values(height)
    own = reference.sample_height(values, mesh.uv[:, 0], mesh.uv[:, 1])[0]
    assert_equal(own, own[weld], what="heights sampled at the seam's own uv")
    assert_equal(displaced.mesh.uv, mesh.uv)
    assert_equal(displaced.mesh.indices, mesh.indices)


def test_displaced_frames_are_orthonormal_and_keep_handedness(backend):
    mesh = tessellate_torus(1.0, 0.3, segments=(20, 10), uv_scale=(1, -1), **backend.options)
    displaced = displace_torus(mesh, smooth_height(), scale=0.1, **backend.options)
    normals, tangents = displaced.mesh.normals, displaced.mesh.tangents
    ones = np.ones(len(normals))
    assert_close(np.linalg.norm(normals, axis=-1), ones, atol=2e-6)
    assert_close(np.linalg.norm(tangents[:, :3], axis=-1), ones, atol=2e-6)
    assert_close(np.sum(normals * tangents[:, :3], -1), 0 * ones, atol=2e-6)
    assert_equal(tangents[:, 3], mesh.tangents[:, 3])
    assert (tangents[:, 3] == -1).all()
    # Geometry moved by exactly k h along the undisplaced normal.
    offset = np.sum((displaced.mesh.positions - mesh.positions) * mesh.normals, -1)
    assert_close(offset, displaced.displacement, atol=2e-6)


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
@pytest.mark.parametrize("uv_scale,prefilter", [((1, 1), False), ((3, -2), True), ((-1, 5), True)], ids=str)
def test_kernel_matches_reference(queue, rng, dtype, uv_scale, prefilter):
    mesh = tessellate_torus(2.0, 0.7, segments=(15, 9), uv_scale=uv_scale, dtype=dtype, backend="numpy")
    height = rng.uniform(0, 1, (23, 31)).astype(dtype)
    kernel = displace_torus(mesh, height, scale=0.2, prefilter=prefilter, queue=queue)
    expected = displace_torus(mesh, height, scale=0.2, prefilter=prefilter, backend="numpy")
    tolerance = 2e-6 if dtype == np.float32 else 1e-12
    assert kernel.mesh.positions.dtype == dtype and kernel.displacement.dtype == dtype
    assert_close(kernel.mesh.positions, expected.mesh.positions, atol=tolerance * 3, what="positions")
    assert_close(kernel.displacement, expected.displacement, atol=tolerance, what="displacement")
    angle = 5e-4 if dtype == np.float32 else 1e-9
    assert_angles_below(kernel.mesh.normals, expected.mesh.normals, angle, what="normals")
    assert_angles_below(kernel.mesh.tangents[:, :3], expected.mesh.tangents[:, :3], angle, what="tangents")
    assert_angles_below(kernel.averaged_normals, expected.averaged_normals, angle, what="averaged")
    assert_equal(kernel.flags, expected.flags)


@pytest.mark.stability
def test_folding_is_detected_where_the_closed_form_predicts(backend):
    """Constant height 1 with k = 1.1 (M − N): the inner side folds (1 + k κ_s <= 0 near t = 1/2)."""
    major, minor = 1.0, 0.3
    mesh = tessellate_torus(major, minor, segments=(24, 16), **backend.options)
    scale = -1.1 * minor  # inward by more than the tube radius: 1 + k/N < 0 everywhere
    everywhere = displace_torus(mesh, np.ones((4, 4), np.float32), scale=scale, **backend.options)
    assert everywhere.folded.all() and everywhere.folded_count == mesh.vertex_count
    scale = 1.1 * (major - minor)  # outward: κ_s = cos 2πt/(M + N cos 2πt) < −1/k on the inner side
    inner = displace_torus(mesh, np.ones((4, 4), np.float32), scale=scale, **backend.options)
    kappa_s, _ = reference_torus.torus_curvatures(mesh.parameters[:, 1].astype(np.float64), major=major, minor=minor)
    assert_equal(inner.folded, 1 + scale * kappa_s <= 0)
    assert 0 < inner.folded_count < mesh.vertex_count
    for result in (everywhere, inner):
        assert np.isfinite(result.mesh.normals).all() and np.isfinite(result.mesh.tangents).all()
        assert_close(np.linalg.norm(result.mesh.normals, axis=-1), np.ones(mesh.vertex_count), atol=2e-6)


@pytest.mark.stability
def test_a_normal_without_length_falls_back_to_the_undisplaced_normal(backend):
    """k h = −N on a constant map collapses the tube to its centre circle: A_t = 0, N' = 0."""
    mesh = tessellate_torus(1.0, 0.25, segments=(8, 4), **backend.options)
    collapsed = displace_torus(mesh, np.ones((2, 2), np.float32), scale=-0.25, **backend.options)
    assert (collapsed.flags & DEGENERATE_NORMAL).all()  # FOLDED too, or not: A_t is ±round-off
    assert_equal(collapsed.mesh.normals, mesh.normals)
    assert np.isfinite(collapsed.mesh.tangents).all()


@pytest.mark.stability
def test_prefilter_stops_geometry_aliasing():
    """A texture at 33 cycles around, on 32 vertex columns, aliases to one false cycle of relief."""
    n_s, n_t, columns = 32, 8, 256
    c = np.arange(columns) + 0.5
    height = np.tile(0.5 + 0.5 * np.sin(2 * np.pi * 33 * c / columns), (16, 1)).astype(np.float32)
    mesh = tessellate_torus(1.0, 0.25, segments=(n_s, n_t), backend="numpy")
    assert vertex_spacing(mesh, height.shape) == (2.0, 8.0)
    raw = displace_torus(mesh, height, scale=1.0, prefilter=False, backend="numpy").displacement
    filtered = displace_torus(mesh, height, scale=1.0, prefilter=True, backend="numpy").displacement
    assert raw.dtype == filtered.dtype == np.float32
    assert np.ptp(raw) > 0.8  # nearly the full amplitude, at the wrong frequency
    assert np.ptp(filtered) < 0.02 * np.ptp(raw)
    assert prefilter_sigma([0.5, 8.0]).tolist() == [0.0, 4.0]


def test_height_values_follow_the_one_dtype_policy_for_signed_and_bool_maps():
    """unit_heights' policy: signed integers span their range (minimum → 0, maximum → 1), bool is 0 or 1."""
    signed = height_values(np.array([[-32768, 32767], [0, -1]], np.int16))
    assert signed.dtype == np.float32
    assert signed.tolist() == [[0.0, 1.0], [np.float32(32768 / 65535), np.float32(32767 / 65535)]]
    flags = height_values(np.array([[False, True]]))
    assert flags.dtype == np.float32 and flags.tolist() == [[0.0, 1.0]]
    mesh = tessellate_torus(1.0, 0.25, segments=(8, 4), backend="numpy")
    for top in (np.full((4, 4), 32767, np.int16), np.ones((4, 4, 1), bool)):  # height 1 everywhere
        displaced = displace_torus(mesh, top, scale=0.1, backend="numpy")
        assert_close(displaced.displacement, np.full(mesh.vertex_count, 0.1), atol=1e-7)


def test_height_values_and_usage_errors():
    assert height_values(np.array([[0, 255]], np.uint8)).tolist() == [[0.0, 1.0]]
    assert height_values(np.array([[65535]], np.uint16)).dtype == np.float32
    assert height_values(np.zeros((2, 2, 1), np.float64)).dtype == np.float64
    mesh = tessellate_torus(1.0, 0.25, segments=(8, 4), backend="numpy")
    with pytest.raises(UsageError, match="channel"):
        displace_torus(mesh, np.zeros((4, 4, 3)), scale=1, backend="numpy")
    with pytest.raises(InvalidDataError, match="real numbers"):
        displace_torus(mesh, np.zeros((4, 4), np.complex64), scale=1, backend="numpy")
    with pytest.raises(InvalidDataError, match="NaN"):
        displace_torus(mesh, np.full((4, 4), np.nan), scale=1, backend="numpy")
    with pytest.raises(UsageError, match="finite"):
        displace_torus(mesh, np.zeros((4, 4)), scale=float("inf"), backend="numpy")
    with pytest.raises(UsageError, match="TorusMesh"):
        displace_torus(mesh.positions, np.zeros((4, 4)), scale=1, backend="numpy")


def test_bump_map_imitates_the_displacement_where_texels_are_square(backend):
    """The normal map, taken to world space by the undisplaced frame, matches the displaced normal
    on the tube's centre line (t = 1/4, 3/4), where the strength is exact for square texels, up to
    the two differences the math predicts, and no more."""
    major, minor, size, scale = 1.0, 0.25, 66, 0.03
    # Square texels on the centre line: |a| W / M = |b| H / N, so a = 4 for b = 1. With H = W = 66
    # the centre line v = 1/4, 3/4 falls on texel-centre rows (y = (1 − v)·66 − 0.5 = 49, 16), and
    # n_s = 2·a·W = 528 puts every odd vertex column on a texel centre (x = i/2 − 0.5).
    height = smooth_height(size, size)
    mesh = tessellate_torus(major, minor, segments=(2 * 4 * size, 64), uv_scale=(4, 1), **backend.options)
    strength = bump_strength(mesh, height.shape, scale)
    assert strength == pytest.approx(scale * 4 * size / (2 * math.pi))
    pair = bump_and_displacement(mesh, height, scale=scale, prefilter=False, **backend.options)
    assert pair.normal_map.shape == (size, size, 3) and pair.normal_map.dtype == np.float32
    assert pair.bump_mesh is mesh
    assert_equal(pair.displaced.mesh.uv, pair.bump_mesh.uv)

    x = mesh.uv[:, 0].astype(np.float64) * size - 0.5
    y = (1 - mesh.uv[:, 1].astype(np.float64)) * size - 0.5
    at_centre = (np.abs(x - np.rint(x)) < 1e-3) & (np.abs(y - np.rint(y)) < 1e-3)
    chosen = at_centre & ((mesh.parameters[:, 1] == 0.25) | (mesh.parameters[:, 1] == 0.75))
    assert chosen.sum() == 2 * 4 * size  # both lines, every texel column a = 4 times
    column = np.rint(x[chosen]).astype(int) % size
    row = np.rint(y[chosen]).astype(int) % size
    bumped = tangent_to_world(pair.normal_map[row, column], mesh.tangents[chosen], mesh.normals[chosen])
    displaced = pair.displaced.mesh.normals[chosen]
    flat = np.radians(angle_degrees(mesh.normals[chosen], displaced))
    error = np.radians(angle_degrees(bumped, displaced))
    assert flat.max() > np.radians(3)  # the relief is visible

    # What each side is, in tangent-space slopes (n ∝ (p, 1)) at a texel centre, with D_x, D_y
    # the central differences along the column and the row and s = strength:
    #   bump (Sobel 3×3)        p = s·(−[1 2 1]/4 ⊗ D_x h,  [1 2 1]/4 ⊗ D_y h), the smoothing across;
    #   displaced (B-spline)    q = s·(−[1 4 1]/6 ⊗ D_x h,  [1 4 1]/6 ⊗ D_y h / A_t),
    # since a uniform cubic B-spline at a knot has the value [1 4 1]/6 and the derivative D of its
    # samples, and on the centre line κ_s = 0, |P_s| = 2πM (one texel is k/s long both ways), and
    # A_t = 1 + k h/N with h the spline's value there. So the two differ by the smoothing across,
    # [1 2 1]/4 − [1 4 1]/6 = [1 −2 1]/12, and by A_t (up to 1 + k/N = 1.12 here: the bump map
    # ignores that displacing outward widens the tube). The angle between (p, 1) and (q, 1) lies
    # between |p − q|/(1 + r²) and |p − q| (the gnomonic map's Jacobian), r = max(|p|, |q|).
    h = height.astype(np.float64)

    def across(values, weights, axis):
        return sum(w * np.roll(values, -offset, axis) for w, offset in zip(weights, (-1, 0, 1)))

    d_column = (np.roll(h, -1, 1) - np.roll(h, 1, 1)) / 2
    d_row = (np.roll(h, -1, 0) - np.roll(h, 1, 0)) / 2
    sobel, spline = (1 / 4, 2 / 4, 1 / 4), (1 / 6, 4 / 6, 1 / 6)
    value = across(across(h, spline, 0), spline, 1)[row, column]
    a_t = 1 + scale * value / minor
    p = strength * np.stack([-across(d_column, sobel, 0), across(d_row, sobel, 1)], -1)[row, column]
    q = strength * np.stack(
        [-across(d_column, spline, 0)[row, column], across(d_row, spline, 1)[row, column] / a_t], -1
    )
    difference = np.linalg.norm(p - q, axis=-1)
    r = np.maximum(np.linalg.norm(p, axis=-1), np.linalg.norm(q, axis=-1))
    noise = 3e-6  # radians: float32 normals, frames and slopes
    assert (error <= difference + noise).all(), (error - difference).max()
    assert (error >= difference / (1 + r**2) - noise).all(), (difference / (1 + r**2) - error).max()
    assert difference.max() < 0.15 * flat.max()  # so the match is close, and the test meaningful
