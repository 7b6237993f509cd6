"""NumPy reference ray caster: every ray against every triangle, for clarity, not speed.

The triangle test is the watertight one of Woop, Benthin and Wald (JCGT 2013), as in
``kernels/raycast.cl``, but evaluated in float64 throughout and without any hierarchy, so it
checks both the kernel's traversal and its float32 arithmetic. Use it on small scenes
(rays × triangles pairs are tested in chunks).
"""

from __future__ import annotations

import numpy as np

#: Ray-triangle pairs evaluated per chunk (bounds the memory of one step).
CHUNK_PAIRS = 2_000_000


def _shear(directions):
    """Per ray: the axis permutation (kx, ky, kz) and shear (Sx, Sy, Sz) of the watertight test."""
    a = np.abs(directions)
    kz = np.where((a[:, 0] >= a[:, 1]) & (a[:, 0] >= a[:, 2]), 0, np.where(a[:, 1] >= a[:, 2], 1, 2))
    kx = (kz + 1) % 3
    ky = (kx + 1) % 3
    rows = np.arange(len(directions))
    negative = directions[rows, kz] < 0
    kx, ky = np.where(negative, ky, kx), np.where(negative, kx, ky)
    axes = np.stack([kx, ky, kz], axis=1)
    d = np.take_along_axis(directions, axes, axis=1)
    shear = np.stack([d[:, 0] / d[:, 2], d[:, 1] / d[:, 2], 1.0 / d[:, 2]], axis=1)
    return axes, shear


def cast_nearest(triangles, origins, directions, *, tmin=0.0, tmax: float | np.ndarray = np.inf):
    """Nearest hit of each ray among all triangles.

    Parameters
    ----------
    triangles : (F, 3, 3) array_like
        Vertices of each triangle.
    origins, directions : (R, 3) array_like
    tmin : float
    tmax : float or (R,) array_like

    Returns
    -------
    t : (R,) float32, −1 on a miss
    triangle : (R,) int32, −1 on a miss
    barycentric : (R, 2) float32, (b1, b2) weights of vertices 1 and 2 (0 on a miss)
    """
    triangles = np.asarray(triangles, dtype=np.float64)
    origins = np.asarray(origins, dtype=np.float64)
    directions = np.asarray(directions, dtype=np.float64)
    rays = len(origins)
    tmax = np.broadcast_to(np.asarray(tmax, dtype=np.float64), (rays,))
    best_t = tmax.copy()
    best_triangle = np.full(rays, -1, np.int64)
    best_b = np.zeros((rays, 2))
    axes, shear = _shear(directions)
    step = max(1, CHUNK_PAIRS // max(1, len(triangles)))
    for start in range(0, rays, step):
        part = slice(start, start + step)
        o, ax, s = origins[part], axes[part], shear[part]
        # (r, F, 3 vertices, 3 permuted coordinates)
        relative = triangles[np.newaxis] - o[:, np.newaxis, np.newaxis, :]
        index = np.broadcast_to(ax[:, np.newaxis, np.newaxis, :], relative.shape)
        p = np.take_along_axis(relative, index, axis=3)
        sx, sy, sz = (s[:, i, np.newaxis, np.newaxis] for i in range(3))
        x = p[..., 0] - sx * p[..., 2]
        y = p[..., 1] - sy * p[..., 2]
        z = sz * p[..., 2]
        (ax_, bx, cx), (ay, by, cy) = (x[..., i] for i in range(3)), (y[..., i] for i in range(3))
        u = cx * by - cy * bx
        v = ax_ * cy - ay * cx
        w = bx * ay - by * ax_
        inside = ~(((u < 0) | (v < 0) | (w < 0)) & ((u > 0) | (v > 0) | (w > 0)))
        det = u + v + w
        inside &= det != 0
        safe = np.where(inside, det, 1.0)
        t = (u * z[..., 0] + v * z[..., 1] + w * z[..., 2]) / safe
        inside &= (t > tmin) & (t < best_t[part, np.newaxis])
        t = np.where(inside, t, np.inf)
        nearest = np.argmin(t, axis=1)
        rows = np.arange(len(o))
        t_near = t[rows, nearest]
        found = np.isfinite(t_near)
        sel = np.flatnonzero(found) + start
        best_t[sel] = t_near[found]
        best_triangle[sel] = nearest[found]
        best_b[sel, 0] = (v / safe)[rows, nearest][found]
        best_b[sel, 1] = (w / safe)[rows, nearest][found]
    hit = best_triangle >= 0
    return (
        np.where(hit, best_t, -1).astype(np.float32),
        best_triangle.astype(np.int32),
        np.where(hit[:, None], best_b, 0).astype(np.float32),
    )


def _clz64(x):
    """Leading zero bits of uint64 values (64 for zero), exactly (no float rounding)."""
    x = np.asarray(x, np.uint64).copy()
    n = np.zeros(x.shape, np.int64)
    for bits in (32, 16, 8, 4, 2, 1):
        top_clear = (x >> np.uint64(64 - bits)) == 0
        n += np.where(top_clear, bits, 0)
        x = np.where(top_clear, x << np.uint64(bits), x)
    return n + (x == 0)


def karras_hierarchy(keys):
    """The binary radix tree over sorted distinct 64-bit keys (Karras, HPG 2012, §4), every
    internal node at once (the searches vectorized).

    Internal node i (0 .. n−2; 0 is the root) covers sorted leaves first .. last; its children are
    internal nodes (index ≥ 0) or leaves (−1 − leaf index). δ(i, j) is the common prefix length of
    keys i and j (−1 outside 0 .. n−1). Returns ``(left, right, first, last)``, int64 arrays.
    """
    keys = np.asarray(keys, np.uint64)
    n = len(keys)
    i = np.arange(n - 1, dtype=np.int64)

    def delta(a, b):
        valid = (b >= 0) & (b < n)
        return np.where(valid, _clz64(keys[a] ^ keys[np.clip(b, 0, n - 1)]), -1)

    d = np.sign(delta(i, i + 1) - delta(i, i - 1))
    delta_min = delta(i, i - d)
    lmax = np.full(n - 1, 2, np.int64)
    grow = delta(i, i + lmax * d) > delta_min
    while grow.any():
        lmax = np.where(grow, lmax * 2, lmax)
        grow &= delta(i, i + lmax * d) > delta_min
    length = np.zeros(n - 1, np.int64)
    t = lmax // 2
    while (t >= 1).any():
        step = (t >= 1) & (delta(i, i + (length + t) * d) > delta_min)
        length = np.where(step, length + t, length)
        t //= 2
    j = i + length * d
    delta_node = delta(i, j)
    split = np.zeros(n - 1, np.int64)
    active = np.ones(n - 1, bool)
    divisor = 2
    while active.any():
        t = (length + divisor - 1) // divisor
        step = active & (delta(i, i + (split + t) * d) > delta_node)
        split = np.where(step, split + t, split)
        active &= t > 1
        divisor *= 2
    gamma = i + split * d + np.minimum(d, 0)
    first, last = np.minimum(i, j), np.maximum(i, j)
    left = np.where(first == gamma, -1 - gamma, gamma)
    right = np.where(last == gamma + 1, -1 - (gamma + 1), gamma + 1)
    return left, right, first, last
