"""NumPy reference for tangent frames on meshes: the ground truth ``kernels/frames.cl`` is tested against.

Written for clarity, not speed. Conventions (docs/conventions.md): a tangent is ``(T, w)`` with ``w = ±1``
and ``B = w · cross(N, T)``; tangent space is +X = +u, +Y = +v, +Z = N.

Lengyel's method, per triangle (P0, P1, P2) with uv (u_k, v_k)::

    Q1 = P1 − P0, Q2 = P2 − P0, (s1, t1) = uv1 − uv0, (s2, t2) = uv2 − uv0, d = s1 t2 − s2 t1
    T = (t2 Q1 − t1 Q2) / d,   B = (s1 Q2 − s2 Q1) / d

summed (unweighted, as Lengyel does) over the triangles of each vertex — of its whole welded
group when seam duplicates are welded — then ``T' = normalize(T − (N·T) N)`` with the vertex's
own N (the projection applied twice, for float32), and ``w = sign(dot(cross(N, T'), ΣB))`` (+1
when that is 0).

Failure handling, the same in kernel and reference:

- a triangle whose uv determinant is tiny, ``|d| <= DETERMINANT_TOLERANCE · (|s1 t2| + |s2 t1|)``
  (also when both products are 0), contributes nothing;
- a vertex with no contributing triangle is flagged ``NO_CONTRIBUTION``; one whose T' is shorter
  than ``PARALLEL_TOLERANCE · Σ|T|`` (T ∥ N, or contributions that cancel) ``TANGENT_PARALLEL``.
  Both get the fallback frame: T = the first vector of Duff et al.'s basis around N, w = +1;
- a vertex shared by triangles of both uv orientations (d > 0 and d < 0: mirrored uv) is flagged
  ``MIRRORED_UV`` and keeps the frame of the sum. It is reported, not split: splitting changes the
  vertex count and index buffer, which is the caller's decision (split those vertices and rerun).

The fixed "tangent = up" rule of the notes, in its two forms (both give the same T):

- Gram–Schmidt: ``T = normalize(up − (up·N) N)`` (projected twice, as in Lengyel's method);
- two cross products: ``B0 = normalize(cross(up, N))``, ``T = normalize(cross(N, B0))``;

with ``w = +1`` (the notes' snippets write ``B = cross(T, N)``, the opposite sign of our
``B = cross(N, T)``; the frame is right-handed here). Where ``|up × N| <= PARALLEL_TOLERANCE`` (N ∥
up) the rule has no answer: the vertex is flagged ``UP_PARALLEL`` and gets the Duff frame.

The fallback basis and the tolerances live in ``normaltools.frame_rules`` (shared with the
kernel path, held against the closed form there).
"""

from __future__ import annotations

import numpy as np

from ..frame_rules import DETERMINANT_TOLERANCE, FALLBACK, PARALLEL_TOLERANCE, FrameStatus, orthonormal_basis


def triangle_tangents(positions, uv, indices):
    """Lengyel's per-triangle T and B, and each triangle's uv orientation.

    Parameters
    ----------
    positions : (V, 3) ndarray
    uv : (V, 2) ndarray
    indices : (F, 3) integer ndarray

    Returns
    -------
    tangent, bitangent : (F, 3) ndarray, zero for degenerate triangles
    orientation : (F,) int8
        sign of the uv determinant: +1, −1, or 0 for a degenerate triangle (no contribution).
    """
    p0, p1, p2 = (positions[indices[:, k]] for k in range(3))
    w0, w1, w2 = (uv[indices[:, k]] for k in range(3))
    q1, q2 = p1 - p0, p2 - p0
    s1, t1 = (w1 - w0).T
    s2, t2 = (w2 - w0).T
    determinant = s1 * t2 - s2 * t1
    usable = np.abs(determinant) > DETERMINANT_TOLERANCE * (np.abs(s1 * t2) + np.abs(s2 * t1))
    usable &= np.isfinite(determinant)
    inverse = np.where(usable, 1 / np.where(usable, determinant, 1), 0).astype(positions.dtype)
    tangent = (t2[:, None] * q1 - t1[:, None] * q2) * inverse[:, None]
    bitangent = (s1[:, None] * q2 - s2[:, None] * q1) * inverse[:, None]
    orientation = np.where(usable, np.sign(determinant), 0).astype(np.int8)
    return tangent, bitangent, orientation


