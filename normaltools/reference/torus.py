"""NumPy reference for the analytic torus: the ground truth ``kernels/torus.cl`` is tested against.

Written for clarity, not speed, straight from docs/conventions.md ("Torus")::

    P(s,t) = ((M + N cos 2πt) cos 2πs, (M + N cos 2πt) sin 2πs, N sin 2πt)     M > N > 0
    P_s    = 2π (M + N cos 2πt) (−sin 2πs, cos 2πs, 0)
    P_t    = 2π N (−sin 2πt cos 2πs, −sin 2πt sin 2πs, cos 2πt)
    N      = (cos 2πs cos 2πt, sin 2πs cos 2πt, sin 2πt)
    T      = P_s / |P_s| = (−sin 2πs, cos 2πs, 0)        B = N × T = P_t / |P_t|

(The lecture notes print ∂y/∂t with cos 2πt and the normal with angles s, t instead of 2πs, 2πt;
both are typos, caught by the finite-difference tests.) Angles are measured in turns and reduced to
a quarter turn before calling ``sin``/``cos``, so quarter turns are exact: N = (0, 0, ±1) on the
circles t = 1/4, 3/4 and the seam s = 1 gives the same bits as s = 0. Results have the floating
dtype of the inputs (float32 at least). Arguments are not validated here: the public functions in
``normaltools.torus`` do that (M > N > 0).
"""

from __future__ import annotations

import numpy as np


def sin_cos_turns(x):
    """``(sin 2πx, cos 2πx)``, exact at every multiple of a quarter turn.

    Parameters
    ----------
    x : (...) ndarray, floating

    Returns
    -------
    sine, cosine : (...) ndarray, the dtype of ``x``
    """
    x = np.asarray(x)
    quarter = np.rint(4 * x)
    rest = x - quarter / 4  # |rest| <= 1/8; exact (Sterbenz) since quarter/4 is close to x
    angle = rest * x.dtype.type(2 * np.pi)
    sine, cosine = np.sin(angle), np.cos(angle)
    which = np.mod(quarter, 4).astype(np.int8)
    # Rotate by which·(π/2): sin(θ + π/2) = cos θ, cos(θ + π/2) = −sin θ, and so on.
    sine_out = np.choose(which, [sine, cosine, -sine, -cosine])
    cosine_out = np.choose(which, [cosine, -sine, -cosine, sine])
    return sine_out.astype(x.dtype), cosine_out.astype(x.dtype)


def torus_surface(s, t, *, major, minor):
    """Position, partial derivatives, normal and frame of the torus at parameters (s, t).

    Parameters
    ----------
    s, t : (...) array_like
        Parameters in turns (broadcast together); 0..1 covers the torus once.
    major, minor : float
        M (centre of the hole to the centre of the tube) and N (tube radius), M > N > 0.

    Returns
    -------
    position, partial_s, partial_t, normal, tangent, bitangent : (..., 3) ndarray
        P, ∂P/∂s, ∂P/∂t, N, T and B; float32 for float32 (or integer) input, float64 for float64.
    """
    s, t = np.broadcast_arrays(np.asarray(s), np.asarray(t))
    dtype = np.result_type(s.dtype, t.dtype, np.float32)
    s, t = s.astype(dtype), t.astype(dtype)
    M, N = dtype.type(major), dtype.type(minor)
    two_pi = dtype.type(2 * np.pi)
    sin_s, cos_s = sin_cos_turns(s)
    sin_t, cos_t = sin_cos_turns(t)
    ring = M + N * cos_t  # distance from the z axis

    position = np.stack([ring * cos_s, ring * sin_s, N * sin_t], axis=-1)
    zero = np.zeros_like(s)
    tangent = np.stack([-sin_s, cos_s, zero], axis=-1)
    bitangent = np.stack([-sin_t * cos_s, -sin_t * sin_s, cos_t], axis=-1)
    normal = np.stack([cos_s * cos_t, sin_s * cos_t, sin_t], axis=-1)
    partial_s = (two_pi * ring)[..., np.newaxis] * tangent
    partial_t = (two_pi * N) * bitangent
    return position, partial_s, partial_t, normal, tangent, bitangent


def torus_curvatures(t, *, major, minor):
    """Normal curvatures along the parameter lines: κ_s = cos 2πt / (M + N cos 2πt), κ_t = 1/N.

    Sign convention: N_s = κ_s P_s and N_t = κ_t P_t (positive where the surface bends away from
    the normal, as on the outer equator).

    Returns
    -------
    kappa_s, kappa_t : (...) ndarray, the dtype of ``t`` (float32 at least)
    """
    t = np.asarray(t)
    dtype = np.result_type(t.dtype, np.float32)
    _, cos_t = sin_cos_turns(t.astype(dtype))
    M, N = dtype.type(major), dtype.type(minor)
    kappa_s = cos_t / (M + N * cos_t)
    kappa_t = np.full_like(kappa_s, 1 / N)
    return kappa_s, kappa_t
