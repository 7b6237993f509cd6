"""Tangent frames: Lengyel's method, the fixed-up rule, Duff et al.'s basis, vertex normals and
world ↔ tangent conversion, against closed forms and geometric invariants; kernels against
references; every failure mode finite and flagged."""

from __future__ import annotations

import math

import numpy as np
import pytest
from comparison import assert_angles_below, assert_close, assert_equal

from normaltools.errors import InvalidDataError, UsageError
from normaltools.frames import (
    FrameStatus,
    Mesh,
    fixed_up_tangents,
    frame_errors,
    lengyel_tangents,
    orthogonalize_tangents,
    orthonormal_basis,
    tangent_to_world,
    vertex_normals,
    vertex_triangle_adjacency,
    world_to_tangent,
)
from normaltools.reference import frames as reference
from normaltools.torus import tessellate_torus
from normaltools.vectors import angle_degrees

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)

DTYPES = [np.float32, np.float64]


def assert_frames_valid(tangents, normals, dtype):
    assert tangents.dtype == dtype
    assert np.isfinite(tangents).all()
    limit = 2e-6 if dtype == np.float32 else 1e-12
    assert_close(np.linalg.norm(tangents[:, :3], axis=-1), np.ones(len(tangents)), atol=limit, what="|T|")
    assert_close(np.sum(tangents[:, :3] * normals, axis=-1), np.zeros(len(tangents)), atol=limit, what="T·N")
    assert np.isin(tangents[:, 3], [-1, 1]).all()


def jittered_grid(rng, rows=7, columns=9):
    """A planar grid in z = 0 with jittered vertices and alternating diagonals (not symmetric)."""
    y, x = np.mgrid[0:rows, 0:columns].astype(np.float64)
    points = np.stack([x + rng.uniform(-0.3, 0.3, x.shape), y + rng.uniform(-0.3, 0.3, y.shape)], -1)
    points = points.reshape(-1, 2)
    triangles = []
    for r in range(rows - 1):
        for c in range(columns - 1):
            v00 = r * columns + c
            v10, v01, v11 = v00 + 1, v00 + columns, v00 + columns + 1
            if (r + c) % 2:
                triangles += [(v00, v10, v11), (v00, v11, v01)]
            else:
                triangles += [(v00, v10, v01), (v10, v11, v01)]
    positions = np.concatenate([points, np.zeros((len(points), 1))], axis=1)
    return positions, np.array(triangles, np.int32)


# --- Lengyel ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES, ids=["float32", "float64"])
@pytest.mark.parametrize(
    "uv_map",
    [[[1, 0], [0, 1]], [[2, 0.5], [-0.3, 1.2]], [[-1, 0.2], [0.1, 0.7]], [[0.5, 2], [1, 0.1]]],
    ids=["identity", "sheared", "mirrored", "swapped"],
)
def test_lengyel_is_exact_for_affine_uv_on_a_plane(rng, backend, dtype, uv_map):
    """uv = L·(x, y): the exact T is ∂P/∂u = first column of L⁻¹, w = sign(det L), at every vertex."""
    positions, indices = jittered_grid(rng)
    uv_map = np.array(uv_map, np.float64)
    uv = positions[:, :2] @ uv_map.T
    normals = np.tile([0.0, 0.0, 1.0], (len(positions), 1))
    frames = lengyel_tangents(
        positions.astype(dtype), normals.astype(dtype), uv.astype(dtype), indices, **backend.options
    )
    assert_frames_valid(frames.tangents, normals, dtype)
    inverse = np.linalg.inv(uv_map)
    expected = np.tile(np.append(inverse[:, 0], 0.0), (len(positions), 1))
    limit = 1e-4 if dtype == np.float32 else 1e-9
    assert_angles_below(frames.tangents[:, :3], expected, limit, what="tangents")
    assert (frames.tangents[:, 3] == np.sign(np.linalg.det(uv_map))).all()
    assert frames.status.dtype == np.uint8 and (frames.status == 0).all()


