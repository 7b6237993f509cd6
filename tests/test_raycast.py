"""The ray caster: BVH structure, kernel traversal against the brute-force float64 reference and
against Embree (embreex, an independent caster), watertightness, the camera convention."""

from __future__ import annotations

import math

import numpy as np
import pytest

from normaltools.errors import InvalidDataError, UsageError
from normaltools.raycast import Camera, build, cast, occluded
from normaltools.torus import tessellate_torus

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)


def _torus(segments=(48, 24)):
    return tessellate_torus(6.0, 2.0, segments=segments)


def _random_rays(rng, count, target_radius=9.0):
    """Rays from a sphere of radius 20 towards random points near the torus."""
    origins = rng.normal(size=(count, 3))
    origins *= 20 / np.linalg.norm(origins, axis=1, keepdims=True)
    targets = rng.uniform(-target_radius, target_radius, size=(count, 3)) * [1, 1, 0.3]
    return origins.astype(np.float32), (targets - origins).astype(np.float32)


def _interior(mesh, hits, margin=1e-3):
    """Hits not within ``margin`` (barycentric) of an edge, where two casters may pick either side."""
    b1, b2 = hits.barycentric[..., 0], hits.barycentric[..., 1]
    return hits.hit & (b1 > margin) & (b2 > margin) & (1 - b1 - b2 > margin)


def test_bvh_structure_holds_every_triangle_once_inside_nested_boxes():
    mesh = _torus((40, 17))
    bvh = build(mesh.positions, mesh.indices, method="sah")
    lower, upper, first, count = bvh.node_fields()
    assert sorted(bvh.triangle_ids.tolist()) == list(range(mesh.triangle_count))
    corners = mesh.positions[mesh.indices].astype(np.float32)
    assert np.array_equal(bvh.triangles.reshape(-1, 3, 3), corners[bvh.triangle_ids])
    covered = np.zeros(mesh.triangle_count, int)
    for node in range(bvh.node_count):
        if count[node] > 0:
            span = slice(first[node], first[node] + count[node])
            covered[span] += 1
            tri = bvh.triangles[span].reshape(-1, 3, 3)
            assert (tri >= lower[node]).all() and (tri <= upper[node]).all()
        else:
            for child in (first[node], first[node] + 1):
                assert (lower[child] >= lower[node]).all() and (upper[child] <= upper[node]).all()
    assert (covered == 1).all()
    assert bvh.depth < 60


@pytest.mark.parametrize("method", ["sah", "lbvh"])
def test_wide_nodes_hold_every_triangle_once_inside_their_parents_boxes(method):
    from normaltools.raycast.bvh import EMPTY, WIDTH

    mesh = _torus((40, 17))
    bvh = build(mesh.positions, mesh.indices, method=method, backend="numpy")
    wide = bvh.wide_nodes
    items = wide[:, 6 * WIDTH : 7 * WIDTH].view(np.int32)
    lower = np.stack([wide[:, a * WIDTH : (a + 1) * WIDTH] for a in range(3)], -1)  # (K, slots, 3)
    upper = np.stack([wide[:, a * WIDTH : (a + 1) * WIDTH] for a in range(3, 6)], -1)
    covered = np.zeros(mesh.triangle_count, int)
    referenced = np.zeros(len(wide), int)
    for node in range(len(wide)):
        for slot in range(WIDTH):
            item = items[node, slot]
            if item == EMPTY:
                continue
            if item >= 0:
                referenced[item] += 1
                child_lower = lower[item][items[item] != EMPTY]
                child_upper = upper[item][items[item] != EMPTY]
                assert (child_lower >= lower[node, slot]).all() and (child_upper <= upper[node, slot]).all()
            else:
                code = -1 - item
                first, count = code >> 5, code & 31
                covered[first : first + count] += 1
                tri = bvh.triangles[first : first + count].reshape(-1, 3, 3)
                assert (tri >= lower[node, slot]).all() and (tri <= upper[node, slot]).all()
    assert (covered == 1).all()
    assert referenced[0] == 0 and (referenced[1:] == 1).all()
    assert len(wide) < mesh.triangle_count / 2
    assert sorted(bvh.triangle_ids.tolist()) == list(range(mesh.triangle_count))


