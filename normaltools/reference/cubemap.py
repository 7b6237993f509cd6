"""NumPy reference for normalization cube maps: the ground truth for ``kernels/cubemap.cl``.

This module favours clarity over speed. It implements the math of docs/conventions.md ("Normalization
cube map") directly, and the OpenCL kernel is an independent implementation of the same math that
the tests hold against it.

Conventions
-----------
- Faces in the order +X, -X, +Y, -Y, +Z, -Z; a cube is a ``(6, N, N, C)`` array, row 0 first.
- Texel (column i, row j) of face f has ``sc = 2(i + 0.5)/N - 1``, ``tc = 2(j + 0.5)/N - 1`` and
  direction ``FACE_AXES[f] @ (sc, tc, 1)``. Each face matrix is a signed permutation, so its
  transpose is its inverse: ``(sc, tc, ma) = FACE_AXES[f].T @ r`` is the lookup table of the
  OpenGL/D3D cube map specification (+X: sc = -rz, tc = -ry, ...). The table is written once, in
  ``normaltools.cube_texels``.
- Face selection: the major axis is the largest ``|component|``; ties go to the earlier axis in
  the order x, y, z (``|x| >= |y|`` and ``|x| >= |z|`` picks X, else ``|y| >= |z|`` picks Y, else
  Z); the sign of that component picks + or -.
- A direction with a non-finite component, or whose largest ``|component|`` is below the smallest
  normal float32 (so flushing denormals to zero changes nothing), has no direction: its lookup
  result is the zero vector.

Everything is float32 with the operations in the kernel's order (and the kernel is built with
floating-point contraction off), so the integer storages agree bit for bit and the texel chosen
for a lookup is the same in both.
"""

from __future__ import annotations

import numpy as np

from ..cube_texels import (
    FACE_AXES,
    decode_texels,
    face_direction,
    texel_coordinate,
    texel_directions,  # noqa: F401  (the reference's face table, as tests read it)
)

_F = np.float32
_SMALLEST_NORMAL = np.finfo(np.float32).tiny


# --- the face table -------------------------------------------------------------------------------


def select_face(directions):
    """Cube map face selection with the fixed tie rule.

    Parameters
    ----------
    directions : (..., 3) array_like, float32

    Returns
    -------
    face : (...) int ndarray
        0..5 (+X, -X, +Y, -Y, +Z, -Z); meaningless where ``valid`` is False.
    sc, tc : (...) float32 ndarrays
        Face coordinates in [-1, 1] (``sc / |ma|`` and ``tc / |ma|`` of the specification).
    valid : (...) bool ndarray
        False for non-finite directions and directions with no length.
    """
    r = np.asarray(directions, dtype=np.float32)
    ax, ay, az = np.abs(r[..., 0]), np.abs(r[..., 1]), np.abs(r[..., 2])
    with np.errstate(invalid="ignore"):
        axis = np.where((ax >= ay) & (ax >= az), 0, np.where(ay >= az, 1, 2))
    major = np.take_along_axis(r, axis[..., None], axis=-1)[..., 0]
    face = 2 * axis + (major < 0)
    valid = np.all(np.isfinite(r), axis=-1) & (np.abs(major) >= _SMALLEST_NORMAL)
    face = np.where(valid, face, 4)
    safe = np.where(valid[..., None], r, np.float32(1))
    magnitude = np.abs(np.take_along_axis(safe, axis[..., None], axis=-1)[..., 0])
    sc, tc = face_coordinates(face, safe, magnitude)
    return face, sc, tc, valid


def face_coordinates(face, r, magnitude):
    """``(sc / |ma|, tc / |ma|)`` of direction ``r`` on ``face``, given ``magnitude = |ma| > 0``,
    where ``(sc, tc, ma) = FACE_AXES[face].T @ r``."""
    axes = FACE_AXES[face]  # rows x, y, z
    sc_major = axes[..., 0, 0] * r[..., 0] + axes[..., 1, 0] * r[..., 1] + axes[..., 2, 0] * r[..., 2]
    tc_major = axes[..., 0, 1] * r[..., 0] + axes[..., 1, 1] * r[..., 1] + axes[..., 2, 1] * r[..., 2]
    return sc_major / magnitude, tc_major / magnitude