@pytest.mark.parametrize("dtype", DTYPES, ids=["float32", "float64"])
def test_lengyel_kernel_matches_reference_on_random_meshes(queue, rng, dtype):
    vertex_count, triangle_count = 301, 577
    positions = rng.normal(size=(vertex_count, 3)).astype(dtype)
    normals = rng.normal(size=(vertex_count, 3)).astype(dtype)
    uv = rng.uniform(-2, 2, (vertex_count, 2)).astype(dtype)
    indices = rng.integers(0, vertex_count - 20, (triangle_count, 3)).astype(np.int32)  # 20 unused
    indices[:5, 1] = indices[:5, 0]  # repeated corners: degenerate uv
    kernel = lengyel_tangents(positions, normals, uv, indices, queue=queue)
    expected = lengyel_tangents(positions, normals, uv, indices, backend="numpy")
    unit_normals = normals / np.linalg.norm(normals, axis=-1, keepdims=True)
    assert_frames_valid(kernel.tangents, unit_normals, dtype)
    assert_equal(kernel.status, expected.status, what="status")
    assert kernel.count(FrameStatus.NO_CONTRIBUTION) >= 20 and kernel.mirrored_count > 0
    limit = 1e-3 if dtype == np.float32 else 1e-9
    assert_angles_below(kernel.tangents[:, :3], expected.tangents[:, :3], limit)
    assert_equal(kernel.tangents[:, 3], expected.tangents[:, 3], what="w")


def test_lengyel_on_the_torus_converges_inside_and_is_first_order_on_seams(backend):
    """Interior vertices see a centrally symmetric ring: error O(h²). Seam vertices one side: O(h)."""
    interior, seam = [], []
    for n in (16, 32, 64):
        mesh = tessellate_torus(1.0, 0.25, segments=(2 * n, n), uv_scale=(2, 1), **backend.options)
        frames = lengyel_tangents(mesh.positions, mesh.normals, mesh.uv, mesh.indices, **backend.options)
        assert_frames_valid(frames.tangents, mesh.normals, np.float32)
        assert frames.fallback_count == 0 and frames.mirrored_count == 0
        errors = frame_errors(frames.tangents, mesh.tangents, mesh.normals)
        interior.append(errors.tangent[~mesh.seam].max())
        seam.append(errors.tangent[mesh.seam].max())
        # The seam tangent is the chord to the next column: it points half an angular step ahead.
        assert seam[-1] == pytest.approx(360 / (2 * n) / 2, rel=1e-3)
        assert (errors.bitangent < 90).all()  # handedness right everywhere
    for coarse, fine in zip(interior, interior[1:]):
        assert 3.5 < coarse / fine < 4.5
    for coarse, fine in zip(seam, seam[1:]):
        assert 1.9 < coarse / fine < 2.1


@pytest.mark.stability
def test_welding_the_seams_gives_seam_vertices_the_interior_accuracy(backend):
    mesh = tessellate_torus(1.0, 0.25, segments=(33, 16), uv_scale=(3, -1), **backend.options)
    frames = lengyel_tangents(mesh.positions, mesh.normals, mesh.uv, mesh.indices, weld=mesh.weld, **backend.options)
    assert_frames_valid(frames.tangents, mesh.normals, np.float32)
    assert_equal(frames.tangents, frames.tangents[mesh.weld], what="seam duplicates")
    assert frames.fallback_count == 0 and frames.mirrored_count == 0
    errors = frame_errors(frames.tangents, mesh.tangents, mesh.normals)
    assert errors.tangent[mesh.seam].max() <= 1.01 * errors.tangent[~mesh.seam].max() + 1e-4
    assert (errors.bitangent < 90).all() and (frames.tangents[:, 3] == -1).all()
    expected = lengyel_tangents(mesh.positions, mesh.normals, mesh.uv, mesh.indices, weld=mesh.weld, backend="numpy")
    assert_angles_below(frames.tangents[:, :3], expected.tangents[:, :3], 1e-3)
    assert_equal(frames.status, expected.status)


