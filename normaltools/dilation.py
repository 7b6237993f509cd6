"""Padding a baked map past its uv islands: uncovered texels near an island take the value of
the nearest covered texel, so that filtering and mipmaps do not pull the background into the
islands' edges (``bake_normals``, step 5, on either backend).

NumPy and SciPy only (no OpenCL runtime); tests/test_dilation.py holds it against a brute-force
search of the nearest covered texel by Chebyshev distance.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

__all__ = ["dilate"]


def dilate(values, covered, padding, fill):
    """Padding: each uncovered texel within ``padding`` (Chebyshev distance) of a covered one takes
    the value of its nearest covered texel (chessboard distance transform, SciPy's tie order);
    farther texels get ``fill``. Returns ``(values, filled mask)``."""
    values = values.copy()
    if padding <= 0 or covered.all() or not covered.any():
        if not covered.any():
            values[...] = fill
        else:
            values[~covered] = fill
        return values, np.zeros(covered.shape, bool)
    # scipy's return type adds the None it returns when every output was given to fill (not here)
    distance, (rows, cols) = ndimage.distance_transform_cdt(  # pyright: ignore[reportGeneralTypeIssues]
        ~covered, metric="chessboard", return_indices=True
    )
    filled = (~covered) & (distance <= padding)
    values[filled] = values[rows[filled], cols[filled]]
    values[~covered & ~filled] = fill
    return values, filled
