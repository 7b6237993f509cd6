"""The analytic torus against finite differences and geometry; kernel against reference;
tessellation to a tolerance against the exact distance to the surface."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from comparison import assert_angles_below, assert_close, assert_equal

from normaltools.errors import UsageError
from normaltools.reference import torus as reference
from normaltools.torus import (
    TorusMesh,
    measure_torus_error,
    tessellate_torus,
    torus_grid_indices,
    torus_segments_for_tolerance,
    torus_surface,
)
from normaltools.torus_distance import distance_to_torus

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)

TWO_PI = 2 * math.pi
RADII = [(1.0, 0.25), (3.0, 2.9), (0.7, 0.1)]


def central_difference(function, x, step):
    return (function(x + step) - function(x - step)) / (2 * step)


def random_parameters(rng, count=500):
    return rng.uniform(-0.5, 1.5, count), rng.uniform(-0.5, 1.5, count)


# --- the analytic surface -------------------------------------------------------------------------


@pytest.mark.parametrize("major,minor", RADII, ids=lambda v: f"{v:g}")
def test_partials_match_central_differences(rng, major, minor):
    s, t = random_parameters(rng)
    surface = reference.torus_surface(s, t, major=major, minor=minor)
    step = 1e-5
    position_s = central_difference(lambda x: reference.torus_surface(x, t, major=major, minor=minor)[0], s, step)
    position_t = central_difference(lambda x: reference.torus_surface(s, x, major=major, minor=minor)[0], t, step)
    scale = TWO_PI * (major + minor)
    assert surface[1].dtype == np.float64
    assert_close(surface[1], position_s, atol=1e-8 * scale, what="P_s")
    assert_close(surface[2], position_t, atol=1e-8 * scale, what="P_t")


def test_finite_differences_catch_the_notes_typos(rng):
    """The lecture notes print ∂y/∂t = −2Nπ cos 2πt sin 2πs and N = (cos s cos t, sin s cos t, sin t)."""
    major, minor = 1.0, 0.25
    s, t = random_parameters(rng)
    position_t = central_difference(lambda x: reference.torus_surface(s, x, major=major, minor=minor)[0], t, 1e-5)
    notes_dy_dt = -2 * minor * math.pi * np.cos(TWO_PI * t) * np.sin(TWO_PI * s)
    ours_dy_dt = reference.torus_surface(s, t, major=major, minor=minor)[2][:, 1]
    limit = 1e-8 * TWO_PI * (major + minor)
    assert np.abs(ours_dy_dt - position_t[:, 1]).max() < limit
    assert np.abs(notes_dy_dt - position_t[:, 1]).max() > 1e5 * limit

    # The normal must be the unit cross product of the (finite-difference) partials.
    position_s = central_difference(lambda x: reference.torus_surface(x, t, major=major, minor=minor)[0], s, 1e-5)
    normal_fd = np.cross(position_s, position_t)
    notes_normal = np.stack([np.cos(s) * np.cos(t), np.sin(s) * np.cos(t), np.sin(t)], axis=-1)
    ours_normal = reference.torus_surface(s, t, major=major, minor=minor)[3]
    assert_angles_below(ours_normal, normal_fd, 1e-5, what="normals")
    assert (
        np.degrees(
            np.arctan2(
                np.linalg.norm(np.cross(notes_normal, normal_fd), axis=-1), np.sum(notes_normal * normal_fd, axis=-1)
            )
        ).max()
        > 10
    )


@pytest.mark.parametrize("major,minor", RADII, ids=lambda v: f"{v:g}")
def test_frame_is_orthonormal_right_handed_and_follows_the_partials(rng, major, minor):
    s, t = random_parameters(rng)
    position, partial_s, partial_t, normal, tangent, bitangent = reference.torus_surface(s, t, major=major, minor=minor)
    for vector in (normal, tangent, bitangent):
        assert_close(np.linalg.norm(vector, axis=-1), np.ones(len(s)), atol=1e-14, what="lengths")
    assert_close(np.linalg.det(np.stack([tangent, bitangent, normal], axis=-1)), np.ones(len(s)), atol=1e-14)
    assert_close(np.cross(normal, tangent), bitangent, atol=1e-14, what="N × T")
    assert_close(partial_s / np.linalg.norm(partial_s, axis=-1, keepdims=True), tangent, atol=1e-14)
    assert_close(partial_t / np.linalg.norm(partial_t, axis=-1, keepdims=True), bitangent, atol=1e-14)
    area = np.linalg.norm(np.cross(partial_s, partial_t), axis=-1)
    ring = major + minor * np.cos(TWO_PI * t)
    assert_close(area, 4 * math.pi**2 * minor * ring, rtol=1e-13, what="|P_s × P_t|")
    # Points are on the surface: exact distance zero.
    assert distance_to_torus(position, major=major, minor=minor).max() < 1e-14 * (major + minor)


def test_curvatures_match_the_derivative_of_the_normal(rng):
    major, minor = 1.0, 0.25
    s, t = random_parameters(rng)
    _, partial_s, partial_t, *_ = reference.torus_surface(s, t, major=major, minor=minor)
    normal_s = central_difference(lambda x: reference.torus_surface(x, t, major=major, minor=minor)[3], s, 1e-5)
    normal_t = central_difference(lambda x: reference.torus_surface(s, x, major=major, minor=minor)[3], t, 1e-5)
    kappa_s, kappa_t = reference.torus_curvatures(t, major=major, minor=minor)
    assert kappa_s.dtype == np.float64
    assert_close(normal_s, kappa_s[:, None] * partial_s, atol=1e-8, what="N_s = κ_s P_s")
    assert_close(normal_t, kappa_t[:, None] * partial_t, atol=1e-8, what="N_t = κ_t P_t")


def test_distance_to_torus_along_the_normal(rng):
    major, minor = 1.0, 0.25
    s, t = random_parameters(rng)
    offset = rng.uniform(-0.2, 0.2, len(s))
    position, *_, normal, _, _ = reference.torus_surface(s, t, major=major, minor=minor)
    moved = position + offset[:, None] * normal
    assert_close(distance_to_torus(moved, major=major, minor=minor), np.abs(offset), atol=1e-14)


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
@pytest.mark.parametrize("major,minor", RADII, ids=lambda v: f"{v:g}")
def test_kernel_matches_reference(queue, rng, dtype, major, minor):
    s = np.concatenate([rng.uniform(-1, 2, 7 * 13 - 9), np.arange(9) / 8]).astype(dtype).reshape(7, 13)
    t = np.concatenate([np.arange(9) / 8, rng.uniform(-1, 2, 7 * 13 - 9)]).astype(dtype).reshape(7, 13)
    kernel = torus_surface(s, t, major=major, minor=minor, queue=queue)
    expected = reference.torus_surface(s, t, major=major, minor=minor)
    tolerance = 4e-6 if dtype == np.float32 else 1e-13
    for name, actual, wanted in zip(kernel._fields, kernel, expected):
        assert actual.dtype == dtype and actual.shape == (7, 13, 3), name
        scale = np.abs(wanted).max()
        assert_close(actual, wanted, atol=tolerance * scale, what=name)


@pytest.mark.parametrize("points", [1, 2, 3, 4, 5, 8, 9])
def test_kernel_matches_reference_at_every_group_tail(queue, rng, points):
    # The kernel evaluates four points per work-item; the last, partial group is written point by
    # point and nothing past the end may be touched.
    s, t = rng.uniform(-1, 2, (2, points)).astype(np.float32)
    kernel = torus_surface(s, t, major=1.0, minor=0.25, queue=queue)
    expected = reference.torus_surface(s, t, major=1.0, minor=0.25)
    for name, actual, wanted in zip(kernel._fields, kernel, expected):
        assert actual.dtype == np.float32 and actual.shape == (points, 3), name
        assert_close(actual, wanted, atol=4e-6 * np.abs(wanted).max(), what=name)


#: Turns beyond the kernel's fast rounding (|s| < 2^20 in float32, 2^49 in float64), down to
#: multiples of 1/8 (float32 at 2^20) and up to where every value is whole turns.
LARGE_TURNS = {
    np.float32: [2.0**20 + 0.125, -(2.0**21 + 0.25), 2.0**22 + 0.5, -(2.0**22 + 0.5), 3e7, 1e30, -3e38],
    np.float64: [2.0**49 + 0.375, -(2.0**50 + 0.25), 2.0**51 + 0.5, 2.0**52 + 1, 1e300, -1.7e308],
}


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
def test_kernel_handles_large_turns_and_keeps_the_bits_of_their_neighbours(queue, dtype):
    large = np.array(LARGE_TURNS[dtype], dtype)
    ordinary = np.array([0.3, 0.1, 0.7, -0.45, 0.25, 1.0, 0.6], dtype)[: len(large)]
    # Interleaved, so that every group of four points holds both kinds.
    s = np.empty(2 * len(large), dtype)
    s[0::2], s[1::2] = large, ordinary
    surface = torus_surface(s, np.zeros_like(s), major=2.0, minor=0.5, queue=queue)
    # Closed form: s mod 1 is exact in float64, and at t = 0 N = (cos 2πs, sin 2πs, 0).
    angle = TWO_PI * np.modf(s.astype(np.float64))[0]
    expected = np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)], axis=-1).astype(dtype)
    assert_close(surface.normal, expected, atol=4e-7 if dtype == np.float32 else 1e-15, what="N at large s")
    alone = torus_surface(ordinary, np.zeros_like(ordinary), major=2.0, minor=0.5, queue=queue)
    for field, mixed, single in zip(surface._fields, surface, alone):
        assert_equal(mixed[1::2], single, what=f"{field} of ordinary s next to large ones")


def test_copying_path_gives_the_bits_of_the_in_place_path(queue, rng, monkeypatch):
    # A GPU gets device buffers and one copy each way instead of the host arrays in place: the
    # same kernels, so the same bits (forced here on the CPU device).
    import normaltools.torus as torus_module

    s, t = rng.uniform(-1, 2, (2, 4 * 1000 + 3)).astype(np.float32)
    in_place = torus_surface(s, t, major=1.0, minor=0.25, queue=queue)
    mesh = tessellate_torus(1.0, 0.25, segments=(13, 6), queue=queue)
    monkeypatch.setattr(torus_module, "zero_copy_device", lambda queue: False)
    copied = torus_surface(s, t, major=1.0, minor=0.25, queue=queue)
    for field, a, b in zip(in_place._fields, in_place, copied):
        assert_equal(b, a, what=f"{field}, copying path")
    copied_mesh = tessellate_torus(1.0, 0.25, segments=(13, 6), queue=queue)
    for field in ("positions", "normals", "tangents", "indices"):
        assert_equal(getattr(copied_mesh, field), getattr(mesh, field), what=f"{field}, copying path")


def test_large_outputs_are_separate_aligned_and_right(queue, rng):
    # The CPU path hands the kernel six page-aligned host arrays to write in place: each must be
    # its own writable, page-aligned array holding the right values, up to its last bytes.
    points = 200_003  # 2.4 MB per output, not a whole number of pages
    s, t = rng.uniform(0, 1, (2, points)).astype(np.float32)
    surface = torus_surface(s, t, major=1.0, minor=0.25, queue=queue)
    expected = reference.torus_surface(s, t, major=1.0, minor=0.25)
    for name, actual, wanted in zip(surface._fields, surface, expected):
        assert actual.dtype == np.float32 and actual.shape == (points, 3), name
        assert actual.flags.c_contiguous and actual.flags.writeable, name
        assert actual.ctypes.data % 4096 == 0, name
        assert_close(actual, wanted, atol=4e-6 * np.abs(wanted).max(), what=name)
    for index, array in enumerate(surface):
        for other in surface[index + 1 :]:
            assert not np.shares_memory(array, other)
    surface.normal[-1] = 7.0  # the last bytes belong to the array
    assert (surface.tangent[-1] != 7.0).all()


def test_quarter_turns_and_seam_are_exact(backend):
    t = np.array([0.0, 0.25, 0.5, 0.75, 1.0], np.float32)
    s = np.full_like(t, 0.3)
    surface = torus_surface(s, t, major=2.0, minor=0.5, **backend.options)
    assert surface.normal.dtype == np.float32
    assert surface.normal[1].tolist() == [0.0, 0.0, 1.0]  # (-0.0 compares equal to 0.0)
    assert surface.normal[3].tolist() == [0.0, 0.0, -1.0]
    for field in surface:
        assert_equal(field[4], field[0], what="t = 1 against t = 0")
    seam = torus_surface(np.array([0.0, 1.0]), np.array([0.4, 0.4]), major=2.0, minor=0.5, **backend.options)
    for field in seam:
        assert field.dtype == np.float64
        assert_equal(field[1], field[0], what="s = 1 against s = 0")


@pytest.mark.stability
@pytest.mark.parametrize(
    "major,minor,match",
    [
        (1.0, 1.0, "horn"),
        (0.5, 1.0, "spindle"),
        (1.0, 0.0, "N > 0"),
        (1.0, -0.1, "N > 0"),
        (float("nan"), 0.1, "finite"),
        ("one", 0.1, "numbers"),
    ],
)
def test_horn_spindle_and_bad_radii_are_rejected(major, minor, match):
    with pytest.raises(UsageError, match=match):
        torus_surface([0.1], [0.2], major=major, minor=minor, backend="numpy")
    with pytest.raises(UsageError, match=match):
        tessellate_torus(major, minor, segments=(8, 4), backend="numpy")


@pytest.mark.stability
@pytest.mark.parametrize(
    "s,t",
    [
        ([0.1, np.nan], [0.2, 0.3]),
        ([np.nan, 0.1], [0.2, 0.3]),
        ([0.1, 0.2], [np.nan, 0.3]),
        ([0.1, 0.2], [0.3, np.nan]),
        ([np.inf, 0.1], [0.2, 0.3]),
        ([0.1, 0.2], [0.3, -np.inf]),
    ],
    ids=["nan-s-last", "nan-s-first", "nan-t-first", "nan-t-last", "inf-s", "minus-inf-t"],
)
def test_non_finite_parameters_are_rejected(backend, s, t):
    from normaltools.errors import InvalidDataError

    for dtype in (np.float32, np.float64):
        with pytest.raises(InvalidDataError, match="finite"):
            torus_surface(np.array(s, dtype), np.array(t, dtype), major=1, minor=0.2, **backend.options)


# --- tessellation ---------------------------------------------------------------------------------


@pytest.mark.parametrize("uv_scale", [(1, 1), (3, 2), (-2, 1), (1, -1), (-1, -0.5)], ids=str)
def test_tessellation_structure_and_frames(uv_scale):
    n_s, n_t = 9, 5
    mesh = tessellate_torus(1.5, 0.4, segments=(n_s, n_t), uv_scale=uv_scale, backend="numpy")
    assert isinstance(mesh, TorusMesh)
    vertices = (n_s + 1) * (n_t + 1)
    assert mesh.positions.shape == (vertices, 3) and mesh.positions.dtype == np.float32
    assert mesh.normals.dtype == mesh.tangents.dtype == mesh.uv.dtype == np.float32
    assert mesh.tangents.shape == (vertices, 4) and mesh.uv.shape == (vertices, 2)
    assert mesh.indices.shape == (2 * n_s * n_t, 3) and mesh.indices.dtype == np.int32
    assert np.unique(mesh.indices).size == vertices  # every vertex is used
    a, b = uv_scale
    grid_uv = mesh.uv.reshape(n_t + 1, n_s + 1, 2)
    assert grid_uv[0, -1, 0] == np.float32(a) and grid_uv[-1, 0, 1] == np.float32(b)
    assert grid_uv[0, 0].tolist() == [0, 0]

    # Seam duplicates: bit-identical geometry, different uv.
    weld = mesh.weld
    for field in (mesh.positions, mesh.normals, mesh.tangents):
        assert_equal(field, field[weld], what="seam duplicates")
    assert mesh.seam.sum() == 2 * (n_s + 1) + 2 * (n_t + 1) - 4

    # Outward faces: the geometric normal of every triangle agrees with its vertex normals.
    corners = mesh.positions[mesh.indices].astype(np.float64)
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    assert (np.einsum("fx,fcx->fc", face, mesh.normals[mesh.indices]) > 0).all()

    # T along +u, B = w·cross(N, T) along +v, by differences of the mesh itself.
    positions = mesh.positions.reshape(n_t + 1, n_s + 1, 3).astype(np.float64)
    d_du = (positions[:, 1:] - positions[:, :-1]) / (grid_uv[:, 1:, :1] - grid_uv[:, :-1, :1])
    d_dv = (positions[1:] - positions[:-1]) / (grid_uv[1:, :, 1:] - grid_uv[:-1, :, 1:])
    tangent = mesh.tangents[:, :3].reshape(n_t + 1, n_s + 1, 3)
    w = mesh.tangents[:, 3]
    assert (w == math.copysign(1, a * b)).all()
    bitangent = (w[:, None] * np.cross(mesh.normals, mesh.tangents[:, :3])).reshape(n_t + 1, n_s + 1, 3)
    assert (np.sum(tangent[:, :-1] * d_du, axis=-1) > 0).all()
    assert (np.sum(bitangent[:-1] * d_dv, axis=-1) > 0).all()
    assert_close(np.linalg.norm(mesh.tangents[:, :3], axis=-1), np.ones(vertices), atol=1e-6)


def test_tessellation_opencl_matches_numpy(queue):
    numpy_mesh = tessellate_torus(1.0, 0.3, segments=(11, 7), uv_scale=(2, 1), backend="numpy")
    opencl_mesh = tessellate_torus(1.0, 0.3, segments=(11, 7), uv_scale=(2, 1), queue=queue)
    for name in ("positions", "normals", "tangents", "uv"):
        actual, expected = getattr(opencl_mesh, name), getattr(numpy_mesh, name)
        assert actual.dtype == np.float32
        assert_close(actual, expected, atol=3e-6, what=name)
    assert_equal(opencl_mesh.indices, numpy_mesh.indices)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("segments,uv_scale", [((11, 7), (2, 1)), ((3, 5), (-1, 3)), ((16, 3), (0.5, -2))])
def test_tessellation_opencl_grid_kernel_matches_torus_surface_bit_for_bit(queue, dtype, segments, uv_scale):
    # The OpenCL tessellation evaluates the whole grid in one kernel: it must give the bits of
    # torus_surface (OpenCL) at the mesh's own parameters (the seam's 1 repeats 0 exactly).
    mesh = tessellate_torus(1.0, 0.3, segments=segments, uv_scale=uv_scale, dtype=dtype, queue=queue)
    surface = torus_surface(mesh.parameters[:, 0], mesh.parameters[:, 1], major=1.0, minor=0.3, queue=queue)
    a, b = uv_scale
    for array in (mesh.positions, mesh.normals, mesh.tangents, mesh.uv):
        assert array.dtype == dtype
    np.testing.assert_array_equal(mesh.positions, surface.position)
    np.testing.assert_array_equal(mesh.normals, surface.normal)
    np.testing.assert_array_equal(mesh.tangents[:, :3], math.copysign(1.0, a) * surface.tangent)
    assert (np.signbit(mesh.tangents[:, :3]) == np.signbit(math.copysign(1.0, a) * surface.tangent)).all()
    np.testing.assert_array_equal(mesh.tangents[:, 3], math.copysign(1.0, a * b))
    np.testing.assert_array_equal(mesh.indices, torus_grid_indices(segments))
    host = tessellate_torus(1.0, 0.3, segments=segments, uv_scale=uv_scale, dtype=dtype, backend="numpy")
    np.testing.assert_array_equal(mesh.uv, host.uv)
    np.testing.assert_array_equal(mesh.parameters, host.parameters)


@pytest.mark.parametrize("major,minor", [(1.0, 0.25), (5.0, 1.0), (1.0, 0.9)], ids=lambda v: f"{v:g}")
@pytest.mark.parametrize("tolerance", [0.05, 3e-3, 4e-4])
def test_tolerance_gives_the_fewest_segments_within_budget(major, minor, tolerance):
    """Measured: max distance ≤ ε and each direction's sag ≤ ε/2; one segment fewer breaks it."""
    n_s, n_t = torus_segments_for_tolerance(major, minor, tolerance)
    mesh = tessellate_torus(major, minor, tolerance=tolerance, dtype=np.float64, backend="numpy")
    assert mesh.segments == (n_s, n_t) and mesh.positions.dtype == np.float64
    error = measure_torus_error(mesh)
    assert error.max_distance <= tolerance
    assert error.ring_edges <= tolerance / 2 and error.tube_edges <= tolerance / 2
    # The sag of a chord spanning 1/n of a circle of radius r is r(1 − cos(π/n)).
    assert error.ring_edges == pytest.approx((major + minor) * (1 - math.cos(math.pi / n_s)), rel=1e-9)
    assert error.tube_edges == pytest.approx(minor * (1 - math.cos(math.pi / n_t)), rel=1e-9)
    if n_s > 3:
        fewer = tessellate_torus(major, minor, segments=(n_s - 1, n_t), dtype=np.float64, backend="numpy")
        assert measure_torus_error(fewer).ring_edges > tolerance / 2
    if n_t > 3:
        fewer = tessellate_torus(major, minor, segments=(n_s, n_t - 1), dtype=np.float64, backend="numpy")
        assert measure_torus_error(fewer).tube_edges > tolerance / 2