@pytest.mark.parametrize("dtype", DTYPES, ids=["float32", "float64"])
def test_welded_duplicates_with_different_normals_are_orthogonalized_against_their_own(rng, backend, dtype):
    """A planar grid cut along one column, the right side's copies of the cut welded to the left
    side's vertices; uv = L·(x, y), shifted by one on the right (a wrapping seam). Every triangle
    then has the exact T0 = ∂P/∂u and B0 = ∂P/∂v (columns of L⁻¹), so a welded group's sum is a
    positive multiple of T0 whatever its triangles, and a vertex of normal n must get
    T' = normalize(T0 − (n·T0) n), w = sign(cross(n, T')·B0) — with its own n, not its
    representative's. The copies get tilted normals (up to ≈ 35°), one exactly along T0
    (TANGENT_PARALLEL there only), and one extra copy is in no triangle (it pools its group's).
    Both backends must give this closed form, so they agree with each other too."""
    rows, columns, cut = 5, 7, 3
    positions, indices = jittered_grid(rng, rows, columns)
    uv_map = np.array([[2, 0.5], [-0.3, 1.2]])
    column_of = np.arange(len(positions)) % columns
    on_cut = np.flatnonzero(column_of == cut)
    copies = len(positions) + np.arange(len(on_cut))
    copy_of = dict(zip(on_cut.tolist(), copies.tolist()))
    right = column_of[indices].min(axis=1) >= cut  # triangles right of the cut use the copies
    indices = indices.copy()
    indices[right] = np.vectorize(lambda v: copy_of.get(v, v))(indices[right])
    isolated = len(positions) + len(on_cut)
    positions = np.concatenate([positions, positions[on_cut], positions[on_cut[:1]]])
    uv = positions[:, :2] @ uv_map.T
    uv[np.concatenate([column_of > cut, np.ones(len(on_cut) + 1, bool)])] += (1.0, 0.0)
    weld = np.concatenate([np.arange(len(column_of)), on_cut, on_cut[:1]])

    inverse = np.linalg.inv(uv_map)
    t0, b0 = np.append(inverse[:, 0], 0.0), np.append(inverse[:, 1], 0.0)
    normals = np.tile([0.0, 0.0, 1.0], (len(positions), 1))
    duplicates = weld != np.arange(len(weld))
    normals[duplicates, :2] = rng.uniform(-0.5, 0.5, (duplicates.sum(), 2))
    parallel = copies[1]
    normals[parallel] = t0
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)

    along = t0 - np.sum(normals * t0, axis=-1, keepdims=True) * normals
    expected = along / np.maximum(np.linalg.norm(along, axis=-1, keepdims=True), 1e-300)
    expected_w = np.sign(np.sum(np.cross(normals, expected) * b0, axis=-1))
    expected[parallel], expected_w[parallel] = reference.orthonormal_basis(normals[parallel])[0], 1
    expected_status = np.zeros(len(positions), np.uint8)
    expected_status[parallel] = FrameStatus.TANGENT_PARALLEL

    limit = 1e-4 if dtype == np.float32 else 1e-9
    arrays = [a.astype(dtype) for a in (positions, normals, uv)]
    frames = lengyel_tangents(*arrays, indices, weld=weld, **backend.options)
    assert_frames_valid(frames.tangents, normals, dtype)  # T ⟂ N at every vertex, copies too
    assert_equal(frames.status, expected_status, what="status")
    assert_angles_below(frames.tangents[:, :3], expected, limit, what="tangents")
    assert_equal(frames.tangents[:, 3], expected_w.astype(dtype), what="w")
    assert isolated not in indices


@pytest.mark.stability
def test_degenerate_uv_contributes_nothing_and_isolated_vertices_fall_back(backend):
    # Triangle 1 has uv (1,0), (1,0), (0,1): determinant 0. Vertex 3 is only there; 4 nowhere.
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [5, 5, 5]], np.float32)
    normals = np.tile(np.float32([0, 0, 1]), (5, 1))
    uv_degenerate = positions[:, :2].copy()
    uv_degenerate[3] = uv_degenerate[1]
    indices = np.array([[0, 1, 2], [1, 3, 2]], np.int32)
    frames = lengyel_tangents(positions, normals, uv_degenerate, indices, **backend.options)
    assert_frames_valid(frames.tangents, normals, np.float32)
    assert frames.status[0] == frames.status[1] == frames.status[2] == 0
    assert_angles_below(frames.tangents[:3, :3], np.tile([1.0, 0, 0], (3, 1)), 1e-5)
    assert frames.status[3] == FrameStatus.NO_CONTRIBUTION  # only in the degenerate triangle
    assert frames.status[4] == FrameStatus.NO_CONTRIBUTION  # in no triangle at all
    b1, _ = reference.orthonormal_basis(normals[3:])
    assert_equal(frames.tangents[3:, :3], b1, what="fallback = Duff b1")
    assert (frames.tangents[3:, 3] == 1).all() and frames.fallback_count == 2


@pytest.mark.stability
def test_tangent_parallel_to_the_normal_falls_back(backend):
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float64)
    uv = positions[:, :2]  # T = +x exactly
    normals = np.array([[1, 0, 0], [1, 0, 0], [0, 0, 1]], np.float64)  # two normals along T
    frames = lengyel_tangents(positions, normals, uv, [[0, 1, 2]], **backend.options)
    assert_frames_valid(frames.tangents, normals, np.float64)
    assert frames.status.tolist() == [FrameStatus.TANGENT_PARALLEL] * 2 + [0]
    assert frames.fallback_count == 2