def test_lbvh_hierarchy_kernel_matches_reference_and_karras_by_hand(queue, rng):
    from normaltools.raycast.bvh import _karras_opencl
    from normaltools.reference.raycast import karras_hierarchy

    # Karras's figure 3: eight keys 00001, 00010, 00100, 00101, 10011, 11000, 11001, 11110.
    keys = np.array([0b00001, 0b00010, 0b00100, 0b00101, 0b10011, 0b11000, 0b11001, 0b11110], np.uint64)
    left, right, first, last = karras_hierarchy(keys)
    # Root covers 0..7 and splits after leaf 3 (the first bit); node 3 covers 0..3, node 4 covers 4..7.
    assert (first[0], last[0], left[0], right[0]) == (0, 7, 3, 4)
    assert (first[3], last[3]) == (0, 3) and (first[4], last[4]) == (4, 7)
    assert (left[1], right[1]) == (-1, -2)  # node 1 holds leaves 0 and 1
    keys = np.sort(rng.integers(0, 2**62, size=5000, dtype=np.uint64))
    keys = np.unique(keys)
    expected = karras_hierarchy(keys)
    for a, b in zip(_karras_opencl(queue, keys), expected):
        assert np.array_equal(a, b)
    # Every leaf and every internal node but the root is a child exactly once.
    children = np.concatenate([expected[0], expected[1]])
    assert sorted(children[children >= 0].tolist()) == list(range(1, len(keys) - 1))
    assert sorted((-1 - children[children < 0]).tolist()) == list(range(len(keys)))


def test_lbvh_and_sah_trees_give_the_same_hits(queue, rng):
    mesh = _torus((64, 30))
    origins, directions = _random_rays(rng, 20000)
    sah = cast(build(mesh.positions, mesh.indices, method="sah"), origins, directions, queue=queue)
    lbvh = cast(build(mesh.positions, mesh.indices, method="lbvh", queue=queue), origins, directions, queue=queue)
    assert np.array_equal(sah.triangle, lbvh.triangle) and np.array_equal(sah.t, lbvh.t)


def test_kernel_matches_brute_force_reference(queue, rng):
    mesh = _torus()
    bvh = build(mesh.positions, mesh.indices)
    origins, directions = _random_rays(rng, 3000)
    kernel = cast(bvh, origins, directions, queue=queue)
    expected = cast(bvh, origins, directions, backend="numpy")
    assert kernel.t.dtype == np.float32 and kernel.triangle.dtype == np.int32
    assert 0.3 < expected.hit.mean() < 0.9
    sure = _interior(mesh, expected)
    assert np.array_equal(kernel.triangle[sure], expected.triangle[sure])
    assert np.array_equal(kernel.hit, expected.hit) or np.count_nonzero(kernel.hit != expected.hit) <= 1
    both = kernel.hit & expected.hit & (kernel.triangle == expected.triangle)
    np.testing.assert_allclose(kernel.t[both], expected.t[both], rtol=2e-5)
    # float32 shear of vertices ≈ 20 units away, triangle edges ≈ 0.8: a few 1e-5 at grazing hits.
    np.testing.assert_allclose(kernel.barycentric[both], expected.barycentric[both], atol=6e-5)
    assert (kernel.t[~kernel.hit] == -1).all() and (kernel.barycentric[~kernel.hit] == 0).all()


def test_kernel_matches_embree(queue, rng):
    # embreex is a test dependency (the test extra): missing, this fails rather than skips.
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    mesh = _torus((96, 40))
    bvh = build(mesh.positions, mesh.indices)
    origins, directions = _random_rays(rng, 20000)
    kernel = cast(bvh, origins, directions, queue=queue)
    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene, mesh.positions[mesh.indices].astype(np.float32))
    result = scene.run(origins, directions, output=1)
    embree_hit = result["primID"] >= 0
    disagree = kernel.hit != embree_hit
    assert np.count_nonzero(disagree) <= 2, f"{np.count_nonzero(disagree)} rays disagree on hit/miss"
    same = kernel.hit & embree_hit & (kernel.triangle == result["primID"])
    assert np.count_nonzero(same) > 0.99 * np.count_nonzero(kernel.hit & embree_hit)
    np.testing.assert_allclose(kernel.t[same], result["tfar"][same], rtol=1e-5)
    # Embree computes barycentrics its own way: float32 agreement relative to t ≈ 20 and edges ≈ 0.4.
    np.testing.assert_allclose(kernel.barycentric[same, 0], result["u"][same], atol=5e-4)
    np.testing.assert_allclose(kernel.barycentric[same, 1], result["v"][same], atol=5e-4)


