"""NumPy decoders of the block formats the project writes, by the D3D rule (exact interpolants:
see ``bc4``): blocks → channel values → normals. The ground truth the encoders are measured with.
"""

from __future__ import annotations

import numpy as np

from . import bc4
from .encode import image_of


def bc4_channels(flat, *, signed):
    """(B, 8) BC4 blocks → (B, 16, 1): UNORM ``c/255`` in [0, 1], SNORM ``max(c, −127)/127`` in [−1, 1]."""
    return bc4.decode_bc4(flat, signed=signed)[:, :, None]


def bc5_channels(flat, *, signed):
    """(B, 16) BC5 blocks → (B, 16, 2) x, y in [−1, 1] (UNORM read as ``2·c/255 − 1``)."""
    x = bc4.decode_bc4(flat[:, :8], signed=signed)
    y = bc4.decode_bc4(flat[:, 8:], signed=signed)
    if not signed:
        x, y = 2 * x - 1, 2 * y - 1
    return np.stack([x, y], axis=-1)


def bc3n_channels(flat):
    """(B, 16) BC3n blocks → (B, 16, 2): x from the alpha block, y from the colour's green (``2·g/63 − 1``)."""
    x = 2 * bc4.decode_bc4(flat[:, :8], signed=False) - 1
    # BC3's colour block is always read in four-colour mode (D3D); the writer keeps g0 > g1
    # or a constant block, for which both modes agree.
    colour = decode_bc1_four_colour(flat[:, 8:])
    return np.stack([x, 2 * colour[:, :, 1] - 1], axis=-1)


def bc1_channels(flat):
    """(B, 8) BC1 blocks → (B, 16, 3) rgb in [0, 1]."""
    return bc4.decode_bc1(flat)[:, :, :3]


#: Format → its per-block decoder, (B, bytes) → (B, 16, C).
CHANNEL_DECODERS = {
    "bc4": lambda flat: bc4_channels(flat, signed=False),
    "bc4s": lambda flat: bc4_channels(flat, signed=True),
    "bc5": lambda flat: bc5_channels(flat, signed=False),
    "bc5s": lambda flat: bc5_channels(flat, signed=True),
    "bc3n": bc3n_channels,
    "bc1": bc1_channels,
}


def decode_channels(blocks, *, format, height, width):
    """(BH, BW, bytes) blocks → (height, width, C) float64 channel values (``CHANNEL_DECODERS``).

    bc4 / bc4s: C = 1, the value; bc5 / bc3n: C = 2, x and y in [−1, 1]; bc5s: C = 2,
    ``max(c, −127)/127``; bc1: C = 3, rgb in [0, 1].
    """
    if format not in CHANNEL_DECODERS:
        raise ValueError(f"no reference decoder for {format!r}")
    blocks = np.asarray(blocks, dtype=np.uint8)
    bh, bw = blocks.shape[:2]
    values = CHANNEL_DECODERS[format](blocks.reshape(bh * bw, -1))
    return image_of(values.reshape(bh, bw, 16, -1), height, width)


def decode_bc1_four_colour(blocks):
    """(B, 8) BC1 colour blocks in BC3 → (B, 16, 3) rgb, palette c0, c1, (2c0 + c1)/3, (c0 + 2c1)/3."""
    c0 = blocks[:, 0].astype(np.int64) | (blocks[:, 1].astype(np.int64) << 8)
    c1 = blocks[:, 2].astype(np.int64) | (blocks[:, 3].astype(np.int64) << 8)
    a, b = bc4.rgb565(c0), bc4.rgb565(c1)
    pal = np.stack([a, b, (2 * a + b) / 3, (a + 2 * b) / 3], axis=1)
    bits = np.zeros(blocks.shape[0], dtype=np.uint64)
    for k in range(4):
        bits |= blocks[:, 4 + k].astype(np.uint64) << np.uint64(8 * k)
    index = np.stack([(bits >> np.uint64(2 * i)) & np.uint64(3) for i in range(16)], axis=1).astype(np.int64)
    return np.take_along_axis(pal, index[:, :, None], axis=1)


def rebuild_z(xy):
    """(..., 2) x, y → (..., 3) unit normals, z = sqrt(max(0, 1 − x² − y²)), normalized where x² + y² > 1."""
    xy = np.asarray(xy, dtype=np.float64)
    z = np.sqrt(np.maximum(0.0, 1.0 - np.sum(xy * xy, axis=-1)))
    n = np.concatenate([xy, z[..., None]], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True).clip(1e-12)


def decode_normals(blocks, *, format, height, width):
    """Blocks → (height, width, 3) float64 unit normals as a shader rebuilds them."""
    values = decode_channels(blocks, format=format, height=height, width=width)
    if format == "bc1":
        n = values * 2 - 1
        length = np.linalg.norm(n, axis=-1, keepdims=True)
        flat = np.broadcast_to(np.array([0.0, 0.0, 1.0]), n.shape)
        return np.where(length > 0.01, n / np.maximum(length, 1e-12), flat)
    return rebuild_z(values)