@pytest.mark.stability
def test_mirrored_uv_at_shared_vertices_is_reported(backend):
    """Two triangles mirrored in u across the edge A–B: T = +x on one side, −x on the other."""
    positions = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0], [-1, 0, 0]], np.float32)  # A B C D
    uv = np.array([[0, 0], [0, 1], [1, 0], [1, 0]], np.float32)  # D gets C's uv
    normals = np.tile(np.float32([0, 0, 1]), (4, 1))
    indices = np.array([[0, 2, 1], [0, 1, 3]], np.int32)
    frames = lengyel_tangents(positions, normals, uv, indices, **backend.options)
    assert_frames_valid(frames.tangents, normals, np.float32)
    both = FrameStatus.MIRRORED_UV | FrameStatus.TANGENT_PARALLEL  # the two sides cancel at A, B
    assert frames.status.tolist() == [both, both, 0, 0]
    assert frames.mirrored_count == 2 and frames.fallback_count == 2
    assert_angles_below(frames.tangents[2:, :3], np.float32([[1, 0, 0], [-1, 0, 0]]), 1e-5)
    assert frames.tangents[2:, 3].tolist() == [1, -1]  # D's frame is mirrored: w = −1


def test_mesh_object_adds_tangents():
    mesh = tessellate_torus(1.0, 0.3, segments=(12, 6), backend="numpy")
    plain = Mesh(positions=mesh.positions, indices=mesh.indices, normals=mesh.normals, uv=mesh.uv)
    with_tangents, frames = plain.with_lengyel_tangents(backend="numpy")
    assert with_tangents.tangents is frames.tangents and with_tangents.positions is mesh.positions
    assert with_tangents.vertex_count == 13 * 7 and with_tangents.triangle_count == 144
    with pytest.raises(UsageError, match="normals and uv"):
        Mesh(positions=mesh.positions, indices=mesh.indices).with_lengyel_tangents()


@pytest.mark.parametrize(
    "change,error,match",
    [
        ({"normals": np.zeros((3, 3))}, InvalidDataError, "zero length"),
        ({"positions": np.full((3, 3), np.nan)}, InvalidDataError, "NaN"),
        ({"indices": [[0, 1, 3]]}, InvalidDataError, "outside"),
        ({"indices": [[0.0, 1.0, 2.0]]}, UsageError, "integer"),
        ({"uv": np.zeros((3, 3))}, UsageError, r"\(n, 2\)"),
        ({"uv": np.zeros((2, 2))}, UsageError, "one row per vertex"),
    ],
    ids=["zero-normal", "nan", "index-range", "float-indices", "uv-shape", "uv-count"],
)
def test_lengyel_input_errors(change, error, match):
    arguments = {
        "positions": np.eye(3),
        "normals": np.tile([0, 0, 1.0], (3, 1)),
        "uv": np.eye(3)[:, :2],
        "indices": [[0, 1, 2]],
    }
    arguments.update(change)
    with pytest.raises(error, match=match):
        lengyel_tangents(
            arguments["positions"], arguments["normals"], arguments["uv"], arguments["indices"], backend="numpy"
        )


def test_adjacency_lists_every_corner_in_ascending_triangle_order():
    indices = np.array([[0, 1, 2], [2, 1, 3], [3, 3, 0]])
    offsets, triangles = vertex_triangle_adjacency(indices, 5)
    assert offsets.dtype == triangles.dtype == np.int32
    lists = [triangles[offsets[v] : offsets[v + 1]].tolist() for v in range(5)]
    assert lists == [[0, 2], [0, 1], [0, 1], [1, 2, 2], []]


