"""Mean curvature of a triangle mesh at its vertices, and the cavity mask a bake derives from it
(docs/bake.md "Curvature and cavity of the high surface").

The mean-curvature normal of Meyer, Desbrun, Schröder and Barr (2003, "Discrete
differential-geometry operators for triangulated 2-manifolds"), at vertex i with one-ring j:

    K(i) = 1 / (2·A_mixed(i)) · Σ_j (cot α_ij + cot β_ij) (x_i − x_j)  =  2·H(i)·n(i)

with α_ij, β_ij the angles opposite edge ij and A_mixed the mixed Voronoi area (the Voronoi
region of i inside each non-obtuse triangle, half the area of a triangle obtuse at i, a quarter
of one obtuse elsewhere). The signed mean curvature is ``H = ½ K·n̂`` with n̂ the vertex normal:
positive where the surface is convex (a sphere of radius R seen from outside: +1/R), in 1/length:
the sign ``normaltools curvature`` gives a normal map (docs/conventions.md "Reading a normal map").

The rules where the formula has no answer (docs/stability.md):

- vertices at one position are welded first (``frames.position_weld``): the copies a uv seam or
  a hard edge made get the one value of the welded surface;
- a triangle with no area (collinear or coincident corners) contributes nothing;
- a boundary vertex (on an edge only one triangle uses) gets the mean of the values of its
  interior one-ring neighbours (the cotangent sum there measures the boundary's bend, not the
  surface's), 0 when it has none;
- a vertex in no triangle, or whose triangles have no area, or whose normal has no direction, gets 0.

Vectorized NumPy in float64 (``np.add.at`` / ``np.bincount``): a one-pass accumulation that is
memory-bound, not worth a kernel next to the bake's ray cast.
"""

from __future__ import annotations

import numpy as np

from .errors import InvalidDataError, UsageError
from .frames import position_weld

__all__ = ["vertex_mean_curvature", "cavity_from_curvature", "default_cavity_scale", "CAVITY_SCALE"]

#: The default cavity scale, as a fraction of the mesh's bounding-box diagonal
#: (``default_cavity_scale``): a crease whose radius of curvature is 1 % of the diagonal is black.
CAVITY_SCALE = 0.01


def _checked(positions, indices):
    positions = np.asarray(positions, np.float64)
    indices = np.asarray(indices)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise UsageError(f"positions must be (V, 3), not {positions.shape}")
    if (
        indices.ndim != 2
        or indices.shape[1] != 3
        or not (np.issubdtype(indices.dtype, np.integer) or indices.size == 0)
    ):
        raise UsageError(f"indices must be (F, 3) integers, not {indices.dtype} {indices.shape}")
    indices = indices.astype(np.int64)
    if indices.size and (indices.min() < 0 or indices.max() >= len(positions)):
        raise InvalidDataError("indices refer to vertices that do not exist")
    if not np.isfinite(positions).all():
        raise InvalidDataError("positions contain NaN or infinite values")
    return positions, indices


