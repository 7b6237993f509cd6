"""Border rules: where a filter reads when it reaches past the edge of an image.

The names follow docs/conventions.md; the comments give the NumPy/OpenCV equivalents. ``border_index`` turns
any integer positions into valid indices; the OpenCL dispatch builds its row and column tables
with it (the NumPy references use ``numpy.pad`` instead, an independent implementation).
"""

from __future__ import annotations

import numpy as np

from .choices import BORDERS  # noqa: F401 (re-exported)
from .errors import UsageError

__all__ = [
    "check_border",
    "border_index",
]


def check_border(border: str) -> str:
    """``border`` when it is one of `BORDERS`; raises `UsageError` otherwise."""
    if not isinstance(border, str) or border not in BORDERS:
        raise UsageError(f"border must be one of {', '.join(BORDERS)}, not {border!r}")
    return border


def border_index(positions, n: int, border: str) -> np.ndarray:
    """Map integer ``positions`` (any, possibly far outside) to indices in ``[0, n)``.

    Reflections are periodic, so positions several lengths away still land inside (this is what
    a 5-tap filter on a 2-texel image needs); a single texel maps everything to 0.
    """
    check_border(border)
    if n <= 0:
        raise UsageError("cannot index an empty axis")
    positions = np.asarray(positions, dtype=np.int64)
    if border == "wrap":
        index = np.mod(positions, n)
    elif border == "clamp":
        index = np.clip(positions, 0, n - 1)
    elif border == "mirror":
        if n == 1:
            return np.zeros_like(positions)
        period = 2 * (n - 1)
        index = np.mod(positions, period)
        index = np.where(index >= n, period - index, index)
    else:  # reflect
        period = 2 * n
        index = np.mod(positions, period)
        index = np.where(index >= n, period - 1 - index, index)
    return index
