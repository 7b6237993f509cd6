"""NumPy reference for torus displacement: the ground truth ``kernels/displacement.cl`` is tested against.

Written for clarity, not speed (docs/conventions.md, "Displacement"). A vertex at (s, t) with
uv = (a s, b t) moves along the normal by ``H = k·h(u, v)``: ``P' = P + H N``. With
A_s = 1 + H κ_s, A_t = 1 + H κ_t (κ_s = cos 2πt/(M + N cos 2πt), κ_t = 1/N) and g_s = H_s/|P_s|,
g_t = H_t/|P_t| (H_s, H_t the parameter derivatives of H), the partials are P'_s = A_s P_s + H_s N and
P'_t = A_t P_t + H_t N, so

    P'_s × P'_t / (|P_s| |P_t|) = A_s A_t N − A_s g_t B − A_t g_s T,

the closed form ``N' ∝ N − g_s/A_s T − g_t/A_t B`` multiplied by A_s A_t. That product form is
used: it is the same direction where the surface does not fold (A_s, A_t > 0), and where it does
(A ≤ 0: flagged) it is still the true geometric normal of the folded surface. A normal of length at most
``COLLAPSE_TOLERANCE`` (the surface collapsed: 1 + H κ ≈ 0 with a flat height) is round-off and
falls back to the undisplaced N (flagged). The new tangent is the displaced surface's own
+u direction, sign(a)·P'_s/|P_s| = sign(a)(A_s T + g_s N), Gram–Schmidt re-orthogonalized to N'
(which only removes round-off: P'_s ⟂ N'). Re-orthogonalizing the old T instead would tilt it
towards B by a second-order g_s·g_t term, away from the uv direction a renderer expects.

The height h is reconstructed from the texels as a periodic uniform cubic B-spline whose control
points are the texels, at the texel centres: C², so the closed-form normal exists everywhere
(bilinear heights have kinks). It approximates rather than interpolates: at a texel centre its
value is [1 4 1]/6 of the texels each way (slightly smoothing) and its derivative the central
difference, smoothed across by [1 4 1]/6. Texel coordinates follow docs/conventions.md: column
x = u W − 0.5, row y = (1 − v) H − 0.5 (v up, row 0 at the top), indices wrap (repeat). So
∂h/∂u = W ∂h/∂x and ∂h/∂v = −H ∂h/∂y.

Prefiltering the height map to the vertex spacing is a host step of both backends:
``normaltools.height_prefilter``.
"""

from __future__ import annotations

import numpy as np

from . import frames as reference_frames
from . import torus as reference_torus

#: The product form measures the displaced area element against the undisplaced one; below this
#: the surface has collapsed (to a curve or a point) and N' is round-off: use N instead.
COLLAPSE_TOLERANCE = 1e-6


def bspline_weights(fraction):
    """Cubic B-spline weights and their derivatives for taps at −1, 0, +1, +2 around floor(x).

    Returns
    -------
    weights, derivatives : (4, ...) ndarray
    """
    f = fraction
    one = 1 - f
    weights = np.stack([one**3, 3 * f**3 - 6 * f**2 + 4, -3 * f**3 + 3 * f**2 + 3 * f + 1, f**3]) / 6
    derivatives = np.stack([-(one**2), 3 * f**2 - 4 * f, -3 * f**2 + 2 * f + 1, f**2]) / 2
    return weights, derivatives


def sample_height(height, u, v):
    """The periodic cubic B-spline of a height map and its uv derivatives at (u, v).

    Parameters
    ----------
    height : (H, W) ndarray, float
    u, v : (...) ndarray
        Texture coordinates (v up); any values, the map repeats.

    Returns
    -------
    h, h_u, h_v : (...) ndarray, the dtype of ``height``
    """
    rows, columns = height.shape
    x = u * columns - 0.5
    y = (1 - v) * rows - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    wx, dx = bspline_weights(x - x0)
    wy, dy = bspline_weights(y - y0)
    h = np.zeros_like(x)
    h_x = np.zeros_like(x)
    h_y = np.zeros_like(x)
    for m in range(4):
        row = np.mod(y0.astype(np.int64) + m - 1, rows)
        for n in range(4):
            column = np.mod(x0.astype(np.int64) + n - 1, columns)
            texel = height[row, column]
            h += wy[m] * wx[n] * texel
            h_x += wy[m] * dx[n] * texel
            h_y += dy[m] * wx[n] * texel
    dtype = height.dtype
    return h.astype(dtype), (columns * h_x).astype(dtype), (-rows * h_y).astype(dtype)


