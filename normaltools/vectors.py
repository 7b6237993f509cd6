"""Small vector helpers shared by every module: unit vectors, and angles.

Two ways to make vectors unit length, because they round differently and each caller's outputs
must keep their bits:

- `unitize` scales each vector by a power of two before squaring it, so any finite length has a
  direction, and returns a validity mask; for meshes read from files (any magnitude).
- `unit_or` is the plain ``v / |v|`` with ``|v| = sqrt(Σ v²)`` (`numpy.linalg.norm`'s
  arithmetic), the host twin of ``unit_or`` in ``kernels/common.h``: a vector no longer than
  ``min_length`` gets ``fallback``, and ``floor`` keeps the divisor from reaching zero.

The thresholds are the named constants below, one per purpose. `normal_field` is the one check
of an array of normal vectors that every function taking one makes (shape, dtype, finite). A
NumPy reference may import this module (it imports NumPy and ``errors`` only).

Angles between unit vectors are measured as ``atan2(|a × b|, a · b)``: ``arccos(a · b)`` has
≈ 0.02° of float32 noise near zero, more than the tolerances this project tests.
"""

from __future__ import annotations

import numpy as np

from .errors import InvalidDataError

__all__ = [
    "UNITIZE_THRESHOLD",
    "UNIT_OR_FLAT_MIN_LENGTH",
    "DECODED_MIN_LENGTH",
    "LENGTH_FLOOR",
    "LENGTH_FLOOR_FLOAT64",
    "unitize",
    "unit_or",
    "angle_degrees",
    "normal_field",
]

#: `unitize`'s default: a vector no longer than this has no direction. `unitize` measures true
#: lengths (each vector is scaled by a power of two first), so this is a length, not a guard
#: against underflow: a zero vector written with round-off (frames, meshes read from files).
UNITIZE_THRESHOLD = 1e-12

#: A vector this short has no direction and becomes (0, 0, 1): normals arrive near unit length,
#: so this is round-off of cancelling components (≈ 8 float32 ulps of 1), far below the shortest
#: vector an integer code decodes to (≈ 2.6e-5 at 16 bits). The same value as
#: ``UNIT_OR_FLAT_MIN_LENGTH`` in ``kernels/common.h`` (the blend and curvature kernels'
#: ``unit_or_flat``); on the host, ``blocks.textures.renormalized`` (mip levels) uses it.
UNIT_OR_FLAT_MIN_LENGTH = 1e-6

#: A decoded stored normal this short has no direction and becomes (0, 0, 1): the codec's value
#: (``MIN_LENGTH`` in ``kernels/codec.cl`` and ``reference/codec.py``). One 8-bit code step is
#: 2/255 ≈ 0.008 per component, so a vector about one step long carries no direction. (The codec
#: tests ``length < MIN_LENGTH``, so exactly 0.01 keeps its direction there; ``unit_or`` tests
#: ``length > min_length`` as the block decoders always did: the bits of both are kept.)
DECODED_MIN_LENGTH = 0.01

#: The divisor's floor for float32 data (the renderer gives it to float64 normals too): a zero
#: vector divided by it stays zero instead of 0/0 = NaN, and a vector shorter than it comes out
#: shorter than unit length (no float32 geometry is that short).
LENGTH_FLOOR = 1e-30

#: The same floor for float64 data, near float64's smallest normal number (2.2e-308). Given to
#: float32 data it rounds to 0 (NumPy casts a Python float to the array's dtype), so it is for
#: float64 arrays only.
LENGTH_FLOOR_FLOAT64 = 1e-300


def unitize(vectors, *, threshold: float = UNITIZE_THRESHOLD):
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


def unit_or(vectors, fallback=None, *, min_length: float | None = None, floor: float | None = None):
    """Vectors along the last axis divided by their length, with a fallback where it is too short.

    Parameters
    ----------
    vectors : (..., D) ndarray
        Floats; the result has their dtype (or the promotion with ``fallback``'s).
    fallback : (D,) or (..., D) array_like, optional
        What a vector no longer than ``min_length`` becomes; omitted, such vectors come back as
        they are. Needs ``min_length``.
    min_length : float, optional
        Vectors no longer than this (and those of NaN length) have no direction. Omitted, every
        vector is divided by its length (a zero one gives NaN unless ``floor`` is set). One of
        `UNIT_OR_FLAT_MIN_LENGTH`, `DECODED_MIN_LENGTH`, or 0 (any non-zero length is a direction).
    floor : float, optional
        Divide by ``max(|v|, floor)``: `LENGTH_FLOOR` or `LENGTH_FLOOR_FLOAT64`. A Python float,
        so NumPy casts it to the vectors' dtype.

    Returns
    -------
    (..., D) ndarray

    Notes
    -----
    With ``|v| = sqrt(Σ v²)`` (the arithmetic of ``numpy.linalg.norm(v, axis=-1)``) and
    ``d = max(|v|, floor)`` (``d = |v|`` without a floor)::

        no min_length:  v / d
        otherwise:      v / d where |v| > min_length, else fallback (or v itself)

    The divisor is 1 where a vector has no direction, so nothing divides by zero and no
    floating-point warning is raised for the vectors that take the fallback.
    """
    if fallback is not None and min_length is None:
        raise TypeError("unit_or: a fallback needs min_length")
    vectors = np.asarray(vectors)
    length = np.linalg.norm(vectors, axis=-1, keepdims=True)
    divisor = length if floor is None else np.maximum(length, floor)
    if min_length is None:
        return vectors / divisor
    valid = length > min_length
    unit = vectors / np.where(valid, divisor, 1)
    return unit if fallback is None else np.where(valid, unit, fallback)


def angle_degrees(a, b):
    """Angle in degrees between vectors along the last axis (any lengths; computed in float64)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = np.sum(a * b, axis=-1)
    return np.degrees(np.arctan2(cross, dot))


def normal_field(normals, *, what: str = "normals", image: bool = True, floats_only: bool = True) -> np.ndarray:
    """``normals`` as a C-contiguous float32 array of finite 3-vectors, or ``InvalidDataError``.

    Parameters
    ----------
    normals : (H, W, 3) or (..., 3) array_like
    what : str
        What the message calls them ("normals", "base normals", ...).
    image : bool
        True: an (H, W, 3) map with at least one texel. False: any (..., 3) array, empty ones too.
    floats_only : bool
        True: refuse integer (or other non-float) arrays, which are stored codes, not vectors.
        False: take anything NumPy converts to float32 (a list of integers, for one).

    Returns
    -------
    (H, W, 3) or (..., 3) float32 ndarray
    """
    normals = np.asarray(normals)
    layout = "(H, W, 3)" if image else "(..., 3)"
    wrong_rank = normals.ndim != 3 if image else normals.ndim < 1
    if wrong_rank or normals.shape[-1] != 3:
        raise InvalidDataError(
            f"{what} are {layout} arrays of vectors; got shape {normals.shape} "
            "(decode a stored map with decode_normals first)"
        )
    if image and 0 in normals.shape:
        raise InvalidDataError(f"{what} are empty (shape {normals.shape})")
    if floats_only and normals.dtype.kind != "f":
        raise InvalidDataError(
            f"{what} are float vectors, not {normals.dtype} (stored codes? decode them with decode_normals first)"
        )
    normals = np.ascontiguousarray(normals, dtype=np.float32)
    if not np.isfinite(normals).all():
        bad = int(np.count_nonzero(~np.isfinite(normals).all(axis=-1)))
        raise InvalidDataError(f"{bad} of {normals.size // 3} {what} are NaN or infinite")
    return normals