@pytest.mark.stability
def test_huge_tolerance_gives_the_minimum_grid():
    assert torus_segments_for_tolerance(1.0, 0.25, 10.0) == (3, 3)


def test_measured_error_on_one_column_equals_the_whole_mesh():
    mesh = tessellate_torus(1.0, 0.3, segments=(7, 5), dtype=np.float64, backend="numpy")
    error = measure_torus_error(mesh, samples_per_edge=12)
    from normaltools.torus import _barycentric_grid

    samples = np.einsum("wc,kcx->kwx", _barycentric_grid(12), mesh.positions[mesh.indices])
    full = distance_to_torus(samples, major=1.0, minor=0.3).max()
    assert error.max_distance == pytest.approx(full, rel=1e-9)


@pytest.mark.parametrize(
    "keywords,match",
    [
        ({}, "exactly one"),
        ({"tolerance": 0.1, "segments": (8, 4)}, "exactly one"),
        ({"segments": (2, 8)}, "at least 3"),
        ({"segments": (8.5, 8)}, "whole numbers"),
        ({"segments": (100_000, 100_000)}, "vertices"),
        ({"tolerance": -1}, "positive"),
        ({"tolerance": 1e-12}, "vertices"),
        ({"segments": (8, 4), "uv_scale": (0, 1)}, "non-zero"),
        ({"segments": (8, 4), "dtype": np.int32}, "float32 or float64"),
    ],
    ids=lambda v: str(v)[:30],
)
def test_tessellation_usage_errors(keywords, match):
    with pytest.raises(UsageError, match=match):
        tessellate_torus(1.0, 0.25, backend="numpy", **keywords)


