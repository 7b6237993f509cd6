"""NumPy reference for the normal codecs: written for clarity, not speed; the ground truth the
OpenCL codec kernel is tested against.

- ``rgb``: the lecture notes' range compression ``c = n·0.5 + 0.5`` per component.
- ``xy``: two channels, as BC5 stores them; ``z = sqrt(max(0, 1 − x² − y²))`` on decode.
- ``oct``: octahedral (Cigolle et al., JCGT 2014): project on |x| + |y| + |z| = 1, fold the lower
  half over the diagonals, store the two coordinates range-compressed. For integer storage the
  code is their "precise" variant: of the four codes around the projection (floor or ceiling in
  each coordinate), the one whose decoded vector is closest to the normal, which takes the 2×8
  maximum error from ≈ 0.94° (plain rounding) to ≈ 0.6°.

Integer storage rounds to nearest, ties to even (``numpy.rint``), after clamping to [0, max].
"""

from __future__ import annotations

import numpy as np

#: bits → (dtype, largest code or None for floating storage)
STORAGE = {8: (np.uint8, 255), 16: (np.uint16, 65535), "half": (np.float16, None), "float": (np.float32, None)}

#: A decoded vector shorter than this has no direction (the mid-grey 8-bit texel is 0.0068 long).
MIN_LENGTH = 0.01

FLAT = np.array([0.0, 0.0, 1.0], dtype=np.float32)


def _store(compressed, bits):
    dtype, largest = STORAGE[bits]
    compressed = np.asarray(compressed, dtype=np.float32)
    if largest is None:
        return compressed.astype(dtype)
    scaled = compressed * np.float32(largest)  # float32 product, as the kernel rounds it
    return np.rint(np.clip(scaled, 0, largest)).astype(dtype)


def _load(stored):
    stored = np.asarray(stored)
    if stored.dtype.kind == "u":
        return stored.astype(np.float32) / np.float32(np.iinfo(stored.dtype).max)
    return stored.astype(np.float32)


def _sign_not_zero(v):
    return np.where(v >= 0, np.float32(1), np.float32(-1))


def _scaled(n):
    """``n`` times a power of two (exact) bringing its largest |component| into [1, 2): the L1
    norm of [3e38, −3e38, 0] no longer overflows, and unit vectors keep every bit."""
    largest = np.max(np.abs(n), axis=-1, keepdims=True)
    _, exponent = np.frexp(np.where(largest > 0, largest, np.float32(1)))
    return np.ldexp(n, 1 - exponent).astype(np.float32)


def octahedral_project(normals):
    """(..., 3) unit vectors → (..., 2) octahedral coordinates in [−1, 1]²."""
    n = _scaled(np.asarray(normals, dtype=np.float32))
    l1 = np.abs(n[..., 0]) + np.abs(n[..., 1]) + np.abs(n[..., 2])
    px = n[..., 0] / l1
    py = n[..., 1] / l1
    lower = n[..., 2] < 0
    fx = (1 - np.abs(py)) * _sign_not_zero(px)
    fy = (1 - np.abs(px)) * _sign_not_zero(py)
    return np.stack([np.where(lower, fx, px), np.where(lower, fy, py)], axis=-1)


def octahedral_unproject(p):
    """(..., 2) octahedral coordinates → (..., 3) unit vectors."""
    v = _octahedral_unnormalized(p)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _octahedral_unnormalized(p):
    p = np.asarray(p, dtype=np.float32)
    x, y = p[..., 0], p[..., 1]
    z = 1 - np.abs(x) - np.abs(y)
    lower = z < 0
    fx = (1 - np.abs(y)) * _sign_not_zero(x)
    fy = (1 - np.abs(x)) * _sign_not_zero(y)
    return np.stack([np.where(lower, fx, x), np.where(lower, fy, y), z], axis=-1)


def encode_normals(normals, *, encoding="rgb", bits=8):
    """(..., 3) unit normals → (..., 3) for rgb or (..., 2) for xy and oct, in ``bits`` storage."""
    n = np.asarray(normals, dtype=np.float32)
    if encoding == "rgb":
        coordinates = n
    elif encoding == "xy":
        coordinates = n[..., :2]
    else:
        n = _scaled(n)
        coordinates = octahedral_project(n)
        if STORAGE[bits][1] is not None:
            return _octahedral_precise(n, coordinates, bits)
    return _store(coordinates * np.float32(0.5) + np.float32(0.5), bits)


def _octahedral_precise(n, coordinates, bits):
    """The closest of the four integer codes around the projection. The rounded code wins ties:
    another must be closer by more than a relative 1e-4 (rounding makes 127/255 and 128/255 not
    quite symmetric), so the flat normal stays (128, 128)."""
    dtype, largest = STORAGE[bits]
    scaled = np.clip((coordinates * np.float32(0.5) + np.float32(0.5)) * np.float32(largest), 0, largest)
    low = np.floor(scaled)
    high = np.minimum(low + 1, largest)

    def closeness(code):
        # the squared sine |d × n|² / |d|²: at 16 bits the candidates' cosines differ by less
        # than float32 resolves, their sines do not
        decoded = _octahedral_unnormalized(code / np.float32(largest) * np.float32(2) - np.float32(1))
        cross = np.cross(decoded, n)
        return np.sum(cross * cross, axis=-1) / np.sum(decoded * decoded, axis=-1)

    best_code = np.rint(scaled).astype(np.float32)
    best_sine = closeness(best_code)
    for pick_x, pick_y in ((low, low), (high, low), (low, high), (high, high)):
        code = np.stack([pick_x[..., 0], pick_y[..., 1]], axis=-1).astype(np.float32)
        sine = closeness(code)
        better = sine < best_sine * np.float32(0.9999)
        best_code = np.where(better[..., np.newaxis], code, best_code)
        best_sine = np.where(better, sine, best_sine)
    return best_code.astype(dtype)


def decode_normals(encoded, *, encoding="rgb", renormalize=True):
    """Inverse of ``encode_normals``: (..., 3) float32 normals and a (...) mask of texels that had
    no direction (replaced by the flat normal (0, 0, 1))."""
    c = _load(encoded) * np.float32(2) - np.float32(1)
    if encoding == "oct":
        normals = octahedral_unproject(c)
        return normals.astype(np.float32), np.zeros(normals.shape[:-1], dtype=bool)
    if encoding == "xy":
        x, y = c[..., 0], c[..., 1]
        z = np.sqrt(np.maximum(0, 1 - x * x - y * y))
        v = np.stack([x, y, z], axis=-1)
    else:
        v = c
    length = np.linalg.norm(v.astype(np.float64), axis=-1)
    invalid = length < MIN_LENGTH
    if renormalize:
        v = v / np.where(invalid, 1.0, length)[..., np.newaxis]
    v = np.where(invalid[..., np.newaxis], FLAT, v)
    return v.astype(np.float32), invalid