# --- texel storage ----------------------------------------------------------------------------------


def encode_texels(unit, storage):
    """Store unit vectors ``(..., 3)`` float32 as texels of ``storage`` (see ``STORAGE_DTYPES``)."""
    unit = np.asarray(unit, dtype=np.float32)
    compressed = unit * _F(0.5) + _F(0.5)  # range compression, rgb = n/2 + 1/2
    if storage == "unorm8":
        return np.clip(np.rint(compressed * _F(255)), 0, 255).astype(np.uint8)
    if storage == "cg":
        # The Cg Tutorial's makeNormalizeVectorCubeMap: unsigned char = 128 + 127 * v, truncated.
        return np.clip(_F(128) + _F(127) * unit, 0, 255).astype(np.uint8)
    if storage == "snorm8":
        return np.clip(np.rint(unit * _F(127)), -127, 127).astype(np.int8)
    if storage == "unorm16":
        return np.clip(np.rint(compressed * _F(65535)), 0, 65535).astype(np.uint16)
    if storage == "half":
        return compressed.astype(np.float16)
    if storage == "float":
        return compressed
    raise ValueError(f"unknown storage {storage!r}")


def texel_unit_vectors(size):
    """``normalize(texel direction)`` for every texel, ``(6, N, N, 3)`` float32.

    Normalized in the face's own frame, ``(sc, tc, 1) / sqrt(sc*sc + tc*tc + 1)``, then turned
    to the face with ``FACE_AXES``: every face shares the three quotients of a texel position,
    which is what lets the kernel compute them once for all six faces (the face matrices only
    copy and negate, which is exact).
    """
    coordinate = texel_coordinate(np.arange(size), size)
    tc, sc = np.meshgrid(coordinate, coordinate, indexing="ij")  # row j -> tc, column i -> sc
    length = np.sqrt(sc * sc + tc * tc + _F(1))
    faces = np.broadcast_to(np.arange(6)[:, None, None], (6, size, size))
    return face_direction(faces, (sc / length)[None], (tc / length)[None], (_F(1) / length)[None])


def normalization_cubemap(size, storage="unorm8"):
    """The normalization cube map: ``(6, N, N, 3)`` texels of ``normalize(texel direction)``."""
    return encode_texels(texel_unit_vectors(size), storage)


# --- lookups --------------------------------------------------------------------------------------


def _texel_index(coordinate, size):
    """Continuous texel coordinate ``s * N`` (texel i covers [i, i + 1))."""
    return coordinate * _F(size)


def _fetch_inside(vectors, face, column, row):
    return vectors[face, row, column]


def neighbour_texel(face, column, row, size):
    """The texel of the cube adjacent to texel ``(column, row)`` of ``face``, which lies one past
    exactly one edge (column or row is -1 or N, the other inside): ``(face, column, row)`` arrays.

    The neighbouring face is the one the centre of that border texel, continued on the face's
    plane, lands in (its major component is 1 + 1/N, the others at most 1 - 1/N: no tie). The
    texel there is the one containing the point where the face edge crosses the border texel's
    row or column: that point lies on both faces (|ma| = 1, so its coordinates are exact copies
    of -1, 1 and the texel centre) and half a texel from the nearest texel boundary, so no
    rounding can move it, at any size.
    """
    sc = texel_coordinate(column, size)
    tc = texel_coordinate(row, size)
    other, _, _, _ = select_face(face_direction(face, sc, tc))
    edge_point = face_direction(face, np.clip(sc, _F(-1), _F(1)), np.clip(tc, _F(-1), _F(1)))
    other_sc, other_tc = face_coordinates(other, edge_point, _F(1))  # on the edge, |ma| = 1 exactly
    other_column = np.clip(np.floor(_texel_index((other_sc + _F(1)) * _F(0.5), size)).astype(np.int64), 0, size - 1)
    other_row = np.clip(np.floor(_texel_index((other_tc + _F(1)) * _F(0.5), size)).astype(np.int64), 0, size - 1)
    return other, other_column, other_row