# --- command line ---------------------------------------------------------------------------------


def test_cli_writes_the_torus_it_reports(tmp_path, capsys):
    from normaltools.cli.main import main
    from normaltools.io.mesh import read_mesh

    out = tmp_path / "torus.glb"
    assert main(["torus", str(out), "--tolerance", "0.01", "--backend", "numpy"]) == 0
    printed = capsys.readouterr().out
    n_s, n_t = torus_segments_for_tolerance(1.0, 0.25, 0.01)
    assert f"segments {n_s} × {n_t}" in printed and f"{(n_s + 1) * (n_t + 1):,} vertices" in printed
    reported = float(printed.split("max distance to the torus ")[1].split()[0])
    mesh = read_mesh(out).mesh
    assert mesh.vertex_count == (n_s + 1) * (n_t + 1) and mesh.tangents.shape[1] == 4
    assert 0.9 * 0.01 < reported <= 0.01
    assert distance_to_torus(mesh.positions, major=1.0, minor=0.25).max() < 1e-6


def test_cli_displaces_and_writes_the_bump_twin(tmp_path, capsys):
    from normaltools.cli.main import main
    from normaltools.io import write_image
    from normaltools.io.mesh import read_mesh

    r, c = np.mgrid[0:32, 0:64]
    height = (127.5 + 127.5 * np.sin(2 * np.pi * c / 64) * np.sin(2 * np.pi * r / 32)).astype(np.uint8)
    write_image(tmp_path / "height.png", height)
    out, bump = tmp_path / "displaced.gltf", tmp_path / "bump.glb"
    status = main(
        [
            "torus",
            str(out),
            "--segments",
            "48",
            "24",
            "--uv-scale",
            "2",
            "1",
            "--height",
            str(tmp_path / "height.png"),
            "--displace",
            "0.02",
            "--bump-out",
            str(bump),
            "--tangents",
            "lengyel",
        ]
    )
    assert status == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert "0 folded vertices" in printed and "Lengyel tangents" in printed
    displaced, twin = read_mesh(out), read_mesh(bump)
    assert twin.normal_texture is not None and twin.normal_texture_mime == "image/png"
    assert_equal(displaced.mesh.uv, twin.mesh.uv)
    moved = np.linalg.norm(displaced.mesh.positions - twin.mesh.positions, axis=-1)
    assert 0.005 < moved.max() <= 0.02 + 1e-6


