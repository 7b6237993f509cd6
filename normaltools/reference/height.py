"""NumPy reference for height → tangent-space normal: written for clarity, not speed.

This is the ground truth the OpenCL kernel is tested against. It pads the height field with
``numpy.pad`` (an implementation of the border rules independent of the kernel's index tables),
applies each filter as a separable pair of 1-D tap lists by shifted slices, and computes in
float64 before rounding the result to float32.

``n = normalize(−s·∂h/∂u, −s·∂h/∂v, 1)`` with u = column and v = up = −row, so in image terms
``n.x = −s·∂h/∂col`` and ``n.y = +s·∂h/∂row`` (OpenGL, green up); DirectX negates ``n.y``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from ..height_filters import HEIGHT_FILTERS

#: Filter → (derivative as differences (weight, ahead, behind): Σ weight·(h[+ahead] − h[−behind]),
#: smoothing taps across the derivative, centred), from the rows of ``height_filters`` (the
#: table's taps; their closed-form responses and ramp gains are tested against the literature's).
#: Each is normalized so that h = column gives ∂h/∂col = 1 exactly; written as differences, a flat
#: field gives exactly zero.
FILTER_TAPS = {
    name: (
        [(weight / row.derivative_divisor, ahead, behind) for weight, ahead, behind in row.differences or ()],
        np.array(row.smoothing, dtype=np.float64) / row.smoothing_divisor,
    )
    for name, row in HEIGHT_FILTERS.items()
    if not row.is_global
}

#: Our border names → numpy.pad modes.
PAD_MODES: dict[str, Literal["wrap", "edge", "reflect", "symmetric"]] = {
    "wrap": "wrap",
    "clamp": "edge",
    "mirror": "reflect",
    "reflect": "symmetric",
}

PAD = max(row.radius for row in HEIGHT_FILTERS.values())  # enough for every filter above


def _shifted(padded, row_offset, col_offset, shape):
    """The (H, W) window of ``padded`` whose (0, 0) is original texel (row_offset, col_offset)."""
    rows, cols = shape
    r0 = PAD + row_offset
    c0 = PAD + col_offset
    return padded[r0 : r0 + rows, c0 : c0 + cols]


def gradient(height, *, filter="sobel3", border="wrap"):
    """∂h/∂col and ∂h/∂row in height units per texel, float64, each (H, W)."""
    height = np.asarray(height, dtype=np.float64)
    if filter == "spectral":
        return spectral_gradient(height)
    differences, smoothing = FILTER_TAPS[filter]
    padded = np.pad(height, PAD, mode=PAD_MODES[border])
    smooth_first = -(len(smoothing) // 2)
    d_col = np.zeros(height.shape)
    d_row = np.zeros(height.shape)
    for j, s in enumerate(smoothing):
        across = smooth_first + j
        for weight, ahead, behind in differences:
            d_col += (
                s
                * weight
                * (_shifted(padded, across, ahead, height.shape) - _shifted(padded, across, -behind, height.shape))
            )
            d_row += (
                s
                * weight
                * (_shifted(padded, ahead, across, height.shape) - _shifted(padded, -behind, across, height.shape))
            )
    return d_col, d_row


def spectral_gradient(height):
    """Exact derivative of the band-limited periodic interpolant (FFT along each axis).

    The Nyquist bin of an even length carries no derivative (its sine is zero at the samples),
    so it is dropped; every other frequency k is multiplied by i·2πk/n.
    """
    height = np.asarray(height, dtype=np.float64)

    def along(axis):
        n = height.shape[axis]
        k = np.fft.fftfreq(n) * 2 * np.pi
        if n % 2 == 0:
            k[n // 2] = 0.0
        shape = [1, 1]
        shape[axis] = n
        spectrum = np.fft.fft(height, axis=axis) * (1j * k.reshape(shape))
        return np.fft.ifft(spectrum, axis=axis).real

    return along(1), along(0)


def height_to_normal(height, *, strength=1.0, filter="sobel3", border="wrap", y="opengl", invert_height=False):
    """(H, W) heights in [0, 1] (or any float units) → (H, W, 3) float32 unit normals."""
    d_col, d_row = gradient(height, filter=filter, border=border)
    s = -strength if invert_height else strength
    nx = -s * d_col
    ny = s * d_row if y == "opengl" else -s * d_row
    normal = np.stack([nx, ny, np.ones_like(nx)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    return normal.astype(np.float32)
