"""Values made ready for JSON, one rule for every document the toolkit writes or serves (the bench's
JSON, the studio's answers): NumPy scalars become Python numbers and booleans, arrays lists, and
NaN and ±Inf ``null`` (JSON has no non-finite numbers)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["json_ready"]


def json_ready(value):
    """``value`` with dict keys as strings, tuples and arrays as lists, NumPy scalars as Python
    ones and non-finite floats as None, recursively; anything else as it is."""
    if isinstance(value, dict):
        return {str(key): json_ready(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(item) for item in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
