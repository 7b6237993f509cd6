"""MikkTSpace (Mikkelsen 2008) in NumPy: the reference arithmetic that ``kernels/mikktspace.cl``
implements independently (steps 3, 6 and 7's normalization), on the exact topology every backend
shares (steps 1, 2, 4, 5 and 7's sums: ``normaltools.mikktspace_topology``, held against the
original C).

Written from the description of the algorithm in docs/conventions.md ("Tangent basis: MikkTSpace") and a
reading of the zlib-licensed original; nothing of the original is copied. Everything is float32,
as the original computes.

The steps (``c`` is a face corner, ``3·f + i``):

1. Weld: corners whose position, normal and uv are equal as floats (−0 = +0) are one vertex; its
   id is the lowest corner index of its class (sort-based, vectorized).
2. Degenerate triangles: two corners at equal positions. They take part in nothing and copy, per
   corner, the result of the first good corner (lowest index) with the same welded vertex.
3. Per good triangle (``triangle_terms``): with ``t21, t31`` the uv differences and ``d1, d2`` the
   position differences from corner 0, ``A = t21x·t31y − t21y·t31x`` (twice the signed uv area),
   ``Os = t31y·d1 − t21y·d2``, ``Ot = −t31x·d1 + t21x·d2``, orientation preserving iff ``A > 0``.
   If ``|A| > FLT_MIN``: ``Os, Ot`` normalized (each only if its length ``> FLT_MIN``) and scaled
   by the orientation sign; the triangle *contributes* iff both ``|Os|/|A|`` and ``|Ot|/|A|``
   exceed ``FLT_MIN``. A non-contributing triangle ("group with any") adopts the orientation of the
   first group that reaches it.
4. Neighbours: across each directed edge, the good triangle holding the reversed edge between the
   same welded vertices; where more than two triangles use an edge, each edge is paired, in
   ascending triangle order, with the first later unpaired reversed edge (as the original does).
5. Groups: around each welded vertex, corners of triangles adjacent across an edge that contains
   the vertex join one group when their orientations agree (connected components). A mirrored uv
   therefore splits the vertex. Contributing triangles seed groups.
6. Per corner of a contributing triangle (``corner_terms``): ``Os`` projected onto the corner's
   normal plane and normalized, weighted by the corner's angle measured in that plane
   (``acos`` of the clamped cosine of the two projected, normalized edges).
7. Per group: the weighted sum normalized (if not zero) is the tangent of every corner of the
   group; ``w = +1`` where the group preserves orientation, ``−1`` where it flips.

Corners that no group reaches (a non-contributing triangle whose neighbours disagree with it,
a degenerate triangle with no good neighbour) get the original's default ``(1, 0, 0)`` and
``w = −1``, flagged ``NO_CONTRIBUTION``; a group whose sum cancels (or is parallel to the normal)
gets the zero tangent, as the original, flagged ``TANGENT_PARALLEL``. No NaN in any case.

Not reproduced: the original's angular-threshold sub-groups (with its default of 180° they only
split a group whose projected tangents are *exactly* opposite in float32), quads (this project's
meshes are triangles), and the exact depth-first order in which chains of several adjacent
non-contributing triangles adopt orientations (an isolated one adopts that of the adjacent group
with the lowest seed corner, which is what the original's order gives).
"""

from __future__ import annotations

import numpy as np

from ..mikktspace_topology import assemble, groups, neighbours, topology

#: The original's ``FLT_MIN`` test for "not zero".
FLT_MIN = np.float32(np.finfo(np.float32).tiny)


def _normalize_if_nonzero(v):
    """The original's ``if (VNotZero(v)) v = Normalize(v)``: v · (1/|v|) in float32."""
    nonzero = (np.abs(v) > FLT_MIN).any(axis=-1)
    length = np.sqrt((v * v).sum(axis=-1, dtype=np.float32)).astype(np.float32)
    scale = np.where(nonzero, np.float32(1.0) / np.where(nonzero, length, np.float32(1.0)), np.float32(1.0))
    return (v * scale[..., None].astype(np.float32)).astype(np.float32)