def _grid(columns, rows):
    """A z = 0 grid of unit squares, vertices at whole coordinates, split on alternating diagonals."""
    y, x = np.mgrid[0 : rows + 1, 0 : columns + 1]
    positions = np.stack([x, y, np.zeros_like(x)], axis=-1).reshape(-1, 3).astype(np.float32)
    triangles = []
    for j in range(rows):
        for i in range(columns):
            a, b, c, d = (
                j * (columns + 1) + i,
                j * (columns + 1) + i + 1,
                (j + 1) * (columns + 1) + i,
                (j + 1) * (columns + 1) + i + 1,
            )
            triangles += [[a, b, d], [a, d, c]] if (i + j) % 2 else [[a, b, c], [b, d, c]]
    return positions, np.array(triangles, np.int32)


@pytest.mark.stability
def test_rays_through_shared_edges_and_vertices_never_miss(backend):
    positions, indices = _grid(7, 5)
    bvh = build(positions, indices)
    # Interior vertices, edge midpoints (exact in float32) and diagonal midpoints.
    y, x = np.mgrid[1:5, 1:7].reshape(2, -1).astype(np.float32)
    points = np.concatenate(
        [
            np.stack([x, y], -1),
            np.stack([x + 0.5, y], -1),
            np.stack([x, y + 0.5], -1),
            np.stack([x - 0.5, y - 0.5], -1),
        ]
    )
    points = np.concatenate([points, np.zeros((len(points), 1), np.float32)], axis=1)
    straight = np.tile([0, 0, -1], (len(points), 1)).astype(np.float32)
    # Slanted rays whose direction is exact: start at a whole offset, aim at the point.
    offsets = np.array([[1, 2, 3], [-2, 1, 4], [0.5, -0.25, 1]], np.float32)
    origins = np.concatenate([points + [0, 0, 1]] + [points + o for o in offsets]).astype(np.float32)
    directions = np.concatenate([straight] + [np.tile(-o, (len(points), 1)) for o in offsets]).astype(np.float32)
    compute = backend.options
    hits = cast(bvh, origins, directions, **compute)
    assert hits.hit.all(), f"{np.count_nonzero(~hits.hit)} of {len(origins)} rays slipped through"
    # Every ray meets z = 0 at t = 1.
    np.testing.assert_allclose(hits.t, 1.0, rtol=1e-6)


@pytest.mark.stability
def test_rays_from_inside_the_closed_torus_always_hit(queue, rng):
    # From inside a closed mesh every ray must leave through some triangle: aim at every vertex
    # (through the edges and corners that triangles share) and in random directions.
    mesh = _torus((30, 14))
    bvh = build(mesh.positions, mesh.indices)
    targets = mesh.positions.astype(np.float32)
    ring = np.arctan2(targets[:, 1], targets[:, 0])
    origins = np.stack([6 * np.cos(ring), 6 * np.sin(ring), np.zeros_like(ring)], -1)
    origins = (origins + rng.uniform(-0.5, 0.5, size=origins.shape)).astype(np.float32)
    random_directions = rng.normal(size=origins.shape).astype(np.float32)
    hits = cast(
        bvh, np.concatenate([origins, origins]), np.concatenate([targets - origins, random_directions]), queue=queue
    )
    assert hits.hit.all(), f"{np.count_nonzero(~hits.hit)} rays escaped the closed torus"


