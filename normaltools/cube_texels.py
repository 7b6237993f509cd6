"""Where each texel of a cube map sits and how a stored texel reads back: the cube-face table
(docs/conventions.md "Normalization cube map"), written once for the host, and the texel storages.

NumPy only (no OpenCL runtime). The host code of both backends uses it (``storage_floor``, the
lattice of ``cubemap_error``) and the reference (``normaltools.reference.cubemap``) builds on it;
``kernels/cubemap.cl`` has its own copy of the table and its own decoding, which the
kernel-vs-reference tests hold against this one; tests/test_cube_texels.py holds this one against
the conventions' table and the storages' closed forms.

- Faces in the order +X, -X, +Y, -Y, +Z, -Z; a cube is a ``(6, N, N, C)`` array, row 0 first.
- Texel (column i, row j) of face f has ``sc = 2(i + 0.5)/N - 1``, ``tc = 2(j + 0.5)/N - 1`` and
  direction ``FACE_AXES[f] @ (sc, tc, 1)``. Each face matrix is a signed permutation, so its
  transpose is its inverse: ``(sc, tc, ma) = FACE_AXES[f].T @ r`` is the lookup table of the
  OpenGL/D3D cube map specification (+X: sc = -rz, tc = -ry, ...).
"""

from __future__ import annotations

import numpy as np

__all__ = ["FACE_AXES", "STORAGE_DTYPES", "decode_texels", "face_direction", "texel_coordinate", "texel_directions"]

_F = np.float32


#: Face ``f`` maps ``(sc, tc, 1)`` to its direction; the transpose maps a direction to
#: ``(sc, tc, major)``. Rows are x, y, z.
FACE_AXES = np.array(
    [
        [[0, 0, 1], [0, -1, 0], [-1, 0, 0]],  # +X: ( 1, -tc, -sc)
        [[0, 0, -1], [0, -1, 0], [1, 0, 0]],  # -X: (-1, -tc,  sc)
        [[1, 0, 0], [0, 0, 1], [0, 1, 0]],  # +Y: ( sc,  1,  tc)
        [[1, 0, 0], [0, 0, -1], [0, -1, 0]],  # -Y: ( sc, -1, -tc)
        [[1, 0, 0], [0, -1, 0], [0, 0, 1]],  # +Z: ( sc, -tc,  1)
        [[-1, 0, 0], [0, -1, 0], [0, 0, -1]],  # -Z: (-sc, -tc, -1)
    ],
    dtype=np.float32,
)


def texel_coordinate(index, size):
    """Texel centre ``2(index + 0.5)/size - 1``, in float32, in (-1, 1) (outside for index -1 or N).

    Evaluated as ``(2 index + 1 - size) / size``: the numerator is an exact integer, so the
    result has one rounding and is exactly antisymmetric, ``coordinate(N - 1 - i) =
    -coordinate(i)``. The kernel relies on that to build row ``N - 1 - j`` from row ``j``.
    """
    numerator = (2 * np.asarray(index, dtype=np.int64) + 1 - int(size)).astype(np.float32)
    return numerator / _F(size)


def face_direction(face, sc, tc, w=1):
    """``FACE_AXES[face] @ (sc, tc, w)``: with ``w = 1`` the direction (not normalized) through
    face coordinates ``(sc, tc)`` of ``face``; ``(..., 3)`` float32."""
    axes = FACE_AXES[np.asarray(face)]  # (..., 3, 3)
    sc = np.asarray(sc, dtype=np.float32)
    tc = np.asarray(tc, dtype=np.float32)
    w = np.asarray(w, dtype=np.float32)
    # Written as the kernel writes it: each row dotted with (sc, tc, w), left to right. The
    # products with 0 and +-1 are exact, so each component is a signed copy of sc, tc or w.
    return axes[..., 0] * sc[..., None] + axes[..., 1] * tc[..., None] + axes[..., 2] * w[..., None]


def texel_directions(size):
    """Directions through every texel centre, ``(6, N, N, 3)`` float32 (not normalized)."""
    coordinate = texel_coordinate(np.arange(size), size)
    tc, sc = np.meshgrid(coordinate, coordinate, indexing="ij")  # row j -> tc, column i -> sc
    faces = np.arange(6)[:, None, None]
    return face_direction(np.broadcast_to(faces, (6, size, size)), sc[None], tc[None])


#: Encoding name -> stored dtype.
STORAGE_DTYPES = {
    "unorm8": np.uint8,
    "cg": np.uint8,
    "snorm8": np.int8,
    "unorm16": np.uint16,
    "half": np.float16,
    "float": np.float32,
}


def decode_texels(texels):
    """Stored texels back to vectors, float32; the decoding follows the dtype.

    uint8 and uint16 are unorm (``2 q / max - 1``; the Cg encoding decodes the same way, as its
    shader did), int8 is snorm (``max(q / 127, -1)``), float16 and float32 are range compressed
    (``2 c - 1``).
    """
    texels = np.asarray(texels)
    if texels.dtype == np.uint8:
        return texels.astype(np.float32) / _F(255) * _F(2) - _F(1)
    if texels.dtype == np.int8:
        return np.maximum(texels.astype(np.float32) / _F(127), _F(-1))
    if texels.dtype == np.uint16:
        return texels.astype(np.float32) / _F(65535) * _F(2) - _F(1)
    if texels.dtype in (np.float16, np.float32):
        return texels.astype(np.float32) * _F(2) - _F(1)
    raise ValueError(f"no decoding for texels of dtype {texels.dtype}")
