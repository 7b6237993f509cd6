"""Triangle4 leaves (``BVH.blocks``): the kernel tests four triangles of a leaf at once; each lane
must decide and compute exactly as the scalar watertight test of its triangle alone, and the
nearest hit must follow the sequential rule (the smallest t, ties to the first triangle in BVH
order). The truth here is an independent float32 emulation of that scalar test and rule in NumPy
(IEEE single operations in the order kernels/raycast.h documents, the double fallback where an
edge function is exactly zero), compared bit for bit, and the float64 brute force of
``normaltools.reference.raycast``. Bit for bit assumes the device divides as IEEE does (CPU
runtimes: Intel's, PoCL); OpenCL lets other devices' single division be 2.5 ulp off by default,
so there t and the barycentrics are compared within 4 ulp (``_same``), the decisions exactly."""

from __future__ import annotations

import numpy as np
import pytest

from normaltools.raycast import build, cast, occluded
from normaltools.raycast.bvh import BVH, WIDTH, block_leaf_nodes
from normaltools.reference import raycast as reference
from normaltools.torus import tessellate_torus

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)

F32 = np.float32


def _sequential(triangles, origins, directions, tmin=0.0, tmax=np.inf):
    """The scalar watertight test of every triangle (rows of ``triangles``, (F, 9), in order) in
    float32, a hit kept only when t < the best so far: ``(t, row, (b1, b2))``, −1 / −1 / 0 on a
    miss. The ray set-up as ``make_ray``: dominant axis kz (ties to the earlier axis), kx, ky the
    next two, swapped when d[kz] < 0; shear (dx/dz, dy/dz, 1/dz)."""
    tri = np.asarray(triangles, F32).reshape(-1, 3, 3)
    o = np.asarray(origins, F32)
    d = np.asarray(directions, F32)
    a = np.abs(d)
    kz = np.where((a[:, 0] >= a[:, 1]) & (a[:, 0] >= a[:, 2]), 0, np.where(a[:, 1] >= a[:, 2], 1, 2))
    kx, ky = (kz + 1) % 3, (kz + 2) % 3
    flip = np.take_along_axis(d, kz[:, None], 1)[:, 0] < 0
    kx, ky = np.where(flip, ky, kx), np.where(flip, kx, ky)
    axes = np.stack([kx, ky, kz], 1)
    dp = np.take_along_axis(d, axes, 1)
    op = np.take_along_axis(o, axes, 1)
    sx, sy, sz = dp[:, 0] / dp[:, 2], dp[:, 1] / dp[:, 2], F32(1) / dp[:, 2]
    rays = len(o)
    best = np.broadcast_to(np.asarray(tmax, F32), (rays,)).copy()
    row = np.full(rays, -1)
    bary = np.zeros((rays, 2), F32)
    for k in range(len(tri)):  # in order: a later triangle wins only when strictly nearer
        p = np.take_along_axis(np.broadcast_to(tri[k][None], (rays, 3, 3)), axes[:, None, :], 2) - op[:, None, :]
        x = p[:, :, 0] - sx[:, None] * p[:, :, 2]
        y = p[:, :, 1] - sy[:, None] * p[:, :, 2]
        (ax_, bx, cx), (ay, by, cy) = x.T, y.T
        u, v, w = cx * by - cy * bx, ax_ * cy - ay * cx, bx * ay - by * ax_
        redo = (u == 0) | (v == 0) | (w == 0)
        f8 = np.float64
        u = np.where(redo, (f8(cx) * by - f8(cy) * bx).astype(F32), u)
        v = np.where(redo, (f8(ax_) * cy - f8(ay) * cx).astype(F32), v)
        w = np.where(redo, (f8(bx) * ay - f8(by) * ax_).astype(F32), w)
        inside = ~(((u < 0) | (v < 0) | (w < 0)) & ((u > 0) | (v > 0) | (w > 0)))
        det = u + v + w
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (u * (sz * p[:, 0, 2]) + v * (sz * p[:, 1, 2]) + w * (sz * p[:, 2, 2])) / det
            hit = inside & (det != 0) & (t > F32(tmin)) & (t < best)
            best[hit], row[hit] = t[hit], k
            bary[hit] = np.stack([v / det, w / det], 1)[hit]
    return np.where(row >= 0, best, F32(-1)), row, bary