def _fetch_seamless(vectors, face, column, row):
    """Texel (column, row) of ``face`` where either may be one past the edge (-1 or N).

    A texel past one edge is the adjacent texel of the neighbouring face (``neighbour_texel``).
    A texel past two edges (the cube corner) does not exist; it is the mean of the three texels
    that meet at the corner (the OpenGL specification's recommendation).
    """
    size = vectors.shape[1]
    column_inside = (column >= 0) & (column < size)
    row_inside = (row >= 0) & (row < size)
    clamped_column = np.clip(column, 0, size - 1)
    clamped_row = np.clip(row, 0, size - 1)

    def across_one_edge(column, row):
        other, other_column, other_row = neighbour_texel(face, column, row, size)
        return vectors[other, other_row, other_column]

    inside = vectors[face, clamped_row, clamped_column]
    past_column = across_one_edge(column, clamped_row)
    past_row = across_one_edge(clamped_column, row)
    corner = (inside + past_column + past_row) / _F(3)
    return np.where(
        (column_inside & row_inside)[..., None],
        inside,
        np.where(
            row_inside[..., None],
            past_column,
            np.where(column_inside[..., None], past_row, corner),
        ),
    )


def cubemap_lookup(cube, directions, filter="bilinear", seamless=True):
    """Sample ``cube`` the way a GPU samples a cube map and decode to vectors.

    Parameters
    ----------
    cube : (6, N, N, C) ndarray
        Stored texels (C >= 3; channels past the third are ignored).
    directions : (M, 3) array_like
        Lookup directions, any length.
    filter : {"nearest", "bilinear"}
    seamless : bool
        Bilinear only: blend across face edges and corners (True) or clamp to the face edge as
        ``GL_CLAMP_TO_EDGE`` without seamless cube maps does (False).

    Returns
    -------
    vectors : (M, 3) float32 ndarray
        The filtered, decoded vector (not renormalized); zero where the direction has none.
    """
    vectors = decode_texels(np.asarray(cube)[..., :3])
    size = vectors.shape[1]
    face, sc, tc, valid = select_face(directions)
    u = _texel_index((sc + _F(1)) * _F(0.5), size)
    v = _texel_index((tc + _F(1)) * _F(0.5), size)
    if filter == "nearest":
        column = np.clip(np.floor(u).astype(np.int64), 0, size - 1)
        row = np.clip(np.floor(v).astype(np.int64), 0, size - 1)
        result = _fetch_inside(vectors, face, column, row)
    elif filter == "bilinear":
        x = u - _F(0.5)  # texel centres at integer x
        y = v - _F(0.5)
        column0 = np.floor(x)
        row0 = np.floor(y)
        fx = (x - column0)[..., None]
        fy = (y - row0)[..., None]
        column0 = column0.astype(np.int64)
        row0 = row0.astype(np.int64)
        if seamless:
            fetch = lambda c, r: _fetch_seamless(vectors, face, c, r)  # noqa: E731
        else:
            fetch = lambda c, r: _fetch_inside(  # noqa: E731
                vectors, face, np.clip(c, 0, size - 1), np.clip(r, 0, size - 1)
            )
        one = _F(1)
        result = (
            ((one - fx) * (one - fy)) * fetch(column0, row0)
            + (fx * (one - fy)) * fetch(column0 + 1, row0)
            + ((one - fx) * fy) * fetch(column0, row0 + 1)
            + (fx * fy) * fetch(column0 + 1, row0 + 1)
        )
    else:
        raise ValueError(f"unknown filter {filter!r}")
    return np.where(valid[..., None], result, _F(0)).astype(np.float32)