# --- Duff et al. and the fixed-up rule -------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES, ids=["float32", "float64"])
def test_duff_basis_is_orthonormal_and_right_handed_everywhere(rng, dtype):
    special = [
        [0, 0, 1],
        [0, 0, -1],
        [0, 0, 0.0],
        [1, 0, 0],
        [0, 1, 0],
        [-1, 0, 0],
        [1e-4, 0, -1],
        [0, 1e-7, -1],
        [0.6, 0, -0.8],
    ]
    normals = np.concatenate([special, rng.normal(size=(200, 3))])
    normals[2] = [1, 0, -0.0]  # n_z = −0: copysign gives −1, still a valid basis
    normals = (normals / np.linalg.norm(normals, axis=-1, keepdims=True)).astype(dtype)
    b1, b2 = orthonormal_basis(normals)
    assert b1.dtype == b2.dtype == dtype and np.isfinite(b1).all() and np.isfinite(b2).all()
    limit = 4e-6 if dtype == np.float32 else 1e-14
    ones = np.ones(len(normals))
    assert_close(np.linalg.norm(b1, axis=-1), ones, atol=limit)
    assert_close(np.linalg.norm(b2, axis=-1), ones, atol=limit)
    assert_close(np.sum(b1 * b2, -1), 0 * ones, atol=limit)
    assert_close(np.sum(b1 * normals, -1), 0 * ones, atol=limit)
    assert_close(np.cross(b1, b2), normals, atol=2 * limit, what="b1 × b2 = n")


@pytest.mark.stability
@pytest.mark.parametrize("dtype", DTYPES, ids=["float32", "float64"])
def test_sign_zero_would_break_duff(backend, dtype):
    """Why copysign: with sign(n_z) = 0 at n_z = ±0 Duff's basis divides by zero (−1/(s + z)).
    Every normal on the equator z = ±0 (and z = −1, where s + z cancels for the other sign)
    must get a finite right-handed orthonormal basis, through the public function and the
    fixed-up fallback (the kernel's Duff vector on OpenCL)."""
    angles = np.linspace(0, 2 * np.pi, 13)[:-1]
    equator = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=-1)
    negative_zero = equator.copy()
    negative_zero[:, 2] = -0.0
    normals = np.concatenate([equator, negative_zero, [[0, 0, -1], [0, 0, 1]]]).astype(dtype)
    b1, b2 = orthonormal_basis(normals)
    for vectors in (b1, b2):
        assert np.isfinite(vectors).all()
        assert_close(np.linalg.norm(vectors, axis=-1), np.ones(len(normals)), atol=1e-6)
    assert_close(np.sum(b1 * normals, axis=-1), np.zeros(len(normals)), atol=1e-6)
    assert_close(np.sum(b2 * normals, axis=-1), np.zeros(len(normals)), atol=1e-6)
    assert_close(np.cross(normals, b1), b2, atol=1e-6)
    # up = each normal itself: all parallel, so every frame is the Duff fallback
    for normal, expected in zip(normals, b1):
        frames = fixed_up_tangents(normal[np.newaxis], up=normal.astype(np.float64), **backend.options)
        assert frames.status[0] == FrameStatus.UP_PARALLEL
        assert_close(frames.tangents[0, :3], expected, atol=1e-6)


@pytest.mark.stability
@pytest.mark.parametrize("method", ["gram-schmidt", "cross"])
def test_fixed_up_fails_exactly_on_the_circles_t_quarter_and_three_quarters(backend, method):
    """Torus with up = +z: N ∥ up on the whole circles t = 1/4 and 3/4 (rows j = n_t/4, 3n_t/4)."""
    n_s, n_t = 12, 8
    mesh = tessellate_torus(1.0, 0.25, segments=(n_s, n_t), **backend.options)
    frames = fixed_up_tangents(mesh.normals, up=(0, 0, 1), method=method, **backend.options)
    assert_frames_valid(frames.tangents, mesh.normals, np.float32)
    t = mesh.parameters[:, 1]
    on_circles = (t == 0.25) | (t == 0.75)
    assert on_circles.sum() == 2 * (n_s + 1)
    assert_equal(frames.status, np.where(on_circles, FrameStatus.UP_PARALLEL, 0).astype(np.uint8))
    assert frames.fallback_count == 2 * (n_s + 1)
    b1, _ = reference.orthonormal_basis(mesh.normals[on_circles])
    assert_angles_below(frames.tangents[on_circles, :3], b1, 1e-5, what="Duff fallback")
    # Elsewhere the rule gives up − (up·N)N, which on this torus is sign(cos 2πt)·B_analytic.
    analytic_b = np.cross(mesh.normals, mesh.tangents[:, :3])
    expected = np.sign(np.cos(2 * np.pi * t.astype(np.float64)))[:, None] * analytic_b
    assert_angles_below(frames.tangents[~on_circles, :3], expected[~on_circles], 1e-4)
    errors = frame_errors(frames.tangents, mesh.tangents, mesh.normals)
    assert_close(errors.tangent[~on_circles], np.full((~on_circles).sum(), 90.0), atol=1e-4)