def _same(queue, got, want):
    """Float arrays equal bit for bit on a CPU device, within 4 ulp elsewhere (module docstring)."""
    import pyopencl as cl

    got, want = np.asarray(got, F32), np.asarray(want, F32)
    if queue.device.type & cl.device_type.CPU:
        return np.array_equal(got.view(np.int32), want.view(np.int32))
    return np.array_equal(got == 0, want == 0) and bool(np.all(np.abs(got - want) <= 4 * np.spacing(np.abs(want))))


def _one_leaf(triangles, ids=None):
    """A BVH of one leaf holding every triangle (rows of (F, 9), the BVH order), ids the
    caller's index of each row (default: the row)."""
    triangles = np.ascontiguousarray(triangles, F32).reshape(-1, 9)
    corners = triangles.reshape(-1, 3)
    nodes = np.zeros((1, 8), F32)
    nodes[0, 0:3], nodes[0, 4:7] = corners.min(0), corners.max(0)
    nodes.view(np.int32)[0, 3], nodes.view(np.int32)[0, 7] = 0, len(triangles)
    ids = np.arange(len(triangles), dtype=np.int32) if ids is None else np.asarray(ids, np.int32)
    return BVH(nodes=nodes, triangles=triangles, triangle_ids=ids, depth=1)


def _patch(rng, count):
    """``count`` random triangles about the square |x|, |y| <= 1 near z = 0, overlapping."""
    centres = rng.uniform(-0.3, 0.3, (count, 1, 3)) * [1, 1, 0.2]
    return (centres + rng.uniform(-1, 1, (count, 3, 3)) * [1, 1, 0.1]).astype(F32).reshape(count, 9)


def _down_rays(rng, count):
    origins = np.column_stack([rng.uniform(-0.5, 0.5, (count, 2)), np.full(count, 3.0)]).astype(F32)
    directions = np.column_stack([rng.uniform(-0.1, 0.1, (count, 2)), -np.ones(count)]).astype(F32)
    return origins, directions


def _clusters(rng):
    """Clusters of 5 .. 16 different triangles with one bounding box (so one centroid: the SAH
    build cannot split them and makes each a leaf), far apart, beside a small torus:
    ``(positions, indices)``."""
    mesh = tessellate_torus(6.0, 2.0, segments=(20, 9))
    parts = [np.asarray(mesh.positions, F32)[np.asarray(mesh.indices)].reshape(-1, 9)]
    for k, size in enumerate(range(5, 17)):
        r, q = rng.uniform(0, 1, (2, size))
        one_box = np.stack([np.zeros(size), np.zeros(size), np.zeros(size), np.ones(size), r, np.full(size, 0.1)], 1)
        one_box = np.concatenate([one_box, np.stack([q, np.ones(size), np.full(size, 0.05)], 1)], 1)
        parts.append((one_box + np.tile([20 + 3 * k, 0, 0], 3)).astype(F32))
    triangles = np.concatenate(parts)
    return triangles.reshape(-1, 3), np.arange(3 * len(triangles)).reshape(-1, 3)


