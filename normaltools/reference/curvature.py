"""NumPy reference for curvature from a normal map: written for clarity, not speed; the ground
truth ``kernels/curvature.cl`` is tested against. It leans on ``scipy.ndimage.gaussian_filter1d``
for the smoothing, an implementation independent of the kernel's.

docs/conventions.md ("Reading a normal map"): ``κ = ½·div(n.x, n.y)`` with derivatives in texels
along u (column) and v (up = −row):
``κ = ½·(∂n.x/∂col − ∂n.y/∂row)`` in the OpenGL convention, ``½·(∂n.x/∂col + ∂n.y/∂row)`` in
DirectX. Positive where convex (bump tops, ridges); 1/R on a sphere cap of radius R texels.
Each scale σ (texels) smooths n.x and n.y with a Gaussian (truncated at 4σ, scipy's default)
before the central differences; σ = 0 smooths nothing; the results of several scales are averaged.
Normals are normalized first; zero-length ones count as flat.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy.ndimage import gaussian_filter1d

#: Our border names → scipy.ndimage / numpy.pad modes.
MODES: dict[str, tuple[str, Literal["wrap", "symmetric"]]] = {
    "wrap": ("wrap", "wrap"),
    "reflect": ("reflect", "symmetric"),
}


def normal_curvature(normals, *, scales=(1.0,), y="opengl", border="wrap"):
    """(H, W, 3) normals → (H, W) float32 mean curvature in 1/texels."""
    n = np.asarray(normals, dtype=np.float64)
    length = np.linalg.norm(n, axis=-1)
    valid = length > 1e-6
    nx = np.where(valid, n[..., 0] / np.where(valid, length, 1), 0.0)
    ny = np.where(valid, n[..., 1] / np.where(valid, length, 1), 0.0)
    ndimage_mode, pad_mode = MODES[border]
    total = np.zeros(nx.shape)
    for sigma in scales:
        sx, sy = nx, ny
        if sigma > 0:
            for axis in (0, 1):
                sx = gaussian_filter1d(sx, sigma, axis=axis, mode=ndimage_mode, truncate=4.0)
                sy = gaussian_filter1d(sy, sigma, axis=axis, mode=ndimage_mode, truncate=4.0)
        px = np.pad(sx, 1, mode=pad_mode)
        py = np.pad(sy, 1, mode=pad_mode)
        d_col = (px[1:-1, 2:] - px[1:-1, :-2]) / 2
        d_row = (py[2:, 1:-1] - py[:-2, 1:-1]) / 2
        total += 0.5 * (d_col - d_row if y == "opengl" else d_col + d_row)
    return (total / len(scales)).astype(np.float32)
