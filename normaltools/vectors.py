"""Small vector helpers shared by every module: unit vectors with a validity mask, and angles.

Angles between unit vectors are measured as ``atan2(|a × b|, a · b)``: ``arccos(a · b)`` has
≈ 0.02° of float32 noise near zero, more than the tolerances this project tests.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "unitize",
    "angle_degrees",
]


def unitize(vectors, *, threshold: float = 1e-12):
    """Unit vectors along the last axis and a mask of which had a direction.

    Parameters
    ----------
    vectors : (..., D) array_like
    threshold : float
        Vectors no longer than this have no direction; they come back as zeros with
        ``valid`` False (the caller chooses what to put there), never NaN. So do vectors with
        a NaN or infinite component. Any finite length works: each vector is scaled by a power
        of two before it is squared.

    Returns
    -------
    unit : (..., D) ndarray, the input's float dtype (float64 for integer input)
    valid : (...) bool ndarray
    """
    vectors = np.asarray(vectors)
    if not np.issubdtype(vectors.dtype, np.floating):
        vectors = vectors.astype(np.float64)
    dtype = vectors.dtype
    # Scale each vector by a power of two (exact: the result keeps every bit) so its largest
    # |component| is in [0.5, 1) before squaring: |(1e20, 0, 0)|² overflows float32 and
    # |(1e-30, 0, 0)|² underflows it.
    largest = np.max(np.abs(vectors), axis=-1, initial=0)
    finite = np.isfinite(largest)
    _, exponent = np.frexp(np.where(finite & (largest > 0), largest, 1))
    scaled = np.ldexp(vectors, -exponent[..., np.newaxis]).astype(dtype)
    scaled_length = np.sqrt(np.sum(scaled * scaled, axis=-1))
    with np.errstate(over="ignore"):  # an overflowing true length is still a length
        length = np.ldexp(scaled_length, exponent)
    valid = finite & (length > threshold)
    safe = np.where(valid, scaled_length, 1).astype(dtype)
    unit = np.where(valid[..., np.newaxis], scaled / safe[..., np.newaxis], 0).astype(dtype)
    return unit, valid


def angle_degrees(a, b):
    """Angle in degrees between vectors along the last axis (any lengths; computed in float64)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = np.sum(a * b, axis=-1)
    return np.degrees(np.arctan2(cross, dot))