@pytest.mark.parametrize(
    "arguments,message",
    [
        (["--height", "h.png"], "go together"),
        (["--major", "1", "--minor", "1"], "horn"),
        (["--tolerance", "0.1", "--segments", "8", "4"], "not allowed with"),
        (["--bump-out", "b.glb"], "needs --height"),
    ],
    ids=["height-alone", "horn", "both-sizes", "bump-alone"],
)
def test_cli_usage_errors_exit_2(tmp_path, capsys, arguments, message):
    from normaltools.cli.main import main

    assert main(["torus", str(tmp_path / "t.glb"), *arguments]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "t.glb").exists()


def test_cli_rejects_unknown_extensions(tmp_path, capsys):
    from normaltools.cli.main import main

    assert main(["torus", str(tmp_path / "t.stl")]) == 2
    assert "must end in one of" in capsys.readouterr().err


@pytest.fixture
def height_png(tmp_path):
    from normaltools.io import write_image

    r, c = np.mgrid[0:16, 0:32]
    path = tmp_path / "height.png"
    write_image(path, (127.5 + 127.5 * np.sin(2 * np.pi * c / 32) * np.sin(2 * np.pi * r / 16)).astype(np.uint8))
    return path


@pytest.mark.parametrize(
    "outputs,status,message",
    [
        (("t.glb", "t.glb"), 2, "same file as OUT"),
        (("t.glb", "./t.glb"), 2, "same file as OUT"),
        (("t.glb", "missing/b.glb"), 1, "does not exist"),
        (("missing/t.glb", "b.glb"), 1, "does not exist"),
    ],
    ids=["bump-is-out", "bump-is-out-spelled-differently", "bump-folder-missing", "out-folder-missing"],
)
def test_cli_checks_both_outputs_before_writing_either(tmp_path, capsys, height_png, outputs, status, message):
    from normaltools.cli.main import main

    out, bump = (str(tmp_path / name) for name in outputs)
    before = height_png.read_bytes()
    assert (
        main(
            [
                "torus",
                out,
                "--segments",
                "8",
                "4",
                "--height",
                str(height_png),
                "--displace",
                "0.01",
                "--bump-out",
                bump,
                "--backend",
                "numpy",
            ]
        )
        == status
    )
    error = capsys.readouterr().err
    assert message in error and error.count("\n") == 1 and "Traceback" not in error
    assert [path.name for path in tmp_path.iterdir()] == ["height.png"]  # nothing written
    assert height_png.read_bytes() == before