def displace_torus_points(parameters, height, *, major, minor, scale, uv_scale):
    """Displaced positions, exact normals and re-orthogonalized tangents at torus parameters.

    Parameters
    ----------
    parameters : (P, 2) ndarray
        (s, t) of each point.
    height : (H, W) ndarray, float (already prefiltered)
    major, minor, scale : float
        M, N and k.
    uv_scale : (float, float)
        (a, b): uv = (a s, b t); the tangent is sign(a)·T.

    Returns
    -------
    positions, normals : (P, 3) ndarray
    tangents : (P, 3) ndarray
        The displaced surface's +u direction sign(a)·P'_s, re-orthogonalized to N' and normalized
        (the Duff vector of N' if it collapses).
    displacement : (P,) ndarray
        H = k·h, the distance moved along N.
    folded : (P,) bool
        Where 1 + H κ_s <= 0 or 1 + H κ_t <= 0 (the surface turns inside out).
    degenerate_normal : (P,) bool
        Where the exact normal had (almost) no length (the undisplaced N was used).
    """
    dtype = height.dtype
    s, t = parameters[:, 0].astype(dtype), parameters[:, 1].astype(dtype)
    a, b = uv_scale
    position, partial_s, partial_t, normal, tangent, bitangent = reference_torus.torus_surface(
        s, t, major=major, minor=minor
    )
    kappa_s, kappa_t = reference_torus.torus_curvatures(t, major=major, minor=minor)
    h, h_u, h_v = sample_height(height, a * s, b * t)
    k = dtype.type(scale)
    displacement = k * h
    derivative_s = k * h_u * dtype.type(a)  # H_s = k ∂h/∂u · du/ds
    derivative_t = k * h_v * dtype.type(b)
    g_s = derivative_s / np.linalg.norm(partial_s, axis=-1)
    g_t = derivative_t / np.linalg.norm(partial_t, axis=-1)
    a_s = 1 + displacement * kappa_s
    a_t = 1 + displacement * kappa_t
    folded = ~((a_s > 0) & (a_t > 0))

    product = (a_s * a_t)[:, None] * normal - (a_s * g_t)[:, None] * bitangent - (a_t * g_s)[:, None] * tangent
    length = np.linalg.norm(product, axis=-1)
    degenerate_normal = ~(length > COLLAPSE_TOLERANCE)
    normals = np.where(degenerate_normal[:, None], normal, product / np.where(degenerate_normal, 1, length)[:, None])

    # The tangent of the displaced surface along +u: sign(a)·P'_s/|P_s| = sign(a)(A_s T + g_s N),
    # projected onto the plane of N' (a no-op but for round-off, since P'_s ⟂ N').
    candidate = np.copysign(dtype.type(1), dtype.type(a)) * (a_s[:, None] * tangent + g_s[:, None] * normal)
    candidate = candidate - np.sum(candidate * normals, -1, keepdims=True) * normals
    candidate = candidate - np.sum(candidate * normals, -1, keepdims=True) * normals
    candidate_length = np.linalg.norm(candidate, axis=-1)
    collapsed = ~(candidate_length > reference_frames.PARALLEL_TOLERANCE)
    fallback, _ = reference_frames.orthonormal_basis(normals)
    tangents = np.where(collapsed[:, None], fallback, candidate / np.where(collapsed, 1, candidate_length)[:, None])

    positions = position + displacement[:, None] * normal
    return (
        positions.astype(dtype),
        normals.astype(dtype),
        tangents.astype(dtype),
        displacement.astype(dtype),
        folded,
        degenerate_normal,
    )
