"""NumPy reference for the mip chain of scalars and normal maps: written for clarity, not speed; the ground truth
the OpenCL ``mips.cl`` kernel is tested against (and the library's path without OpenCL).

One axis at a time, each level from the one above, with no renormalization:

- box, even ``n``: ``out[i] = (in[2i] + in[2i + 1]) / 2``;
- box, odd ``n = 2m + 1``: ``out[i] = ((m − i)·in[2i] + m·in[2i + 1] + (i + 1)·in[2i + 2]) / n``,
  the areas of the three source texels under output texel ``i`` (``[i·n/m, (i + 1)·n/m)``);
- kaiser: the axis is padded with ``numpy.pad`` (wrap → 'wrap', clamp → 'edge',
  reflect → 'symmetric', mirror → 'reflect') and every padded texel is weighted by
  ``sinc(d)·I0(β·sqrt(1 − (d/R)²))/I0(β)``, ``d`` its centre's distance to the output texel's
  centre in output texels, ``|d| < R``; the weights are normalized to unit sum.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

KAISER_RADIUS = 3.0
KAISER_BETA = 4.0

#: The project's border names → numpy.pad modes.
PAD_MODES: dict[str, Literal["wrap", "edge", "reflect", "symmetric"]] = {
    "wrap": "wrap",
    "clamp": "edge",
    "reflect": "symmetric",
    "mirror": "reflect",
}


def _box_axis(a):
    n = a.shape[0]
    m = n // 2
    if n % 2 == 0:
        return 0.5 * (a[0::2] + a[1::2])
    i = np.arange(m, dtype=np.float64).reshape((m,) + (1,) * (a.ndim - 1))
    return ((m - i) * a[0 : 2 * m : 2] + m * a[1 : 2 * m + 1 : 2] + (i + 1) * a[2::2]) / n


def _kaiser_axis(a, border):
    n = a.shape[0]
    m = n // 2
    scale = n / m
    pad = int(np.ceil(KAISER_RADIUS * scale)) + 2
    padded = np.pad(a, [(pad, pad)] + [(0, 0)] * (a.ndim - 1), mode=PAD_MODES[border])
    centres = np.arange(-pad, n + pad) + 0.5  # source texel centres of the padded axis
    out = np.empty((m,) + a.shape[1:], dtype=np.float64)
    for i in range(m):
        d = (centres - (i + 0.5) * scale) / scale
        w = np.zeros_like(d)
        inside = np.abs(d) < KAISER_RADIUS
        w[inside] = np.sinc(d[inside]) * np.i0(KAISER_BETA * np.sqrt(1 - (d[inside] / KAISER_RADIUS) ** 2))
        w /= w.sum()
        out[i] = np.tensordot(w, padded, axes=(0, 0))
    return out


def _downsample_axis(a, border, filter):
    if a.shape[0] == 1:
        return a
    return _box_axis(a) if filter == "box" else _kaiser_axis(a, border)


def mip_chain(values, *, border="wrap", filter="box", levels=None):
    """(H, W) or (H, W, C) values → list of levels, level 0 first, each ``max(1, n // 2)`` per axis."""
    level = np.asarray(values, dtype=np.float32)
    chain = [level]
    count = int(max(level.shape[:2])).bit_length() if levels is None else levels
    while len(chain) < count:
        above = chain[-1].astype(np.float64)
        rows = _downsample_axis(above, border, filter)
        both = np.swapaxes(_downsample_axis(np.swapaxes(rows, 0, 1), border, filter), 0, 1)
        chain.append(np.ascontiguousarray(both, dtype=np.float32))
    return chain


def normal_mip_chain(normals, *, border="wrap", filter="box", levels=None):
    """(H, W, 3) normals → ``mip_chain``: each component averaged, nothing renormalized."""
    return mip_chain(normals, border=border, filter=filter, levels=levels)
