"""The analytic torus, ray cast exactly: the ground truth that tessellated renders are measured
against (NumPy, float64).

A ray is first clipped to the bounding sphere |p| ≤ M + N, then sphere traced with the torus's
exact distance function ``d(p) = √((ρ − M)² + z²) − N`` (ρ = √(x² + y²)): a step of d never passes
through the surface, so the first point found is the nearest hit. Tracing stops within
``TRACE_TOLERANCE`` of the surface, and Newton's method on the implicit function
``g(p) = (|p|² + M² − N²)² − 4M²(x² + y²)`` along the ray then lands on the root (the quartic
itself is never solved: it is ill-conditioned at grazing hits). Newton's point is kept only if it
is nearer the surface than the traced one and within 10⁻³(M + N) of it. The frame is the analytic one of
``torus_surface`` at the hit's (s, t).
"""

from __future__ import annotations

import numpy as np

from ..vectors import unit_or

__all__ = [
    "TRACE_TOLERANCE",
    "MAX_STEPS",
    "NEWTON_STEPS",
    "cast_torus",
    "torus_parameters",
]

#: Sphere tracing stops this close to the surface, relative to M + N.
TRACE_TOLERANCE = 1e-7
#: Most sphere-tracing steps per ray (grazing rays creep along the surface).
MAX_STEPS = 5000
NEWTON_STEPS = 3


def _distance(p, major, minor):
    rho = np.hypot(p[:, 0], p[:, 1])
    return np.hypot(rho - major, p[:, 2]) - minor


def _implicit(p, d, major, minor):
    """g(p) and its derivative along d."""
    r2 = np.sum(p * p, axis=1)
    k = r2 + major * major - minor * minor
    xy2 = p[:, 0] ** 2 + p[:, 1] ** 2
    g = k * k - 4 * major * major * xy2
    gradient = 4 * k[:, None] * p
    gradient[:, :2] -= 8 * major * major * p[:, :2]
    return g, np.sum(gradient * d, axis=1)


def cast_torus(origins, directions, *, major, minor, tmin=0.0, tmax=np.inf):
    """Nearest hits of rays with the torus of radii M > N (z = 0 plane, centred at the origin).

    Parameters
    ----------
    origins, directions : (R, 3) array_like
        Rays o + t·d; d any nonzero length (t is in units of |d|).
    tmin, tmax : float or (R,) array_like

    Returns
    -------
    t : (R,) float64, −1 on a miss
    """
    o = np.asarray(origins, np.float64).reshape(-1, 3)
    d = np.asarray(directions, np.float64).reshape(-1, 3)
    count = len(o)
    length = np.linalg.norm(d, axis=1)
    unit = unit_or(d, min_length=0.0)
    tmin = np.broadcast_to(np.asarray(tmin, np.float64), (count,)) * length
    tmax = np.broadcast_to(np.asarray(tmax, np.float64), (count,)) * length
    radius = major + minor
    # Bounding sphere: |o + s u|² = R², s in units of length.
    b = np.sum(o * unit, axis=1)
    c = np.sum(o * o, axis=1) - radius * radius
    disc = b * b - c
    inside = disc >= 0
    root = np.sqrt(np.where(inside, disc, 0))
    near, far = -b - root, -b + root
    s = np.maximum(near, tmin)
    end = np.minimum(far, tmax)
    active = inside & (s <= end) & (length > 0)
    result = np.full(count, -1.0)
    tolerance = TRACE_TOLERANCE * radius
    index = np.flatnonzero(active)
    s = s[index]
    for _ in range(MAX_STEPS):
        if len(index) == 0:
            break
        p = o[index] + s[:, None] * unit[index]
        distance = _distance(p, major, minor)
        done = distance < tolerance
        if done.any():
            result[index[done]] = s[done]
        s = s + np.where(done, 0, distance)
        keep = ~done & (s <= end[index])
        index, s = index[keep], s[keep]
    # A ray still creeping along the surface after MAX_STEPS (none in the scenes here) is a miss.
    hit = np.flatnonzero(result >= 0)
    traced = result[hit]
    s = traced.copy()
    for _ in range(NEWTON_STEPS):
        p = o[hit] + s[:, None] * unit[hit]
        g, slope = _implicit(p, unit[hit], major, minor)
        s = s - np.where(slope != 0, g / np.where(slope != 0, slope, 1), 0)
    # Keep Newton's root only where it stayed near the traced point and got closer to the surface
    # (at grazing hits the root along the ray lies up to tolerance/cos(angle) away).
    before = np.abs(_distance(o[hit] + traced[:, None] * unit[hit], major, minor))
    after = np.abs(_distance(o[hit] + s[:, None] * unit[hit], major, minor))
    better = np.isfinite(s) & (np.abs(s - traced) < 1e-3 * radius) & (after <= before)
    s = np.where(better, s, traced)
    ok = (s > tmin[hit]) & (s < tmax[hit])
    result[hit] = np.where(ok, s / length[hit], -1)
    return result


def torus_parameters(points, *, major):
    """(s, t) in [0, 1) of points on (or near) the torus."""
    points = np.asarray(points, np.float64)
    s = np.arctan2(points[..., 1], points[..., 0]) / (2 * np.pi)
    rho = np.hypot(points[..., 0], points[..., 1])
    t = np.arctan2(points[..., 2], rho - major) / (2 * np.pi)
    return np.mod(s, 1.0), np.mod(t, 1.0)
