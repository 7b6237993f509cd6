"""BC4 and BC1 blocks in NumPy: palettes, index packing, and the decoders (the D3D rule).

A BC4 block (8 bytes): endpoints r0 (byte 0), r1 (byte 1), then 16 three-bit indices, texel
``i = 4·row + col`` at bit ``16 + 3i`` of the little-endian 64-bit word (docs/conventions.md). Index 0 is
r0, 1 is r1; when ``r0 > r1`` (signed for SNORM) indices 2..7 are ``((8 − j)·r0 + (j − 1)·r1)/7``;
otherwise 2..5 are ``((6 − j)·r0 + (j − 1)·r1)/5``, 6 is the lowest value (0, SNORM −1) and 7 the
highest (255, SNORM +1).

The decoder follows the D3D functional specification: interpolants in exact arithmetic (float),
not rounded to 8 bits; UNORM code c reads ``c/255``, SNORM ``max(c, −127)/127``. So a decoded
value is a float, generally between two 8-bit codes; decoders that round the interpolant to an
integer first (OpenImageIO, many engines' CPU decoders) differ by less than one code.

BC1 (8 bytes): colours c0, c1 (RGB 5:6:5, little-endian 16-bit), then 16 two-bit indices at bit
``32 + 2i``. ``c0 > c1``: palette c0, c1, (2c0 + c1)/3, (c0 + 2c1)/3; otherwise c0, c1,
(c0 + c1)/2 and black. The 5- and 6-bit values read as ``c/31`` and ``c/63`` (D3D), interpolated
in float.
"""

from __future__ import annotations

import numpy as np

#: signed → (lowest code, highest code, code of −1 / 0 in the 6-value mode's extra entries).
CODE_RANGE = {False: (0, 255), True: (-127, 127)}


def palette(r0, r1, *, signed: bool):
    """(...,) endpoint codes (as read: int) → (..., 8) palette in code units (float64, exact)."""
    r0 = np.asarray(r0, dtype=np.float64)
    r1 = np.asarray(r1, dtype=np.float64)
    if signed:
        r0 = np.maximum(r0, -127)
        r1 = np.maximum(r1, -127)
    low, high = CODE_RANGE[signed]
    j = np.arange(8, dtype=np.float64)
    eight = ((8 - j) * r0[..., None] + (j - 1) * r1[..., None]) / 7
    six = ((6 - j) * r0[..., None] + (j - 1) * r1[..., None]) / 5
    six[..., 6] = low
    six[..., 7] = high
    for values in (eight, six):
        values[..., 0] = r0
        values[..., 1] = r1
    return np.where((r0 > r1)[..., None], eight, six)


def pack_bc4(r0, r1, indices, *, signed: bool) -> np.ndarray:
    """Endpoints (B,) and indices (B, 16) in 0..7 → (B, 8) uint8 blocks."""
    indices = np.asarray(indices, dtype=np.uint64)
    bits = np.zeros(indices.shape[0], dtype=np.uint64)
    for i in range(16):
        bits |= indices[:, i] << np.uint64(3 * i)
    out = np.empty((indices.shape[0], 8), dtype=np.uint8)
    dtype = np.int8 if signed else np.uint8
    out[:, 0] = np.asarray(r0).astype(dtype).view(np.uint8)
    out[:, 1] = np.asarray(r1).astype(dtype).view(np.uint8)
    for k in range(6):
        out[:, 2 + k] = ((bits >> np.uint64(8 * k)) & np.uint64(0xFF)).astype(np.uint8)
    return out


def unpack_bc4(blocks, *, signed: bool):
    """(B, 8) uint8 → endpoints r0, r1 (B,) int and indices (B, 16)."""
    blocks = np.asarray(blocks, dtype=np.uint8)
    view = blocks[:, :2].view(np.int8) if signed else blocks[:, :2]
    r0 = view[:, 0].astype(np.int64)
    r1 = view[:, 1].astype(np.int64)
    bits = np.zeros(blocks.shape[0], dtype=np.uint64)
    for k in range(6):
        bits |= blocks[:, 2 + k].astype(np.uint64) << np.uint64(8 * k)
    indices = np.stack([(bits >> np.uint64(3 * i)) & np.uint64(7) for i in range(16)], axis=1)
    return r0, r1, indices.astype(np.int64)


def decode_bc4(blocks, *, signed: bool) -> np.ndarray:
    """(B, 8) blocks → (B, 16) values in [0, 1] (UNORM) or [−1, 1] (SNORM), float64, D3D rule."""
    r0, r1, indices = unpack_bc4(blocks, signed=signed)
    values = np.take_along_axis(palette(r0, r1, signed=signed), indices, axis=1)
    return values / (127.0 if signed else 255.0)


def pack_bc1(c0, c1, indices) -> np.ndarray:
    """565 colours (B,) and indices (B, 16) in 0..3 → (B, 8) uint8 blocks."""
    indices = np.asarray(indices, dtype=np.uint64)
    bits = np.zeros(indices.shape[0], dtype=np.uint64)
    for i in range(16):
        bits |= indices[:, i] << np.uint64(2 * i)
    out = np.empty((indices.shape[0], 8), dtype=np.uint8)
    c0 = np.asarray(c0, dtype=np.uint16)
    c1 = np.asarray(c1, dtype=np.uint16)
    out[:, 0], out[:, 1] = c0 & 0xFF, c0 >> 8
    out[:, 2], out[:, 3] = c1 & 0xFF, c1 >> 8
    for k in range(4):
        out[:, 4 + k] = ((bits >> np.uint64(8 * k)) & np.uint64(0xFF)).astype(np.uint8)
    return out


def rgb565(c):
    """(...,) 16-bit colours → (..., 3) channel values in [0, 1] (c/31, c/63, c/31)."""
    c = np.asarray(c, dtype=np.int64)
    return np.stack([(c >> 11) / 31.0, ((c >> 5) & 63) / 63.0, (c & 31) / 31.0], axis=-1)


def decode_bc1(blocks) -> np.ndarray:
    """(B, 8) blocks → (B, 16, 4) RGBA in [0, 1], float64 (alpha 0 on the 3-colour black)."""
    blocks = np.asarray(blocks, dtype=np.uint8)
    c0 = blocks[:, 0].astype(np.int64) | (blocks[:, 1].astype(np.int64) << 8)
    c1 = blocks[:, 2].astype(np.int64) | (blocks[:, 3].astype(np.int64) << 8)
    a, b = rgb565(c0), rgb565(c1)
    four = np.stack([a, b, (2 * a + b) / 3, (a + 2 * b) / 3], axis=1)
    three = np.stack([a, b, (a + b) / 2, np.zeros_like(a)], axis=1)
    colours = np.where((c0 > c1)[:, None, None], four, three)
    alpha = np.ones(colours.shape[:2] + (1,))
    alpha[:, 3, 0] = np.where(c0 > c1, 1.0, 0.0)
    colours = np.concatenate([colours, alpha], axis=2)
    bits = np.zeros(blocks.shape[0], dtype=np.uint64)
    for k in range(4):
        bits |= blocks[:, 4 + k].astype(np.uint64) << np.uint64(8 * k)
    indices = np.stack([(bits >> np.uint64(2 * i)) & np.uint64(3) for i in range(16)], axis=1).astype(np.int64)
    return np.take_along_axis(colours, indices[:, :, None], axis=1)
