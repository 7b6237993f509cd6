"""Small vector helpers shared by every module: unit vectors with a validity mask, and angles.

Angles between unit vectors are measured as ``atan2(|a × b|, a · b)``: ``arccos(a · b)`` has
≈ 0.02° of float32 noise near zero, more than the tolerances this project tests.
"""

from __future__ import annotations

import numpy as np


def unitize(vectors, *, threshold: float = 1e-12):
    """Unit vectors along the last axis and a mask of which had a direction.

    Parameters
    ----------
    vectors : (..., D) array_like
    threshold : float
        Vectors no longer than this have no direction; they come back as zeros with
        ``valid`` False (the caller chooses what to put there), never NaN. So do vectors with a
        NaN or infinite component. Lengths beyond the float range are no trouble (each vector
        is scaled by a power of two before its length is taken).

    Returns
    -------
    unit : (..., D) ndarray, the input's float dtype (float64 for integer input)
    valid : (...) bool ndarray
    """
    vectors = np.asarray(vectors)
    if not np.issubdtype(vectors.dtype, np.floating):
        vectors = vectors.astype(np.float64)
    # Scale each vector by a power of two (exact) to a largest component in [0.5, 1) before
    # squaring, so that neither the squares overflow (|v| near the float limit: a "valid" zero
    # vector otherwise) nor the scale changes any bit of an ordinary result.
    largest = np.max(np.abs(vectors), axis=-1) if vectors.shape[-1] else np.zeros(vectors.shape[:-1])
    finite = np.isfinite(largest)
    exponent = np.frexp(np.where(finite & (largest > 0), largest, 1))[1]
    scaled = np.ldexp(np.where(finite[..., np.newaxis], vectors, 0), -exponent[..., np.newaxis]).astype(vectors.dtype)
    scaled_length = np.sqrt(np.sum(scaled * scaled, axis=-1))
    valid = finite & (np.ldexp(scaled_length.astype(np.float64), exponent) > threshold)
    safe = np.where(valid, scaled_length, 1).astype(vectors.dtype)
    unit = np.where(valid[..., np.newaxis], scaled / safe[..., np.newaxis], 0).astype(vectors.dtype)
    return unit, valid


def angle_degrees(a, b):
    """Angle in degrees between vectors along the last axis (any lengths; computed in float64)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = np.sum(a * b, axis=-1)
    return np.degrees(np.arctan2(cross, dot))
