"""Baking in NumPy: the uv rasterizer with conservative coverage, the per-texel frame change (the
exact inverse of the shading rule); ``kernels/bake.cl`` implements the per-texel
frame change independently. (The padding around the islands, a host step of both backends, is
``normaltools.dilation``.)

Texel (row, col) of a W × H map covers the square [col, col + 1] × [row, row + 1] in pixel
coordinates ``x = u·W``, ``y = (1 − v)·H`` (row 0 at the top, v up) and its centre is uv
``((col + ½)/W, 1 − (row + ½)/H)``, the convention of the shading's texture lookup.
"""

from __future__ import annotations

import numpy as np

#: |det| of the per-pixel frame below which it is singular: the texel gets the flat normal.
SINGULAR_FRAME = 1e-12
#: (triangle, texel) pairs tested per batch by the rasterizer.
RASTER_CHUNK = 1 << 22
#: Tangent-space components smaller than this (2^-19, float32 noise of the frame solve, far
#: below one 16-bit step) are set to 0 before normalizing, so that a flat result encodes as
#: (128, 128, 255) rather than flickering to 127 on the sign of the noise.
FLAT_SNAP = 2.0**-19


def _edge_terms(a, b, c):
    """Signed doubled areas of (a, b, c) per row: positive when counter-clockwise in (x, y)."""
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])


def rasterize_uv(uv, indices, width, height):
    """Which triangle each texel samples, with conservative coverage.

    A texel is covered when its square overlaps a triangle's uv footprint with positive area
    (separating axes: the two square axes and the three edge normals). It samples the triangle
    that contains its centre (the lowest index where several do), else the triangle nearest to
    its centre, at the nearest point (clamped barycentrics): border texels take the value at the
    island's edge, not an extrapolation.

    Returns
    -------
    triangle : (H, W) int32, −1 where uncovered
    barycentric : (H, W, 2) float64 (b1, b2) of the sample point
    """
    uv = np.asarray(uv, np.float64)
    tri = uv[np.asarray(indices)]  # (F, 3, 2)
    pixel = np.stack([tri[..., 0] * width, (1.0 - tri[..., 1]) * height], axis=-1)
    area = _edge_terms(pixel[:, 0], pixel[:, 1], pixel[:, 2])
    usable = np.abs(area) > 1e-18
    lower = np.floor(pixel.min(axis=1)).astype(np.int64)
    upper = np.ceil(pixel.max(axis=1)).astype(np.int64)
    col0 = np.clip(lower[:, 0], 0, width)
    col1 = np.clip(upper[:, 0], 0, width)
    row0 = np.clip(lower[:, 1], 0, height)
    row1 = np.clip(upper[:, 1], 0, height)
    ncols = np.where(usable, np.maximum(col1 - col0, 0), 0)
    nrows = np.where(usable, np.maximum(row1 - row0, 0), 0)
    counts = ncols * nrows
    triangle_out = np.full((height, width), -1, np.int32)
    bary_out = np.zeros((height, width, 2), np.float64)
    best = np.full((height, width), np.inf)
    total = int(counts.sum())
    if total == 0:
        return triangle_out, bary_out
    chunk = RASTER_CHUNK
    faces_all = np.repeat(np.arange(len(tri)), counts)
    offsets = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    for start in range(0, total, chunk):
        f = faces_all[start : start + chunk]
        k = offsets[start : start + chunk]
        col = col0[f] + k % ncols[f]
        row = row0[f] + k // ncols[f]
        p = pixel[f]
        orient = np.sign(area[f])
        # separating axes of the three edges: the square's farthest corner on the inner side
        overlap = np.ones(len(f), bool)
        for i in range(3):
            a, b = p[:, i], p[:, (i + 1) % 3]
            nx = -(b[:, 1] - a[:, 1]) * orient  # inward normal for either winding
            ny = (b[:, 0] - a[:, 0]) * orient
            cx = np.where(nx > 0, col + 1.0, col)
            cy = np.where(ny > 0, row + 1.0, row)
            overlap &= (cx - a[:, 0]) * nx + (cy - a[:, 1]) * ny > 0
        f, col, row, p = f[overlap], col[overlap], row[overlap], p[overlap]
        center = np.stack([col + 0.5, row + 0.5], axis=1)
        b1, b2, distance = _closest_barycentric(p, center)
        key = row * width + col
        # keep, per texel, the nearest triangle (lowest index on ties): the smallest distance,
        # then the smallest triangle among the pairs at that distance (ufunc.at, no sort)
        flat_best = best.reshape(-1)
        flat_tri = triangle_out.reshape(-1)
        flat_bary = bary_out.reshape(-1, 2)
        old_best = flat_best.copy()
        np.minimum.at(flat_best, key, distance)
        at_best = distance == flat_best[key]
        # a texel keeps its owner from an earlier chunk only if no nearer triangle came now
        candidate = np.where((flat_tri >= 0) & (flat_best == old_best), flat_tri, np.iinfo(np.int32).max).astype(
            np.int64
        )
        previous = candidate.copy()
        np.minimum.at(candidate, key[at_best], f[at_best])
        winner = at_best & (f == candidate[key]) & (f < previous[key])
        kk = key[winner]
        flat_tri[kk] = f[winner]
        flat_bary[kk, 0] = b1[winner]
        flat_bary[kk, 1] = b2[winner]
    return triangle_out, bary_out


