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


def cast_nearest(triangles, origins, directions, *, tmin=0.0, tmax=np.inf):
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
    return (np.where(hit, best_t, -1).astype(np.float32), best_triangle.astype(np.int32),
            np.where(hit[:, None], best_b, 0).astype(np.float32))