def test_fixed_up_forms_agree_and_kernels_match_reference(queue, rng):
    normals = rng.normal(size=(500, 3)).astype(np.float32)
    normals[:3] = [[0, 1, 0], [0, -1, 0], [0, 1e-5, 1]]  # ∥ up and not
    unit = normals / np.linalg.norm(normals, axis=-1, keepdims=True)
    results = {}
    for method in ("gram-schmidt", "cross"):
        for name, where in (("numpy", {"backend": "numpy"}), ("opencl", {"queue": queue})):
            frames = fixed_up_tangents(normals, method=method, **where)
            assert_frames_valid(frames.tangents, unit, np.float32)
            results[method, name] = frames
    first = results["gram-schmidt", "numpy"]
    assert first.status[:3].tolist() == [FrameStatus.UP_PARALLEL] * 2 + [0]
    for frames in results.values():
        assert_equal(frames.status, first.status)
        assert_angles_below(frames.tangents[:, :3], first.tangents[:, :3], 2e-3)


def test_fixed_up_usage_errors():
    with pytest.raises(UsageError, match="method"):
        fixed_up_tangents([[0, 0, 1.0]], method="orthogonal", backend="numpy")
    with pytest.raises(UsageError, match="up"):
        fixed_up_tangents([[0, 0, 1.0]], up=(0, 0, 0), backend="numpy")


@pytest.mark.stability
def test_orthogonalize_tangents_keeps_w_and_falls_back():
    normals = np.array([[0, 0, 1], [1, 0, 0]], np.float32)
    tangents = np.array([[1, 0, 0.5, -1], [1, 0, 0, 1]], np.float32)  # second: T ∥ N
    result, replaced = orthogonalize_tangents(tangents, normals)
    assert result.dtype == np.float32 and replaced.tolist() == [False, True]
    assert_close(result[0], np.float32([1, 0, 0, -1]), atol=1e-7)
    assert_frames_valid(result, normals, np.float32)


# --- vertex normals --------------------------------------------------------------------------------


def test_vertex_normals_welded_across_seams_converge_to_the_torus_normal(backend):
    errors = []
    for n in (16, 32, 64):
        mesh = tessellate_torus(1.0, 0.25, segments=(2 * n, n), **backend.options)
        normals, valid = vertex_normals(mesh.positions, mesh.indices, weld=mesh.weld, **backend.options)
        assert normals.dtype == np.float32 and valid.all()
        assert_equal(normals, normals[mesh.weld], what="seam duplicates")
        errors.append(angle_degrees(normals, mesh.normals).max())
    for coarse, fine in zip(errors, errors[1:]):
        assert 3.5 < coarse / fine < 4.5  # second order, seams included (welded)
    unwelded, _ = vertex_normals(mesh.positions, mesh.indices, **backend.options)
    assert angle_degrees(unwelded, mesh.normals)[mesh.seam].max() > 10 * errors[-1]


@pytest.mark.stability
def test_vertex_normals_kernel_matches_reference_and_flags_vertices_without_area(queue, rng):
    positions = rng.normal(size=(101, 3)).astype(np.float32)
    indices = rng.integers(0, 90, (150, 3)).astype(np.int32)
    indices[0] = [95, 95, 96]  # degenerate: 95 and 96 have no area
    kernel, kernel_valid = vertex_normals(positions, indices, queue=queue)
    expected, expected_valid = vertex_normals(positions, indices, backend="numpy")
    assert kernel.dtype == np.float32
    assert_equal(kernel_valid, expected_valid)
    assert not expected_valid[90:].any()
    assert_equal(kernel[~kernel_valid], np.tile(np.float32([0, 0, 1]), ((~kernel_valid).sum(), 1)))
    assert_angles_below(kernel, expected, 1e-3)


def test_weld_must_point_at_representatives():
    with pytest.raises(InvalidDataError, match="maps to itself"):
        vertex_normals(np.eye(3), [[0, 1, 2]], weld=[1, 2, 2], backend="numpy")


# --- world ↔ tangent -------------------------------------------------------------------------------


