"""Prefiltering a periodic height map to what a vertex grid can carry, before displacement (a
host step of ``displace_torus`` on either backend; docs/conventions.md "Displacement").

Prefiltering: when one vertex step spans Δ > 1 texels (Δ = W |a| / n_s across, H |b| / n_t down),
the map is blurred first with a periodic Gaussian of σ = Δ/2 texels along that axis — it passes
29 % at the vertex grid's Nyquist frequency and 0.7 % at twice it, so detail the vertices cannot
carry does not alias into false low-frequency relief.

NumPy and SciPy only (no OpenCL runtime); tests/test_height_prefilter.py holds it against the
closed form (a periodic Gaussian scales a sinusoid of ω radians per texel by exp(−σ²ω²/2)).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

__all__ = ["prefilter_height", "prefilter_sigma"]


def prefilter_sigma(spacing):
    """Gaussian σ in texels for a vertex spacing of ``spacing`` texels: Δ/2 above 1 texel, else 0."""
    spacing = np.asarray(spacing, dtype=np.float64)
    return np.where(spacing > 1, spacing / 2, 0.0)


def prefilter_height(height, spacing):
    """Blur a periodic height map to what a vertex grid of the given spacing can carry.

    Parameters
    ----------
    height : (H, W) ndarray, float
    spacing : (float, float)
        Texels per vertex step (down the rows, across the columns).

    Returns
    -------
    (H, W) ndarray, the dtype of ``height`` (a copy; unchanged values where no blur is needed)
    """
    sigma = prefilter_sigma(spacing)
    if not (sigma > 0).any():
        return height.copy()
    return ndimage.gaussian_filter(height, sigma=tuple(sigma), mode="wrap").astype(height.dtype)