@pytest.mark.parametrize("method", ["sah", "lbvh"])
def test_blocks_hold_each_leafs_triangles_in_bvh_order(method, rng):
    """Every leaf of the wide tree names blocks whose lanes 0 .. count−1 hold its triangles in BVH
    order (coordinates and index), the rest index −1; every block belongs to one leaf."""
    positions, indices = _clusters(rng)
    bvh = build(positions, indices, method=method, backend="numpy")
    items = bvh.wide_nodes.view(np.int32)[:, 6 * WIDTH : 7 * WIDTH]
    kernel_items = block_leaf_nodes(bvh.wide_nodes).view(np.int32)[:, 6 * WIDTH : 7 * WIDTH]
    blocks = bvh.blocks
    lanes = blocks[:, :36].reshape(-1, 3, 3, 4)  # (block, vertex, axis, lane)
    ids = blocks.view(np.int32)[:, 36:40]
    used = np.zeros(len(blocks), int)
    counts = set()
    for item, kernel_item in zip(items.ravel(), kernel_items.ravel()):
        if item >= 0 or item == -(2**31):
            assert kernel_item == item
            continue
        first, count = (-1 - item) >> 5, (-1 - item) & 31
        block, kernel_count = (-1 - kernel_item) >> 5, (-1 - kernel_item) & 31
        assert kernel_count == count
        counts.add(count)
        for j in range((count + 3) // 4):
            used[block + j] += 1
            real = min(4, count - 4 * j)
            expected = np.arange(first + 4 * j, first + 4 * j + real)
            assert list(ids[block + j]) == list(expected) + [-1] * (4 - real)
            got = lanes[block + j].transpose(2, 0, 1)[:real].reshape(real, 9)
            assert np.array_equal(got, bvh.triangles[expected])
    assert (used == 1).all()
    assert counts >= ({1, 2, 3, 4} if method == "lbvh" else {2, 3, 4, 5, 8, 12, 16}), counts


@pytest.mark.parametrize("count", [1, 2, 3, 4, 5, 16])
def test_a_leaf_of_n_triangles_is_the_sequential_test_bit_for_bit(queue, rng, count):
    """One leaf of ``count`` overlapping triangles (blocks of 1, 2, 3, 4, 4+1 and 4×4 lanes): every
    ray's t, triangle and barycentrics are the sequential float32 test's bits; its padded lanes,
    filled here with a triangle in front of every ray, are never hit; occlusion agrees; and the
    float64 brute force finds the same triangle where the hit is not within rounding of an edge."""
    triangles = _patch(rng, count)
    bvh = _one_leaf(triangles)
    real = bvh.blocks.view(np.int32)[:, 36:40] >= 0
    screen = np.array([[-50, -50, 1], [50, -50, 1], [0, 50, 1]], F32)  # z = 1, above the patch
    lanes = bvh.blocks[:, :36].reshape(-1, 3, 3, 4)
    bvh.blocks[:, :36] = np.where(real[:, None, None, :], lanes, screen[None, :, :, None]).reshape(-1, 36)
    assert (~real).sum() == 4 * len(bvh.blocks) - count
    origins, directions = _down_rays(rng, 4000)
    hits = cast(bvh, origins, directions, queue=queue)
    expected = _sequential(triangles, origins, directions)
    assert 50 < np.count_nonzero(expected[1] >= 0) < 4000
    assert np.array_equal(hits.triangle, expected[1])
    assert _same(queue, hits.t, expected[0]) and _same(queue, hits.barycentric, expected[2])
    assert np.array_equal(occluded(bvh, origins, directions, queue=queue), expected[1] >= 0)
    t64, k64, b64 = reference.cast_nearest(triangles.reshape(-1, 3, 3), origins, directions)
    clear = (k64 >= 0) & (b64.min(1) > 1e-4) & (1 - b64.sum(1) > 1e-4)
    assert np.array_equal(hits.triangle[clear], k64[clear])
    assert np.count_nonzero(hits.hit != (k64 >= 0)) <= 2


def test_coincident_triangles_the_first_in_bvh_order_wins(queue, rng):
    """Two identical triangles meet every ray at the same t: in one block (lanes 0 and 2) and in
    two blocks of one leaf (lane 1 of each), the first in BVH order wins, as the sequential rule
    says; built by either builder (equal centroids keep the caller's order) that is the lower
    caller index, the float64 brute force's choice too."""
    base = _patch(rng, 4)
    base[2] = base[0]
    origins, directions = _down_rays(rng, 2000)
    on_both = _sequential(base[:1], origins, directions)[1] >= 0
    assert on_both.mean() > 0.1
    for method in ("lbvh", "sah"):
        bvh = build(base.reshape(-1, 3), np.arange(12).reshape(4, 3), method=method, queue=queue)
        hits = cast(bvh, origins, directions, queue=queue)
        _, k64, _ = reference.cast_nearest(base.reshape(-1, 3, 3), origins, directions)
        assert (hits.triangle[on_both] != 2).all()
        nearest_is_copy = on_both & (k64 == 0)
        assert nearest_is_copy.any() and (hits.triangle[nearest_is_copy] == 0).all()
    # BVH order chosen by hand: rows [copy, other, original, other] are caller triangles 2, 1, 0, 3
    bvh = _one_leaf(base[[2, 1, 0, 3]], ids=[2, 1, 0, 3])
    hits = cast(bvh, origins, directions, queue=queue)
    _, row, _ = _sequential(base[[2, 1, 0, 3]], origins, directions)
    assert np.array_equal(hits.triangle, np.where(row >= 0, np.array([2, 1, 0, 3])[row], -1))
    assert (hits.triangle[on_both & (row == 0)] == 2).all() and not (row == 2).any()
    # two blocks: rows 1 and 5 identical, the first block's lane wins
    eight = _patch(rng, 8)
    eight[5] = eight[1]
    bvh = _one_leaf(eight)
    hits = cast(bvh, origins, directions, queue=queue)
    t, row, b = _sequential(eight, origins, directions)
    assert np.array_equal(hits.triangle, row) and (row == 1).any() and not (row == 5).any()
    assert _same(queue, hits.t, t)


def _fallback_case(rng):
    """A vertical ray down through the origin and a leaf of four triangles below it (the ray's
    sheared coordinates are then the world's y and x, exactly). Lanes 0 and 1 share the edge B C
    of z = −1, B = (1 + e, 1), C = (−1 − 2e, −1 − e) with e = 2⁻²³, which passes e²/|BC| from the
    ray on lane 1's side: B.x·C.y rounds to C.x·B.y, so both lanes' edge function over B C is
    exactly 0 in float, and only its recomputation in double (exact: ±e²) puts the ray outside
    lane 0 and inside lane 1. Lane 2 is a random triangle around the ray in front of them (z in
    −0.5 .. −0.2), its edge functions nonzero (left in float); lane 3 lies far away."""
    e = 2.0**-23
    b, c = [1 + e, 1, -1], [-1 - 2 * e, -1 - e, -1]
    lane0 = [1, -1, -1, *b, *c]  # its third vertex on the far side of B C from the ray
    lane1 = [-1, 1, -1, *c, *b]  # across B C, around the ray
    angles = rng.uniform(0, 2 * np.pi) + np.arange(3) * 2 * np.pi / 3 + rng.uniform(-0.3, 0.3, 3)
    radii = rng.uniform(0.3, 1.5, 3)
    z = rng.uniform(-0.5, -0.2) + rng.uniform(-0.05, 0.05, 3)
    front = np.stack([radii * np.cos(angles), radii * np.sin(angles), z], 1).ravel()
    far = [10, 10, -1, 11, 10, -1, 10, 11, -1]
    return np.array([lane0, lane1, front, far], F32)


def test_the_double_fallback_decides_per_lane(queue, rng):
    """A ray exactly beside a shared edge whose float edge functions are exactly 0: the double
    fallback must run for those lanes, and only for them. Without the triangle in front the ray
    hits lane 1 (never slips through B C, never takes lane 0, as the float64 brute force says);
    with it, it hits the front triangle, whose results stay the float ones: every ray bit for bit
    the sequential float32 test."""
    origin, direction = np.array([[0, 0, 1]], F32), np.array([[0, 0, -1]], F32)
    for _ in range(40):
        leaf = _fallback_case(rng)
        bx, by, cx, cy = (np.float32(v) for v in (leaf[0, 3], leaf[0, 4], leaf[0, 6], leaf[0, 7]))
        assert bx * cy - by * cx == 0 and np.float64(bx) * cy - np.float64(by) * cx != 0  # the set-up
        for rows, winner in (([0, 1, 2, 3], 2), ([0, 1, 3], 1)):
            bvh = _one_leaf(leaf[rows])
            hits = cast(bvh, origin, direction, queue=queue)
            t, row, bary = _sequential(leaf[rows], origin, direction)
            assert rows[row[0]] == winner and hits.triangle[0] == row[0]
            assert _same(queue, hits.t, t) and _same(queue, hits.barycentric, bary)
            t64, k64, _ = reference.cast_nearest(leaf[rows].reshape(-1, 3, 3), origin, direction)
            assert k64[0] == row[0] and abs(t64[0] - hits.t[0]) <= 1e-6
            assert occluded(bvh, origin, direction, queue=queue)[0]


@pytest.mark.parametrize("method", ["sah", "lbvh"])
def test_kernel_is_the_sequential_test_on_random_rays(queue, rng, method):
    """Random rays at a torus: every hit's t and barycentrics are the float32 sequential test's
    bits, and its triangle too but where two triangles give that same t (a ray through a shared
    edge, where the traversal order between leaves decides); occlusion agrees."""
    mesh = tessellate_torus(6.0, 2.0, segments=(36, 16))
    bvh = build(mesh.positions, mesh.indices, method=method, queue=queue)
    origins = rng.normal(size=(1500, 3))
    origins = (origins * 20 / np.linalg.norm(origins, axis=1, keepdims=True)).astype(F32)
    directions = (rng.uniform(-9, 9, (1500, 3)) * [1, 1, 0.3] - origins).astype(F32)
    hits = cast(bvh, origins, directions, queue=queue)
    t, row, bary = _sequential(bvh.triangles, origins, directions)
    assert 0.3 < (row >= 0).mean() < 0.9
    assert _same(queue, hits.t, t)
    same = hits.triangle == np.where(row >= 0, bvh.triangle_ids[row], -1)
    assert same.mean() > 0.999
    assert _same(queue, hits.barycentric[same], bary[same])
    assert np.array_equal(occluded(bvh, origins, directions, queue=queue), row >= 0)
