"""NumPy reference for blending normal maps: written for clarity, not speed; the ground truth the
OpenCL kernel (``kernels/blend.cl``) is tested against. Computes in float64, returns float32.

Base n1 and detail n2 are unit tangent-space normals (docs/conventions.md, "Blending normal maps"):

- ``linear``: ``normalize(n1 + n2)``
- ``partial-derivative``: ``normalize(n1.xy/n1.z + n2.xy/n2.z, 1)``, written multiplied through by
  ``n1.z·n2.z`` as ``normalize(n1.xy·n2.z + n2.xy·n1.z, n1.z·n2.z)`` (the same direction where
  both z > 0, finite where one is 0)
- ``whiteout``: ``normalize(n1.xy + n2.xy, n1.z·n2.z)``
- ``udn``: ``normalize(n1.xy + n2.xy, n1.z)``
- ``rnm``: ``t = n1 + (0, 0, 1)``, ``u = (−n2.x, −n2.y, n2.z)``, ``r = t·dot(t, u)/t.z − u``

Inputs are first made unit vectors of the upper hemisphere: z < 0 becomes 0 (grazing), then the
vector is normalized; a vector with no direction left is the flat normal (0, 0, 1). So the RNM
denominator t.z is at least 1. The detail strength k scales the detail's slopes,
``n2' = normalize(k·n2.xy, n2.z)`` (= ``normalize(k·n2.xy/n2.z, 1)``); the mask multiplies k.
The detail is sampled bilinearly with wrapping, repeated ``tile`` times across the base; the mask
bilinearly with clamping, stretched over the base. A result with no direction is (0, 0, 1).
"""

from __future__ import annotations

import numpy as np

FLAT = np.array([0.0, 0.0, 1.0])
#: A vector shorter than this has no direction.
MIN_LENGTH = 1e-6


def _unit_or_flat(v):
    length = np.sqrt(np.sum(v * v, axis=-1, keepdims=True))
    valid = length > MIN_LENGTH
    return np.where(valid, v / np.where(valid, length, 1.0), FLAT)


def upper_hemisphere(normals):
    """z clamped to ≥ 0, then unit length; no direction → (0, 0, 1)."""
    v = np.array(normals, dtype=np.float64)
    v[..., 2] = np.maximum(v[..., 2], 0.0)
    return _unit_or_flat(v)


def _bilinear(image, rows, cols, *, wrap):
    """Sample ``image`` (h, w, C) at fractional texel positions (texel centres are integers)."""
    h, w = image.shape[:2]
    r0, c0 = np.floor(rows), np.floor(cols)
    fr, fc = (rows - r0)[:, None], (cols - c0)[None, :]
    r0, c0 = r0.astype(np.int64), c0.astype(np.int64)
    if wrap:
        ra, rb = np.mod(r0, h), np.mod(r0 + 1, h)
        ca, cb = np.mod(c0, w), np.mod(c0 + 1, w)
    else:
        ra, rb = np.clip(r0, 0, h - 1), np.clip(r0 + 1, 0, h - 1)
        ca, cb = np.clip(c0, 0, w - 1), np.clip(c0 + 1, 0, w - 1)
    fr, fc = fr[..., None], fc[..., None]
    top = image[ra][:, ca] * (1 - fc) + image[ra][:, cb] * fc
    bottom = image[rb][:, ca] * (1 - fc) + image[rb][:, cb] * fc
    return top * (1 - fr) + bottom * fr


def sample_positions(out_size, in_size, repeats):
    """Texel centre i of the output sits at (i + ½)·repeats·in/out − ½ in input texels."""
    return (np.arange(out_size) + 0.5) * (repeats * in_size / out_size) - 0.5


def blend_normals(base, detail, *, method="rnm", strength=1.0, mask=None, tile=(1, 1), flip_detail_y=False):
    """(H, W, 3) base, (h, w, 3) detail, optional (h', w') mask in [0, 1] → (H, W, 3) float32."""
    n1 = upper_hemisphere(base)
    rows, cols = n1.shape[:2]
    d = upper_hemisphere(detail)
    if flip_detail_y:
        d[..., 1] = -d[..., 1]
    tile_x, tile_y = tile
    n2 = _bilinear(d, sample_positions(rows, d.shape[0], tile_y), sample_positions(cols, d.shape[1], tile_x), wrap=True)
    n2 = _unit_or_flat(n2)
    k = np.full((rows, cols), float(strength))
    if mask is not None:
        m = np.asarray(mask, dtype=np.float64)[..., None]
        m = _bilinear(m, sample_positions(rows, m.shape[0], 1), sample_positions(cols, m.shape[1], 1), wrap=False)[
            ..., 0
        ]
        k = k * m
    n2 = _unit_or_flat(np.stack([k * n2[..., 0], k * n2[..., 1], n2[..., 2]], axis=-1))
    x1, y1, z1 = n1[..., 0], n1[..., 1], n1[..., 2]
    x2, y2, z2 = n2[..., 0], n2[..., 1], n2[..., 2]
    if method == "linear":
        r = n1 + n2
    elif method == "partial-derivative":
        r = np.stack([x1 * z2 + x2 * z1, y1 * z2 + y2 * z1, z1 * z2], axis=-1)
    elif method == "whiteout":
        r = np.stack([x1 + x2, y1 + y2, z1 * z2], axis=-1)
    elif method == "udn":
        r = np.stack([x1 + x2, y1 + y2, z1], axis=-1)
    elif method == "rnm":
        t = n1 + FLAT
        u = np.stack([-x2, -y2, z2], axis=-1)
        r = t * (np.sum(t * u, axis=-1) / t[..., 2])[..., None] - u
    else:
        raise ValueError(f"unknown blend method {method!r}")
    return _unit_or_flat(r).astype(np.float32)