def test_occluded_agrees_with_nearest_hit(queue, rng):
    mesh = _torus((24, 12))
    bvh = build(mesh.positions, mesh.indices)
    origins, directions = _random_rays(rng, 2000)
    tmax = rng.uniform(0.2, 1.2, size=len(origins)).astype(np.float32)
    hits = cast(bvh, origins, directions, tmax=tmax, queue=queue)
    blocked = occluded(bvh, origins, directions, tmax=tmax, queue=queue)
    assert blocked.dtype == bool
    assert np.array_equal(blocked, hits.hit)
    assert np.array_equal(occluded(bvh, origins, directions, tmax=tmax, backend="numpy"), blocked)
    # tmin excludes the hits before it.
    later = cast(bvh, origins, directions, tmin=0.5, queue=queue)
    assert (later.t[later.hit] > 0.5).all()


def test_camera_convention_by_hand():
    # Looking down -z with +y up: right is +x; fov 90° so k = tan 45° = 1; aspect 2.
    camera = Camera(eye=(0, 0, 0), target=(0, 0, -1), up=(0, 1, 0), fov=90, width=4, height=2)
    _, directions = camera.rays()
    # Pixel (col 3, row 0): x = 3.5, y = 0.5 → k·(2·3.5/4 − 1)·2 = 1.5, k·(1 − 2·0.5/2) = 0.5.
    expected = np.array([1.5, 0.5, -1.0]) / math.sqrt(1.5**2 + 0.5**2 + 1)
    np.testing.assert_allclose(directions[0, 3, 0], expected, atol=1e-7)
    # A point on that ray projects to the centre of pixel (3, 0).
    xy, front = camera.project(np.array([[3.0, 1.0, -2.0]]))
    np.testing.assert_allclose(xy[0], [3.5, 0.5], atol=1e-12)
    assert front[0]
    # The target projects to the image centre; a point behind is flagged.
    xy, front = camera.project(np.array([[0, 0, -5.0], [0, 0, 5.0]]))
    np.testing.assert_allclose(xy[0], [2, 1])
    assert not front[1]


def test_camera_supersamples_on_a_regular_grid():
    camera = Camera(eye=(1, -7, 3), target=(0, 0, 0.5), up=(0, 0, 1), fov=35, width=5, height=3)
    _, directions = camera.rays(supersample=3)
    assert directions.shape == (3, 5, 9, 3)
    # Sample j·3 + i of pixel (col 2, row 1) goes through (2 + (i + ½)/3, 1 + (j + ½)/3).
    points = camera.eye + 10 * directions[1, 2].astype(np.float64)
    xy, _ = camera.project(points)
    j, i = np.divmod(np.arange(9), 3)
    np.testing.assert_allclose(xy, np.stack([2 + (i + 0.5) / 3, 1 + (j + 0.5) / 3], -1), atol=1e-5)


def test_bad_input_is_refused():
    positions, indices = _grid(2, 2)
    bvh = build(positions, indices)
    with pytest.raises(InvalidDataError):
        cast(bvh, [[np.nan, 0, 0]], [[0, 0, 1]], backend="numpy")
    with pytest.raises(UsageError):
        cast(bvh, [[0, 0, 0]], [[0, 0]], backend="numpy")
    with pytest.raises(InvalidDataError):
        build(positions, indices + 100)
    with pytest.raises(InvalidDataError):
        build(np.where(positions == 1, np.inf, positions), indices)
    with pytest.raises(UsageError):
        Camera(eye=(0, 0, 0), target=(0, 0, 1), up=(0, 0, 1), fov=45, width=4, height=4)