def _closest_barycentric(p, center):
    """(b1, b2, distance) of the point of each triangle ``p`` (R, 3, 2) nearest to ``center``."""
    a, b, c = p[:, 0], p[:, 1], p[:, 2]
    area = _edge_terms(a, b, c)
    w1 = _edge_terms(a, center, c) / area  # weight of b
    w2 = _edge_terms(a, b, center) / area  # weight of c
    w0 = 1.0 - w1 - w2
    inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
    b1, b2 = w1.copy(), w2.copy()
    distance = np.zeros(len(p))
    out = ~inside
    if out.any():
        best = np.full(out.sum(), np.inf)
        bb1 = np.zeros(out.sum())
        bb2 = np.zeros(out.sum())
        q = center[out]
        corners = p[out]
        for i in range(3):
            s, e = corners[:, i], corners[:, (i + 1) % 3]
            d = e - s
            t = np.clip(((q - s) * d).sum(1) / np.maximum((d * d).sum(1), 1e-300), 0.0, 1.0)
            point = s + t[:, None] * d
            delta = q - point
            dist = np.sqrt(delta[:, 0] * delta[:, 0] + delta[:, 1] * delta[:, 1])
            weights = np.zeros((len(q), 3))
            weights[np.arange(len(q)), i] = 1.0 - t
            weights[np.arange(len(q)), (i + 1) % 3] += t
            take = dist < best
            best = np.where(take, dist, best)
            bb1 = np.where(take, weights[:, 1], bb1)
            bb2 = np.where(take, weights[:, 2], bb2)
        b1[out], b2[out], distance[out] = bb1, bb2, best
    return b1, b2, distance


def _frame(vn, vt, w):
    """Columns vT, B = w·cross(vN, vT), vN of the per-pixel frame (the shading rule)."""
    b = w[:, None] * np.cross(vn, vt)
    return np.stack([vt, b, vn], axis=2)  # (R, 3, 3): columns


def object_to_tangent(n, vn, vt, w):
    """``n_t ∝ [vT B vN]⁻¹ · n`` normalized, float64 solve; (R, 3) and ``singular`` (R,) bool.

    Singular frames (|det| <= SINGULAR_FRAME) and zero results give the flat normal (0, 0, 1).
    """
    n, vn, vt = (np.asarray(x, np.float64) for x in (n, vn, vt))
    w = np.asarray(w, np.float64)
    frame = _frame(vn, vt, w)
    det = np.linalg.det(frame)
    singular = ~(np.abs(det) > SINGULAR_FRAME)
    safe = np.where(singular[:, None, None], np.eye(3), frame)
    solved = np.linalg.solve(safe, n[..., None])[..., 0]
    scale = np.max(np.abs(solved), axis=1, keepdims=True)
    solved = np.where(np.abs(solved) < FLAT_SNAP * scale, 0.0, solved)
    length = np.linalg.norm(solved, axis=1)
    singular |= ~(length > 0)
    result = solved / np.where(length > 0, length, 1.0)[:, None]
    result[singular] = (0.0, 0.0, 1.0)
    return result.astype(np.float32), singular


def tangent_to_object(n_t, vn, vt, w):
    """The shading rule: ``normalize(x·vT + y·B + z·vN)``; zero results give normalize(vN)."""
    n_t, vn, vt = (np.asarray(x, np.float64) for x in (n_t, vn, vt))
    w = np.asarray(w, np.float64)
    world = np.einsum("rij,rj->ri", _frame(vn, vt, w), n_t)
    length = np.linalg.norm(world, axis=1)
    bad = ~(length > 0)
    result = world / np.where(bad, 1.0, length)[:, None]
    fallback = vn / np.maximum(np.linalg.norm(vn, axis=1), 1e-300)[:, None]
    result[bad] = fallback[bad]
    return result.astype(np.float32), bad


def high_normals_at(normals, indices, triangle, barycentric):
    """The high mesh's vertex normals interpolated at hits and normalized (R, 3) float64."""
    corners = np.asarray(indices)[np.maximum(triangle, 0)]
    b1 = barycentric[:, 0:1].astype(np.float64)
    b2 = barycentric[:, 1:2].astype(np.float64)
    v = np.asarray(normals, np.float64)[corners]
    n = (1 - b1 - b2) * v[:, 0] + b1 * v[:, 1] + b2 * v[:, 2]
    length = np.linalg.norm(n, axis=1)
    return n / np.where(length > 0, length, 1.0)[:, None], ~(length > 0)