def test_the_notes_floor_example():
    """Floor: N = (0,1,0), T = (1,0,0), B = (0,0,−1) maps a light L to (L_x, −L_z, L_y)."""
    normal = np.array([0.0, 1.0, 0.0])
    tangent = np.array([1.0, 0.0, 0.0, 1.0])
    assert_equal(np.cross(normal, tangent[:3]) * tangent[3], np.array([0.0, 0.0, -1.0]))
    light = np.array([0.3, -0.5, 0.8])
    assert_equal(world_to_tangent(light, tangent, normal), np.array([0.3, -0.8, -0.5]))
    # The notes' matrix, applied as a row vector times it.
    notes = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]])
    assert_equal(world_to_tangent(light, tangent, normal), light @ notes)
    assert_equal(world_to_tangent(normal, tangent, normal), np.array([0.0, 0.0, 1.0]))


@pytest.mark.parametrize("dtype", DTYPES, ids=["float32", "float64"])
def test_world_and_tangent_are_exact_inverses(rng, dtype):
    normals = rng.normal(size=(300, 3))
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    b1, _ = orthonormal_basis(normals)
    w = rng.choice([-1.0, 1.0], 300)
    tangents = np.c_[b1, w].astype(dtype)
    normals = normals.astype(dtype)
    vectors = rng.normal(size=(300, 3)).astype(dtype)
    local = world_to_tangent(vectors, tangents, normals)
    assert local.dtype == dtype
    limit = 2e-6 if dtype == np.float32 else 1e-14
    assert_close(tangent_to_world(local, tangents, normals), vectors, atol=limit * 4)
    assert_close(
        world_to_tangent(tangent_to_world(vectors, tangents, normals), tangents, normals), vectors, atol=limit * 4
    )
    # Lengths are kept (orthonormal frames), and N maps to +Z.
    assert_close(np.linalg.norm(local, axis=-1), np.linalg.norm(vectors, axis=-1), atol=limit * 4)
    assert_close(world_to_tangent(normals, tangents, normals), np.tile(np.eye(3, dtype=dtype)[2], (300, 1)), atol=limit)


def test_frame_errors_show_a_wrong_handedness_as_180_degrees():
    normals = np.array([[0.0, 0.0, 1.0]])
    errors = frame_errors([[1.0, 0, 0, -1]], [[1.0, 0, 0, 1]], normals)
    assert errors.tangent[0] == 0 and errors.bitangent[0] == 180


# --- inputs where a frame method used to break -----------------------------------------------------


def _tetrahedron(dtype):
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype)
    indices = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], np.int32)
    return positions, indices


@pytest.mark.stability
@pytest.mark.parametrize(
    "dtype,scale",
    [(np.float32, 1e20), (np.float32, 3e37), (np.float64, 1e160), (np.float64, 1e300)],
    ids=["f32-1e20", "f32-3e37", "f64-1e160", "f64-1e300"],
)
def test_vertex_normals_of_a_huge_mesh_are_those_of_the_mesh(backend, dtype, scale):
    """Cross products of edges of 1e20 overflow float32: the normals were NaN, marked valid.
    Area-weighted normals do not depend on the scale: compare with the unit mesh (closed form:
    the tetrahedron's vertex normals are sums of its axis-aligned and diagonal faces)."""
    positions, indices = _tetrahedron(dtype)
    normals, valid = vertex_normals(positions * dtype(scale), indices, **backend.options)
    assert normals.dtype == dtype and valid.all() and np.isfinite(normals).all()
    diagonal = np.ones(3) / math.sqrt(3)
    face = {0: -np.eye(3)[2], 1: -np.eye(3)[1], 2: -np.eye(3)[0], 3: diagonal}  # outward unit normals
    area = {0: 0.5, 1: 0.5, 2: 0.5, 3: math.sqrt(3) / 2}
    expected = np.zeros((4, 3))
    for f, triangle in enumerate(indices):
        expected[triangle] += area[f] * face[f]
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    assert_angles_below(normals, expected, 1e-4 if dtype == np.float32 else 1e-10)