def lengyel_tangents(positions, normals, uv, indices, *, weld=None):
    """Lengyel's per-vertex tangents with handedness, and the status flags of each vertex.

    Parameters
    ----------
    positions : (V, 3) ndarray, float
    normals : (V, 3) ndarray, unit vertex normals
    uv : (V, 2) ndarray
    indices : (F, 3) integer ndarray
    weld : (V,) integer ndarray, optional
        Vertex → the vertex it duplicates: duplicates pool their triangles' T, B, |T| and
        orientation counts (each triangle solved with its own corners' uv), so a seam vertex sees
        both sides; each vertex is then orthogonalized against its own normal (T ⟂ N at every
        vertex; duplicates with equal normals get equal frames).

    Returns
    -------
    tangents : (V, 4) ndarray, the dtype of ``positions``
    status : (V,) uint8, ``FrameStatus`` flags
    """
    dtype = positions.dtype
    vertex_count = len(positions)
    tangent, bitangent, orientation = triangle_tangents(positions, uv, indices)
    corners = indices.ravel() if weld is None else weld[indices.ravel()]

    def per_vertex(values):
        total = np.zeros((vertex_count,) + values.shape[1:], dtype=values.dtype)
        np.add.at(total, corners, np.repeat(values, 3, axis=0))
        return total if weld is None else total[weld]

    tangent_sum = per_vertex(tangent)
    bitangent_sum = per_vertex(bitangent)
    magnitude_sum = per_vertex(np.linalg.norm(tangent, axis=-1).astype(dtype))
    contributions = per_vertex((orientation != 0).astype(np.int64))
    positive = per_vertex((orientation > 0).astype(np.int64))
    negative = per_vertex((orientation < 0).astype(np.int64))

    # Gram–Schmidt twice ("twice is enough"): once alone leaves float32 tangents of nearly
    # normal-parallel sums measurably off the tangent plane.
    orthogonal = tangent_sum - np.sum(normals * tangent_sum, axis=-1, keepdims=True) * normals
    orthogonal = orthogonal - np.sum(normals * orthogonal, axis=-1, keepdims=True) * normals
    length = np.linalg.norm(orthogonal, axis=-1)
    status = np.zeros(vertex_count, np.uint8)
    status[contributions == 0] |= np.uint8(FrameStatus.NO_CONTRIBUTION)
    collapsed = (contributions > 0) & ~(length > PARALLEL_TOLERANCE * magnitude_sum)
    status[collapsed] |= np.uint8(FrameStatus.TANGENT_PARALLEL)
    status[(positive > 0) & (negative > 0)] |= np.uint8(FrameStatus.MIRRORED_UV)

    fallback = (status & FALLBACK) != 0
    safe_length = np.where(fallback, 1, length).astype(dtype)
    unit = orthogonal / safe_length[:, None]
    handedness = np.sum(np.cross(normals, unit) * bitangent_sum, axis=-1)
    w = np.where(handedness < 0, -1, 1).astype(dtype)

    fallback_tangent, _ = orthonormal_basis(normals)
    tangents = np.empty((vertex_count, 4), dtype)
    tangents[:, :3] = np.where(fallback[:, None], fallback_tangent, unit)
    tangents[:, 3] = np.where(fallback, 1, w)
    return tangents, status


def fixed_up_tangents(normals, *, up, method):
    """The notes' "tangent = up" rule, orthogonalized against each normal.

    Parameters
    ----------
    normals : (V, 3) ndarray, unit vertex normals
    up : (3,) ndarray, unit vector
    method : {"gram-schmidt", "cross"}

    Returns
    -------
    tangents : (V, 4) ndarray, the dtype of ``normals``; w = +1
    status : (V,) uint8, ``UP_PARALLEL`` where N ∥ up (Duff fallback frame)
    """
    dtype = normals.dtype
    up = np.asarray(up, dtype)
    if method == "gram-schmidt":
        candidate = up - np.sum(up * normals, axis=-1, keepdims=True) * normals
        candidate = candidate - np.sum(candidate * normals, axis=-1, keepdims=True) * normals
        failed = ~(np.linalg.norm(candidate, axis=-1) > PARALLEL_TOLERANCE)
    else:
        bitangent = np.cross(up, normals)
        failed = ~(np.linalg.norm(bitangent, axis=-1) > PARALLEL_TOLERANCE)
        bitangent = bitangent / np.where(failed, 1, np.linalg.norm(bitangent, axis=-1))[:, None]
        candidate = np.cross(normals, bitangent)
    length = np.where(failed, 1, np.linalg.norm(candidate, axis=-1))
    fallback_tangent, _ = orthonormal_basis(normals)
    tangents = np.empty((len(normals), 4), dtype)
    tangents[:, :3] = np.where(failed[:, None], fallback_tangent, candidate / length[:, None])
    tangents[:, 3] = 1
    status = np.where(failed, FrameStatus.UP_PARALLEL, FrameStatus.OK).astype(np.uint8)
    return tangents, status


def vertex_normals(positions, indices, *, weld=None):
    """Area-weighted vertex normals: the sum of the (unnormalized) face normals around each vertex.

    Parameters
    ----------
    positions : (V, 3) ndarray
    indices : (F, 3) integer ndarray
    weld : (V,) integer ndarray, optional
        Vertex → the vertex it duplicates; duplicates share one sum (welding by topology), so
        they get bit-identical normals.

    Returns
    -------
    normals : (V, 3) ndarray, the dtype of ``positions``; (0, 0, 1) where there is no area
    valid : (V,) bool, False where there was no area
    """
    corners = positions[indices]
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    owner = indices if weld is None else weld[indices]
    total = np.zeros_like(positions)
    np.add.at(total, owner.ravel(), np.repeat(face, 3, axis=0))
    if weld is not None:
        total = total[weld]
    length = np.linalg.norm(total, axis=-1)
    valid = length > 0
    normals = np.where(valid[:, None], total / np.where(valid, length, 1)[:, None], 0)
    normals[~valid] = (0, 0, 1)
    return normals.astype(positions.dtype), valid
