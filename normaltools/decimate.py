"""A low mesh made from the high one: quadric-error edge collapses by fast-simplification (Sven
Forstmann's Fast-Quadric-Mesh-Simplification; PyPI ``fast-simplification``, MIT, NumPy only,
about 1 MB), and the triangle count a view needs ("model no more than a scene needs";
docs/bake.md "No low mesh: --decimate").

Why this simplifier: pymeshlab (GPL, ≈ 100 MB with Qt) and open3d (≈ 400 MB) simplify as well
(both offer quadric collapses) but bring a GUI stack or a whole 3-D toolkit for one function;
fast-simplification is the same algorithm family (Garland–Heckbert quadrics) in one small
extension, reaches a requested count exactly or within a few triangles, and took a 147k-triangle
torus to 5k in 0.29 s (one run on the shared 2-core machine, load 1.4).

The mesh is welded by position first (``frames.position_weld``) so that seams and hard edges do
not become borders the collapses must keep; the result has positions and triangles only (the
bake gives it smooth normals and ``unwrap`` its uv).

``auto_triangle_count`` chooses the count from the surface's curvature: a flat triangle of edge h
on a surface of curvature κ is off it by at most ≈ κh²/6 (at its centroid, circumradius h/√3),
so an error ε allows h² = 6ε/κ and the surface needs, with equilateral triangles of area
(√3/4)h² sized to the local curvature, F = 2/(3√3·ε) · ∫ κ dA triangles. The error allowed is
what projects to ``pixel_error`` pixels at ``view_distance`` with a vertical field of view
``fov`` on an image ``size`` pixels high: ε = pixel_error · 2·d·tan(fov/2) / size.
"""

from __future__ import annotations

import math

import numpy as np

from .choices import DECIMATE_VIEW
from .errors import InvalidDataError, UsageError
from .frames import Mesh, position_weld, smooth_normals

__all__ = [
    "decimate",
    "auto_triangle_count",
    "edge_curvature",
    "MIN_TRIANGLES",
    "DEFAULT_FOV",
    "DEFAULT_PIXEL_ERROR",
    "DEFAULT_VIEW_SIZE",
    "DEFAULT_VIEW_DISTANCE",
]

#: The fewest triangles ``auto_triangle_count`` returns (a box's 12).
MIN_TRIANGLES = 12
#: Default vertical field of view of ``auto_triangle_count``, degrees (``choices.DECIMATE_VIEW``).
DEFAULT_FOV = DECIMATE_VIEW["fov"]
#: Default error allowed on screen, pixels.
DEFAULT_PIXEL_ERROR = DECIMATE_VIEW["pixel_error"]
#: Default image height, pixels.
DEFAULT_VIEW_SIZE = int(DECIMATE_VIEW["size"])
#: Default view distance, in bounding-box diagonals of the mesh (the whole mesh in view at 60°).
DEFAULT_VIEW_DISTANCE = 1.0


def _welded(mesh):
    positions = np.asarray(mesh.positions)
    indices = np.asarray(mesh.indices, np.int64).reshape(-1, 3)
    classes, welded = np.unique(position_weld(positions), return_inverse=True)
    return positions[classes], welded[indices]


def decimate(mesh: Mesh, triangles: int) -> Mesh:
    """``mesh`` simplified to about ``triangles`` triangles (quadric edge collapses).

    Parameters
    ----------
    mesh : Mesh
    triangles : int
        The count wanted, ≥ 1; at or above the mesh's own count the welded mesh is returned.

    Returns
    -------
    Mesh
        Positions (the input's dtype) and triangles; no normals, uv or tangents. Triangles that
        collapsed to a line are removed, as are vertices no triangle uses.
    """
    if isinstance(triangles, bool) or not isinstance(triangles, (int, np.integer)) or triangles < 1:
        raise UsageError(f"the triangle count must be a whole number >= 1, not {triangles!r}")
    positions, indices = _welded(mesh)
    if len(indices) == 0:
        raise InvalidDataError("the mesh has no triangles to decimate")
    if triangles < len(indices):
        import fast_simplification

        simplified = fast_simplification.simplify(
            np.asarray(positions, np.float64), indices.astype(np.int32), target_count=int(triangles)
        )
        points, faces = simplified[0], simplified[1]
        positions = np.asarray(points).astype(np.asarray(mesh.positions).dtype)
        indices = np.asarray(faces, np.int64).reshape(-1, 3)
    keep = (indices[:, 0] != indices[:, 1]) & (indices[:, 1] != indices[:, 2]) & (indices[:, 2] != indices[:, 0])
    indices = indices[keep]
    used, compact = np.unique(indices, return_inverse=True)
    if len(indices) == 0:
        raise InvalidDataError(f"decimating to {triangles} triangles left none")
    return Mesh(positions=np.ascontiguousarray(positions[used]), indices=compact.reshape(-1, 3).astype(np.int32))