@pytest.mark.stability
@pytest.mark.parametrize(
    "call",
    [
        lambda bad: world_to_tangent(bad, np.float32([[1, 0, 0, 1]]), np.float32([[0, 0, 1]])),
        lambda bad: world_to_tangent(
            np.float32([[1, 0, 0]]), np.float32([[bad[0, 0], 0, 0, 1]]), np.float32([[0, 0, 1]])
        ),
        lambda bad: tangent_to_world(np.float32([[1, 0, 0]]), np.float32([[1, 0, 0, 1]]), bad),
        lambda bad: tangent_to_world(bad, np.float32([[1, 0, 0, 1]]), np.float32([[0, 0, 1]])),
        lambda bad: frame_errors(
            np.float32([[1, 0, 0, 1]]), np.float32([[bad[0, 0], 0, 0, 1]]), np.float32([[0, 0, 1]])
        ),
        lambda bad: frame_errors(np.float32([[1, 0, 0, 1]]), np.float32([[1, 0, 0, 1]]), bad),
    ],
    ids=["w2t-vectors", "w2t-tangents", "t2w-normals", "t2w-vectors", "errors-expected", "errors-normals"],
)
@pytest.mark.parametrize("value", [np.nan, np.inf], ids=["nan", "inf"])
def test_frame_transforms_refuse_non_finite_input(call, value):
    bad = np.float32([[value, 0, 1]])
    with pytest.raises(InvalidDataError, match="NaN or infinite"):
        call(bad)


@pytest.mark.stability
@pytest.mark.parametrize("up", [(0, 1), (0, 1, 0, 0), "up", [[0, 1, 0], [1, 0, 0]]], ids=["2", "4", "str", "2x3"])
def test_fixed_up_refuses_an_up_that_is_no_3_vector(up):
    with pytest.raises(UsageError, match="up must be a 3-vector"):
        fixed_up_tangents(np.float32([[0, 0, 1]]), up=up, backend="numpy")


def _device_adjacency_lists(queue, indices, vertex_count, weld):
    import pyopencl as cl
    import pyopencl.array as cl_array

    from normaltools.frames import _device_adjacency

    index_buffer = cl_array.to_device(queue, np.ascontiguousarray(indices, np.int32)).data
    weld_buffer = cl_array.to_device(queue, np.asarray(weld if weld is not None else [0], np.int32)).data
    offsets, triangles = _device_adjacency(queue, index_buffer, weld_buffer, len(indices), vertex_count, weld)
    offsets_host = np.empty(vertex_count + 1, np.int32)
    cl.enqueue_copy(queue, offsets_host, offsets)
    triangles_host = np.empty(max(1, 3 * len(indices)), np.int32)
    cl.enqueue_copy(queue, triangles_host, triangles)
    return offsets_host, triangles_host[: 3 * len(indices)]


@pytest.mark.parametrize("mesh", ["random", "torus welded", "torus", "fan (host fallback)"])
def test_device_adjacency_is_the_host_adjacency_exactly(queue, rng, mesh):
    weld = None
    if mesh == "random":
        vertex_count = 301
        indices = rng.integers(0, vertex_count - 20, (577, 3)).astype(np.int32)
        indices[:5, 1] = indices[:5, 0]  # a triangle listed twice at one vertex
    elif mesh.startswith("torus"):
        torus = tessellate_torus(1.0, 0.25, segments=(13, 5), backend="numpy")
        vertex_count, indices = torus.vertex_count, torus.indices
        weld = torus.weld if mesh == "torus welded" else None
    else:  # 100 triangles around vertex 0: more corners than the device sort takes
        vertex_count = 101
        ring = np.arange(1, 101)
        indices = np.stack([np.zeros(100, int), ring, np.roll(ring, -1)], axis=1).astype(np.int32)
    expected = vertex_triangle_adjacency(indices, vertex_count, weld=weld)
    actual = _device_adjacency_lists(queue, indices, vertex_count, weld)
    assert_equal(actual[0], expected[0], what="offsets")
    assert_equal(actual[1], expected[1], what="triangles")


def test_lengyel_kernel_matches_reference_around_a_busy_vertex(queue):
    # A fan of 100 triangles around one vertex (the host-built adjacency) next to ordinary ones.
    angle = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    positions = np.concatenate([[[0.0, 0.0, 0.0]], np.stack([np.cos(angle), np.sin(angle), 0 * angle], 1)])
    normals = np.tile([0.0, 0.0, 1.0], (101, 1))
    uv = positions[:, :2] * 0.5 + 0.5
    ring = np.arange(1, 101)
    indices = np.stack([np.zeros(100, int), ring, np.roll(ring - 1, -1) + 1], axis=1)
    kernel = lengyel_tangents(positions, normals, uv, indices, queue=queue)
    expected = lengyel_tangents(positions, normals, uv, indices, backend="numpy")
    assert_equal(kernel.status, expected.status, what="status")
    assert_angles_below(kernel.tangents[:, :3], expected.tangents[:, :3], 1e-9)
    assert_close(kernel.tangents[:, :3], np.tile([1.0, 0.0, 0.0], (101, 1)), atol=1e-12)