def vertex_mean_curvature(positions, indices, normals=None) -> np.ndarray:
    """The signed mean curvature ``H = ½(κ₁ + κ₂)`` at each vertex, in 1/length.

    Parameters
    ----------
    positions : (V, 3) array_like
    indices : (F, 3) array_like of int
        Counter-clockwise seen from outside.
    normals : (V, 3) array_like, optional
        The vertex normals that give the sign (positive where the surface bends away from the
        normal, as a sphere does from its outward normal). Without them, the area-weighted
        normals of the triangles (their winding) about each welded vertex.

    Returns
    -------
    (V,) float32
        Finite everywhere; 0 where there is no surface (module docstring).

    Notes
    -----
    ``K(i) = 1/(2 A_mixed) Σ_j (cot α_ij + cot β_ij)(x_i − x_j)``, ``H = ½ K·n̂`` (Meyer et al. 2003).
    """
    positions, indices = _checked(positions, indices)
    count = len(positions)
    if normals is not None:
        normals = np.asarray(normals, np.float64)
        if normals.shape != positions.shape:
            raise UsageError(f"normals must be {positions.shape} like the positions, not {normals.shape}")
        normals = np.where(np.isfinite(normals), normals, 0.0)
    if count == 0:
        return np.zeros(0, np.float32)
    weld = position_weld(positions)
    classes, welded = np.unique(weld, return_inverse=True)  # welded vertex of each vertex
    class_count = len(classes)
    points = positions[classes]
    faces = welded[indices] if len(indices) else np.zeros((0, 3), np.int64)

    corner = points[faces]  # (F, 3, 3): corner k of each triangle
    # Edge opposite corner k runs from corner k+1 to corner k+2.
    e = [corner[:, (k + 2) % 3] - corner[:, (k + 1) % 3] for k in range(3)]
    cross = np.cross(corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0])
    double_area = np.linalg.norm(cross, axis=1)
    scale = np.max(np.abs(corner.reshape(len(faces), -1)), axis=1) if len(faces) else np.zeros(0)
    usable = double_area > 1e-12 * scale * scale  # a triangle with an area, relative to its size
    safe = np.where(usable, double_area, 1.0)
    # cot of the angle at corner k: the edges from k are −e[k+2] (to k+1) and e[k+1] (to k+2).
    cot = np.stack([np.einsum("ij,ij->i", -e[(k + 2) % 3], e[(k + 1) % 3]) / safe for k in range(3)], 1)
    cot[~usable] = 0.0

    # Σ_j (cot α + cot β)(x_i − x_j): the edge opposite corner k joins k+1 and k+2 with weight cot_k.
    vector = np.zeros((class_count, 3))
    for k in range(3):
        a, b = faces[:, (k + 1) % 3], faces[:, (k + 2) % 3]
        weighted = cot[:, k : k + 1] * (points[a] - points[b])
        np.add.at(vector, a, weighted)
        np.add.at(vector, b, -weighted)

    # Mixed Voronoi areas.
    squared = np.stack([np.einsum("ij,ij->i", e[k], e[k]) for k in range(3)], 1)  # |edge opposite k|²
    area = 0.5 * double_area
    obtuse = cot < 0  # an angle over 90° has a negative cotangent
    any_obtuse = obtuse.any(axis=1)
    mixed = np.zeros(class_count)
    for k in range(3):
        # Voronoi part of corner k: (|e_k+1|² cot_k+1 + |e_k+2|² cot_k+2) / 8.
        voronoi = (squared[:, (k + 1) % 3] * cot[:, (k + 1) % 3] + squared[:, (k + 2) % 3] * cot[:, (k + 2) % 3]) / 8
        share = np.where(any_obtuse, np.where(obtuse[:, k], area / 2, area / 4), voronoi)
        mixed += np.bincount(faces[:, k], weights=np.where(usable, share, 0.0), minlength=class_count)

    if normals is None:
        direction = np.zeros((class_count, 3))
        for k in range(3):
            np.add.at(direction, faces[:, k], np.where(usable[:, None], cross, 0.0))
    else:
        direction = np.zeros((class_count, 3))
        np.add.at(direction, welded, normals)
    length = np.linalg.norm(direction, axis=1)
    has_normal = length > 0
    unit = direction / np.where(has_normal, length, 1.0)[:, None]

    valid = (mixed > 0) & has_normal
    curvature = np.where(valid, 0.5 * np.einsum("ij,ij->i", vector, unit) / (2 * np.where(valid, mixed, 1.0)), 0.0)

    # Boundary: edges (welded, undirected) that one usable triangle uses.
    if len(faces):
        edges = np.concatenate([faces[usable][:, [0, 1]], faces[usable][:, [1, 2]], faces[usable][:, [2, 0]]])
        edges = np.sort(edges, axis=1)
        unique_edges, uses = np.unique(edges, axis=0, return_counts=True)
        boundary = np.zeros(class_count, bool)
        boundary[unique_edges[uses == 1].ravel()] = True
        if boundary.any():
            inner = valid & ~boundary
            total = np.zeros(class_count)
            number = np.zeros(class_count)
            for a, b in ((unique_edges[:, 0], unique_edges[:, 1]), (unique_edges[:, 1], unique_edges[:, 0])):
                np.add.at(total, a, np.where(inner[b], curvature[b], 0.0))
                np.add.at(number, a, inner[b].astype(np.float64))
            curvature = np.where(boundary, np.where(number > 0, total / np.maximum(number, 1), 0.0), curvature)
    curvature = np.where(np.isfinite(curvature), curvature, 0.0)
    return curvature[welded].astype(np.float32)


def default_cavity_scale(positions) -> float:
    """``CAVITY_SCALE`` × the bounding-box diagonal of ``positions`` (1.0 for a mesh with none)."""
    positions = np.asarray(positions, np.float64)
    if positions.size == 0:
        return 1.0
    diagonal = float(np.linalg.norm(positions.max(axis=0) - positions.min(axis=0)))
    return CAVITY_SCALE * diagonal if diagonal > 0 else 1.0


def cavity_from_curvature(curvature, scale) -> np.ndarray:
    """A cavity mask from signed mean curvature: 0.5 where flat, darker in concave creases,
    lighter on convex ridges.

    ``cavity = clip(0.5 + ½·H·scale, 0, 1)``: a concave crease whose radius of curvature is
    ``scale`` or less (H ≤ −1/scale) is black (0), a convex ridge as sharp is white (1), linear
    between.

    Parameters
    ----------
    curvature : array_like
        Signed mean curvature H in 1/length (``vertex_mean_curvature``, positive where convex).
    scale : float
        A length in the curvature's units, > 0: the radius at which the mask saturates. The bake's
        default is ``default_cavity_scale(high.positions)``, 1 % of HIGH's bounding-box diagonal.

    Returns
    -------
    ndarray of float32, the shape of ``curvature``, in [0, 1]
        Non-finite curvature maps to 0.5 (flat).
    """
    if isinstance(scale, bool) or not isinstance(scale, (int, float, np.integer, np.floating)):
        raise UsageError(f"the cavity scale must be a positive length, not {scale!r}")
    if not (np.isfinite(scale) and scale > 0):
        raise UsageError(f"the cavity scale must be a positive finite length, not {scale!r}")
    curvature = np.asarray(curvature, np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        mask = 0.5 + 0.5 * curvature * float(scale)
    mask = np.where(np.isfinite(mask), mask, np.where(np.isnan(curvature), 0.5, np.sign(curvature) * 0.5 + 0.5))
    return np.clip(mask, 0.0, 1.0).astype(np.float32)