def test_cli_refuses_an_unknown_channel_before_any_work(tmp_path, capsys, height_png):
    from normaltools.cli.main import main

    assert (
        main(
            ["torus", str(tmp_path / "t.glb"), "--height", str(height_png), "--displace", "0.01", "--channel", "green"]
        )
        == 2
    )
    assert "invalid choice: 'green'" in capsys.readouterr().err
    assert [path.name for path in tmp_path.iterdir()] == ["height.png"]


def test_installed_script_runs(tmp_path):
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    script = shutil.which("normaltools", path=str(Path(sys.executable).parent))
    assert script is not None, "the console script is not installed beside this Python"
    result = subprocess.run(
        [script, "torus", "t.ply", "--segments", "8", "4", "--backend", "numpy"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert "segments 8 × 4" in result.stdout and (tmp_path / "t.ply").exists()
    refused = subprocess.run(
        [script, "torus", "t.glb", "--height", "h.png", "--displace", "0.1", "--channel", "x"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert refused.returncode == 2 and "invalid choice" in refused.stderr and "Traceback" not in refused.stderr
    assert not (tmp_path / "t.glb").exists()


def test_cli_attaches_a_normal_map_and_averaged_normals(tmp_path, capsys, rng):
    from normaltools.cli.main import main
    from normaltools.io import write_image
    from normaltools.io.mesh import read_mesh

    write_image(tmp_path / "nm.png", rng.integers(0, 256, (8, 8, 3), dtype=np.uint8))
    write_image(tmp_path / "h.png", rng.integers(0, 256, (8, 8), dtype=np.uint8))
    out = tmp_path / "t.glb"
    assert (
        main(
            [
                "torus",
                str(out),
                "--segments",
                "16",
                "8",
                "--normal-map",
                str(tmp_path / "nm.png"),
                "--height",
                str(tmp_path / "h.png"),
                "--displace",
                "0.01",
                "--normals",
                "averaged",
            ]
        )
        == 0
    )
    contents = read_mesh(out)
    assert contents.normal_texture == (tmp_path / "nm.png").read_bytes()
    tangents, normals = contents.mesh.tangents, contents.mesh.normals
    assert np.abs(np.sum(tangents[:, :3] * normals, axis=-1)).max() < 1e-6
    assert main(["torus", str(tmp_path / "t.obj"), "--normal-map", str(tmp_path / "nm.png")]) == 2
    assert "only glTF" in capsys.readouterr().err


# --- numbers the dtype cannot hold ----------------------------------------------------------------


@pytest.mark.stability
@pytest.mark.parametrize(
    "call,match",
    [
        # acos(1 − ε/2r) == acos(1.0) == 0 once ε/r is below float64's resolution
        (lambda: torus_segments_for_tolerance(1.0, 0.25, 1e-17), "too small"),
        (lambda: torus_segments_for_tolerance(1e30, 1.0, 1e-3), "too small"),
        (lambda: tessellate_torus(1.0, 0.25, tolerance=1e-17, backend="numpy"), "too small"),
        (lambda: tessellate_torus(1e30, 1.0, tolerance=1e-3, dtype=np.float64, backend="numpy"), "below what float64"),
        # float32 underflow: every position was 0
        (lambda: tessellate_torus(1e-300, 1e-301, tolerance=1e-302, backend="numpy"), "below what float32"),
        (
            lambda: torus_surface(np.float32([0.1]), np.float32([0.2]), major=1e-300, minor=1e-301, backend="numpy"),
            "below what float32",
        ),
        # float32 overflow of the positions and partials
        (lambda: tessellate_torus(3e38, 1e38, segments=(8, 8), backend="numpy"), "overflow float32"),
        (
            lambda: tessellate_torus(1e308, 1e307, segments=(8, 8), dtype=np.float64, backend="numpy"),
            "overflow float64",
        ),
        # the tube is lost against the ring in float32
        (lambda: tessellate_torus(1e30, 1.0, segments=(8, 8), backend="numpy"), "below what float32"),
        # uv beyond float32
        (lambda: tessellate_torus(1.0, 0.25, segments=(8, 8), uv_scale=(1e39, 1), backend="numpy"), "uv_scale"),
        # a tolerance finer than float32 positions round
        (lambda: tessellate_torus(1.0, 0.1, tolerance=1e-7, backend="numpy"), "finer than float32"),
    ],
    ids=[
        "tol-1e-17",
        "major-1e30",
        "tess-tol-1e-17",
        "tess-major-1e30",
        "underflow",
        "surface-underflow",
        "overflow32",
        "overflow64",
        "tube-lost",
        "uv-1e39",
        "tol-below-rounding",
    ],
)
def test_radii_and_tolerances_the_dtype_cannot_hold_are_refused(call, match):
    with pytest.raises(UsageError, match=match):
        call()


@pytest.mark.stability
@pytest.mark.parametrize(
    "arguments,match",
    [
        (["--tolerance", "1e-17"], "too small"),
        (["--major", "1e30", "--minor", "1"], "below what float32"),
        (["--major", "1e-300", "--minor", "1e-301", "--tolerance", "1e-302"], "below what float32"),
        (["--uv-scale", "1e39", "1"], "uv_scale"),
        (["--major", "3e38", "--minor", "1e38", "--segments", "8", "8"], "overflow float32"),
    ],
    ids=["tol-1e-17", "major-1e30", "underflow", "uv-1e39", "overflow"],
)
def test_cli_numbers_beyond_float32_are_one_clean_line(tmp_path, capfd, arguments, match):
    """Exit 2, one line naming the problem, no RuntimeWarning (or any other text) on stderr."""
    from normaltools.cli.main import main

    out = tmp_path / "t.glb"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RuntimeWarning would become an internal error here
        status = main(["torus", str(out), "--backend", "numpy", *arguments])
    err = capfd.readouterr().err
    assert status == 2, err
    assert err.count("\n") == 1 and match in err and "Warning" not in err
    assert not out.exists()


def test_cli_does_not_call_a_missed_tolerance_met():
    from normaltools.cli.torus import _against

    assert _against(0.9e-3, 1e-3) == " (tolerance 0.001)"
    assert "ABOVE" in _against(1.1e-3, 1e-3)


@pytest.mark.stability
def test_cli_displacement_beyond_float32_is_one_clean_line(tmp_path, capfd):
    from normaltools.cli.main import main
    from normaltools.io import write_image

    height = write_image(tmp_path / "h.png", np.full((4, 4), 255, np.uint8))
    out = tmp_path / "d.glb"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        status = main(["torus", str(out), "--segments", "8", "4", "--height", str(height), "--displace", "1e39"])
    err = capfd.readouterr().err
    assert status == 2 and err.count("\n") == 1 and "smaller scale" in err and "Warning" not in err
    assert not out.exists()