def edge_curvature(mesh: Mesh) -> np.ndarray:
    """The largest normal curvature seen along each vertex's edges, ``max |n_i − n_j| / |x_i − x_j|``
    with the smooth (welded, area-weighted) normals: an estimate of κ_max in 1/length, one per
    vertex of the welded mesh (``(W,)`` float64; 0 for isolated vertices)."""
    positions, indices = _welded(mesh)
    positions = np.asarray(positions, np.float64)
    normals = np.asarray(smooth_normals(positions, indices), np.float64)
    edges = np.concatenate([indices[:, [0, 1]], indices[:, [1, 2]], indices[:, [2, 0]]])
    length = np.linalg.norm(positions[edges[:, 0]] - positions[edges[:, 1]], axis=1)
    turn = np.linalg.norm(normals[edges[:, 0]] - normals[edges[:, 1]], axis=1)
    value = np.where(length > 0, turn / np.where(length > 0, length, 1.0), 0.0)
    curvature = np.zeros(len(positions))
    np.maximum.at(curvature, edges[:, 0], value)
    np.maximum.at(curvature, edges[:, 1], value)
    return curvature


def auto_triangle_count(
    mesh: Mesh,
    *,
    view_distance=None,
    fov=DEFAULT_FOV,
    pixel_error=DEFAULT_PIXEL_ERROR,
    size=DEFAULT_VIEW_SIZE,
) -> int:
    """The fewest triangles whose geometric error projects below ``pixel_error`` pixels.

    ``F = 2/(3√3·ε) · Σ_v κ_v A_v`` (module docstring) with κ_v = ``edge_curvature``, A_v a third
    of the area of the vertex's triangles, and ε = pixel_error · 2·view_distance·tan(fov/2)/size;
    clipped to [``MIN_TRIANGLES``, the mesh's own count].

    Parameters
    ----------
    mesh : Mesh
        The detailed mesh.
    view_distance : float, optional
        From the camera to the mesh, in its units; default ``DEFAULT_VIEW_DISTANCE`` (1) times
        its bounding-box diagonal.
    fov : float
        Vertical field of view, degrees (default 60).
    pixel_error : float
        The error allowed, pixels (default 1).
    size : int
        The image height, pixels (default 1080).

    Returns
    -------
    int
    """
    positions, indices = _welded(mesh)
    positions = np.asarray(positions, np.float64)
    if view_distance is None:
        diagonal = float(np.linalg.norm(positions.max(axis=0) - positions.min(axis=0))) if len(positions) else 0.0
        view_distance = DEFAULT_VIEW_DISTANCE * diagonal
    for name, value in (("view_distance", view_distance), ("pixel_error", pixel_error)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise UsageError(f"{name} must be a positive number, not {value!r}")
        if not (math.isfinite(value) and value > 0):
            raise UsageError(f"{name} must be a positive finite number, not {value!r}")
    if isinstance(fov, bool) or not isinstance(fov, (int, float, np.integer, np.floating)) or not 0 < fov < 180:
        raise UsageError(f"fov must be an angle in degrees between 0 and 180, not {fov!r}")
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
        raise UsageError(f"size must be a whole number of pixels >= 1, not {size!r}")
    error = pixel_error * 2 * view_distance * math.tan(math.radians(fov) / 2) / size
    corner = positions[indices]
    area = 0.5 * np.linalg.norm(np.cross(corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0]), axis=1)
    vertex_area = np.bincount(indices.reshape(-1), weights=np.repeat(area / 3, 3), minlength=len(positions))
    integral = float(np.sum(edge_curvature(mesh) * vertex_area))
    count = 2 / (3 * math.sqrt(3) * error) * integral
    return int(min(max(math.ceil(count), MIN_TRIANGLES), len(indices))) if len(indices) else 0
