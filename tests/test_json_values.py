"""normaltools.json_values.json_ready: the one rule for JSON documents (the bench's, the studio's)."""

import json
import math

import numpy as np

from normaltools.json_values import json_ready


def test_numpy_values_become_json_and_non_finite_numbers_null():
    value = {
        1: np.float32(0.5),
        "ints": (np.int64(3), np.uint8(255)),
        "flag": np.bool_(True),
        "array": np.array([[1.5, np.nan], [np.inf, -2.0]], np.float32),
        "nested": [{"x": -np.inf}, float("nan"), 7, "text", None],
    }
    ready = json_ready(value)
    assert ready == {
        "1": 0.5,
        "ints": [3, 255],
        "flag": True,
        "array": [[1.5, None], [None, -2.0]],
        "nested": [{"x": None}, None, 7, "text", None],
    }
    assert type(ready["ints"][0]) is int and type(ready["flag"]) is bool and type(ready["1"]) is float
    text = json.dumps(ready, allow_nan=False)  # would raise on NaN/Inf or a NumPy scalar left
    assert json.loads(text) == ready
    assert math.isfinite(json_ready(np.float64(1e308)))
