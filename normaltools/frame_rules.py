"""The rules every tangent-frame computation shares, on the host and in kernels/frames.cl alike:
the tolerances that decide a frame has failed, the per-vertex ``FrameStatus`` flags, and the
fallback basis a failed frame gets.

NumPy only (no OpenCL runtime): the OpenCL paths of ``normaltools.frames`` use it on the host, and
the reference (``normaltools.reference.frames``) imports it, so the kernel, which writes the basis
again in OpenCL C, is held against this one; this one is held against the closed form
(tests/test_frame_rules.py).

Duff, Burgess, Christensen, Hery, Kensler, Liani, Villemin, "Building an Orthonormal Basis,
Revisited", JCGT 6(1), 2017: with ``σ = copysign(1, n_z)``, ``a = −1/(σ + n_z)``, ``b = n_x n_y a``,
``b1 = (1 + σ n_x² a, σ b, −σ n_x)`` and ``b2 = (b, σ + n_y² a, −n_y)``; (b1, b2, n) is a
right-handed orthonormal basis for every unit n (copysign, never sign: sign(0) = 0 breaks it).
"""

from __future__ import annotations

import enum

import numpy as np

__all__ = ["DETERMINANT_TOLERANCE", "FALLBACK", "PARALLEL_TOLERANCE", "FrameStatus", "orthonormal_basis"]

#: A uv determinant this small relative to its two products leaves T and B undetermined.
DETERMINANT_TOLERANCE = 2.0**-20
#: A tangent (or up × N) this short relative to its inputs has no reliable direction.
PARALLEL_TOLERANCE = 1e-3


class FrameStatus(enum.IntFlag):
    """Per-vertex flags of a tangent-frame computation (stored as uint8; 0 means all is well)."""

    OK = 0
    #: No triangle with a usable uv determinant touches the vertex: fallback frame.
    NO_CONTRIBUTION = 1
    #: The accumulated tangent is parallel to the normal (or cancelled out): fallback frame.
    TANGENT_PARALLEL = 2
    #: Triangles with opposite uv orientation share the vertex (mirrored uv): reported, not split.
    MIRRORED_UV = 4
    #: Fixed-up rule: the normal is parallel to ``up``: fallback frame.
    UP_PARALLEL = 8


FALLBACK = FrameStatus.NO_CONTRIBUTION | FrameStatus.TANGENT_PARALLEL | FrameStatus.UP_PARALLEL


def orthonormal_basis(normals):
    """Duff et al. 2017: two unit vectors completing each unit normal to a right-handed basis.

    Parameters
    ----------
    normals : (..., 3) ndarray, unit vectors

    Returns
    -------
    b1, b2 : (..., 3) ndarray, the dtype of ``normals``; ``cross(b1, b2) = n``, ``cross(n, b1) = b2``
    """
    n = np.asarray(normals)
    x, y, z = n[..., 0], n[..., 1], n[..., 2]
    sign = np.copysign(n.dtype.type(1), z)
    a = -1 / (sign + z)
    b = x * y * a
    b1 = np.stack([1 + sign * x * x * a, sign * b, -sign * x], axis=-1)
    b2 = np.stack([b, sign + y * y * a, -y], axis=-1)
    return b1.astype(n.dtype), b2.astype(n.dtype)
