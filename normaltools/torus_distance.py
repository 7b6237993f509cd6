"""The exact distance from points to a torus, for measuring how far a tessellation or a ray hit
strays from the surface (``measure_torus_error``, ``render.torus_segments_for_camera``,
``render.verify_torus_tessellation``) on either backend.

NumPy only (no OpenCL runtime); tests/test_torus.py holds it against the closed form (points
moved along the analytic normal by a known offset).
"""

from __future__ import annotations

import numpy as np

__all__ = ["distance_to_torus"]


def distance_to_torus(points, *, major, minor):
    """Unsigned distance from points to the torus surface: | √((ρ − M)² + z²) − N |, ρ = √(x² + y²).

    Exact: the nearest point of the tube's centre circle is (M x/ρ, M y/ρ, 0) (any point of it
    when ρ = 0), and the surface is the sphere of radius N swept along that circle.

    Parameters
    ----------
    points : (..., 3) array_like

    Returns
    -------
    (...) ndarray, float64
    """
    points = np.asarray(points, dtype=np.float64)
    rho = np.hypot(points[..., 0], points[..., 1])
    return np.abs(np.hypot(rho - major, points[..., 2]) - minor)