@pytest.mark.stability
def test_rays_onto_a_diagonal_from_a_perspective_eye_never_miss(queue, rng):
    # Regression: with fma contraction the two triangles' edge functions of the shared diagonal
    # were not exact negatives, and rays landing on it slipped through both.
    positions = np.float32([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    bvh = build(positions, np.int32([[0, 1, 2], [0, 2, 3]]))
    a = rng.uniform(-0.99, 0.99, size=4000).astype(np.float32)
    targets = np.stack([a, a, np.zeros_like(a)], -1)
    origins = np.tile(np.float32([0, 0, 2.6]), (len(a), 1))
    for compute in ({"queue": queue}, {"backend": "numpy"}):
        hits = cast(bvh, origins, targets - origins, **compute)
        assert hits.hit.all(), f"{np.count_nonzero(~hits.hit)} rays slipped through the diagonal"


@pytest.mark.stability
def test_grazing_rays_hit_at_the_right_t_and_rays_in_the_plane_miss(backend):
    """Rays 1e-3 and 1e-6 off a triangle's plane hit it where the closed form says; a ray lying
    in the plane (the watertight test's determinant is 0) is a miss (t = −1), never NaN."""
    positions = np.float32([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    bvh = build(positions, np.int32([[0, 1, 2], [0, 2, 3]]))
    slopes = np.float64([1e-3, 1e-6, 1e-3, 1e-6])
    # From (−2, y, 2·slope) along (1, 0, −slope): z = 0 at t = 2, x = 0.
    origins = np.stack([np.full(4, -2.0), [0.3, -0.2, 0.05, 0.7], 2 * slopes], -1).astype(np.float32)
    directions = np.stack([np.ones(4), np.zeros(4), -slopes], -1).astype(np.float32)
    in_plane_origins = np.float32([[-3, 0.1, 0], [-3, 0, 0], [0, -3, 0]])
    in_plane_directions = np.float32([[1, 0, 0], [1, 0, 0], [0, 1, 0]])
    compute = backend.options
    hits = cast(
        bvh, np.concatenate([origins, in_plane_origins]), np.concatenate([directions, in_plane_directions]), **compute
    )
    assert np.isfinite(hits.t).all() and np.isfinite(hits.barycentric).all()
    assert hits.hit[:4].all()
    np.testing.assert_allclose(hits.t[:4], 2.0, rtol=1e-5)
    assert not hits.hit[4:].any() and (hits.t[4:] == -1).all()


@pytest.mark.parametrize("size, supersample", [((41, 29), 1), ((20, 15), 3), ((7, 33), 2)])
def test_camera_cast_equals_casting_the_cameras_rays(queue, size, supersample):
    """cast_camera makes the rays in the kernel: the same rays bit for bit, so the same hits."""
    from normaltools.raycast import cast_camera

    mesh = _torus((24, 12))
    positions, indices = mesh.positions, mesh.indices
    camera = Camera(eye=(0.3, -18, 10), target=(0, 0, 0), up=(0, 0, 1), fov=45, width=size[0], height=size[1])
    bvh = build(positions, indices)
    hits = cast_camera(bvh, camera, supersample=supersample, queue=queue)
    expected = cast(bvh, *camera.rays(supersample), queue=queue)
    assert hits.t.shape == (size[1], size[0], supersample**2) and hits.barycentric.shape[-1] == 2
    assert 0.1 < hits.hit.mean() < 0.9
    assert np.array_equal(hits.triangle, expected.triangle)
    assert np.array_equal(hits.t, expected.t) and np.array_equal(hits.barycentric, expected.barycentric)
    reference = cast_camera(bvh, camera, supersample=supersample, backend="numpy") if size == (7, 33) else None
    if reference is not None:  # the brute-force reference on the host's rays
        assert (reference.triangle == hits.triangle).mean() > 0.99
        with pytest.raises(UsageError):
            cast_camera(bvh, camera, supersample=0, queue=queue)
        with pytest.raises(UsageError):
            cast_camera(bvh, (0, 0, 0), queue=queue)


def test_the_ray_interval_is_open_at_both_ends(backend):
    """kernels/raycast.cl's contract: a hit counts for tmin < t < tmax, strictly. Rays aimed
    straight down at the grid z = 0 from z = 1 (t = 1 exactly in float32) hit with tmin < 1 < tmax
    and miss when the hit sits on either end (tmin = 1 or tmax = 1), nearest and any-hit alike."""
    positions, indices = _grid(3, 3)
    bvh = build(positions, indices)
    origins = np.array([[0.25, 0.5, 1.0], [1.5, 1.25, 1.0], [2.75, 2.5, 1.0]], np.float32)
    directions = np.tile(np.float32([0, 0, -1]), (3, 1))
    compute = backend.options
    for tmin, tmax, hit in ((0.5, 2.0, True), (1.0, 2.0, False), (0.0, 1.0, False)):
        hits = cast(bvh, origins, directions, tmin=tmin, tmax=tmax, **compute)
        assert (hits.hit == hit).all(), (tmin, tmax)
        assert (occluded(bvh, origins, directions, tmin=tmin, tmax=tmax, **compute) == hit).all(), (tmin, tmax)