def triangle_terms(positions, uv):
    """Step 3 per triangle: (Os (F, 3), orientation preserving (F,) bool, contributes (F,) bool)."""
    p = positions.reshape(-1, 3, 3)
    t = uv.reshape(-1, 3, 2)
    t21 = t[:, 1] - t[:, 0]
    t31 = t[:, 2] - t[:, 0]
    d1 = p[:, 1] - p[:, 0]
    d2 = p[:, 2] - p[:, 0]
    area = t21[:, 0] * t31[:, 1] - t21[:, 1] * t31[:, 0]
    os_ = t31[:, 1, None] * d1 - t21[:, 1, None] * d2
    ot = -t31[:, 0, None] * d1 + t21[:, 0, None] * d2
    preserving = area > 0
    usable = np.abs(area) > FLT_MIN
    sign = np.where(preserving, np.float32(1.0), np.float32(-1.0))
    length_s = np.sqrt((os_ * os_).sum(axis=1, dtype=np.float32)).astype(np.float32)
    length_t = np.sqrt((ot * ot).sum(axis=1, dtype=np.float32)).astype(np.float32)
    safe = lambda x: np.where(x > FLT_MIN, x, np.float32(1.0))  # noqa: E731
    os_out = np.where((usable & (length_s > FLT_MIN))[:, None], (sign / safe(length_s))[:, None] * os_, 0)
    abs_area = np.where(usable, np.abs(area), np.float32(1.0))
    mag_s = length_s / abs_area
    mag_t = length_t / abs_area
    contributes = usable & (mag_s > FLT_MIN) & (mag_t > FLT_MIN)
    return os_out.astype(np.float32), preserving, contributes


def corner_terms(positions, normals, os_, contributes):
    """Step 6 per corner: (C, 3) float32 angle · projected unit Os; zero for non-contributing."""
    p = positions.reshape(-1, 3, 3)
    n = normals.reshape(-1, 3, 3)
    o = np.repeat(os_, 3, axis=0).reshape(-1, 3, 3)
    dot = (n * o).sum(axis=2, dtype=np.float32)
    tangent = _normalize_if_nonzero(o - dot[..., None] * n)
    previous = np.roll(p, 1, axis=1)
    following = np.roll(p, -1, axis=1)
    v1 = previous - p
    v2 = following - p
    v1 = _normalize_if_nonzero(v1 - (n * v1).sum(axis=2, dtype=np.float32)[..., None] * n)
    v2 = _normalize_if_nonzero(v2 - (n * v2).sum(axis=2, dtype=np.float32)[..., None] * n)
    cosine = np.clip((v1 * v2).sum(axis=2, dtype=np.float32), np.float32(-1), np.float32(1))
    angle = np.arccos(cosine.astype(np.float64)).astype(np.float32)
    weighted = (tangent * angle[..., None]).astype(np.float32).reshape(-1, 3)
    weighted[~np.repeat(contributes, 3)] = 0
    return weighted


def finish_groups(sums):
    """Step 7's normalization in NumPy: (unit or zero tangents, nonzero mask)."""
    nonzero = (np.abs(sums) > FLT_MIN).any(axis=1)
    return _normalize_if_nonzero(sums), nonzero


def mikktspace_tangents(positions, normals, uv, indices):
    """Per-corner MikkTSpace tangents: ``(tangents (F·3, 4) float32, status (F·3,) uint8)``.

    ``positions``, ``normals``, ``uv`` are per vertex, ``indices`` (F, 3); corner ``3·f + i`` is
    vertex ``indices[f, i]``. Normals are used as given (the original does not normalize them).
    """
    topo = topology(positions, normals, uv, indices)
    good = ~topo.degenerate
    os_, preserving, contributes = triangle_terms(topo.positions, topo.uv)
    contributes &= good
    group, orientation = groups(topo.vertex, neighbours(topo.vertex, good), preserving, contributes, good)
    weighted = corner_terms(topo.positions, topo.normals, os_, contributes)
    return assemble(topo, group, orientation, weighted, contributes, finish_groups)
