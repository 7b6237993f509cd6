"""Comparisons that explain themselves: on failure, the first differing indices with both values."""

from __future__ import annotations

import numpy as np

from normaltools.vectors import angle_degrees


def _report(mask, actual, expected, what, limit=5):
    indices = np.argwhere(mask)
    lines = [f"{len(indices)} of {mask.size} {what} differ; first ones:"]
    for index in indices[:limit]:
        index = tuple(int(i) for i in index)
        lines.append(f"  at {index}: actual {actual[index]!r}, expected {expected[index]!r}")
    return "\n".join(lines)


def assert_close(actual, expected, *, atol=0.0, rtol=0.0, what="values"):
    actual = np.asarray(actual)
    expected = np.asarray(expected)
    assert actual.shape == expected.shape, f"shape {actual.shape} != {expected.shape}"
    a = actual.astype(np.float64)
    e = expected.astype(np.float64)
    bad = ~(np.abs(a - e) <= atol + rtol * np.abs(e))
    bad |= np.isnan(a) != np.isnan(e)
    assert not bad.any(), _report(bad, actual, expected, what)


def assert_equal(actual, expected, *, what="values"):
    actual = np.asarray(actual)
    expected = np.asarray(expected)
    assert actual.shape == expected.shape, f"shape {actual.shape} != {expected.shape}"
    assert actual.dtype == expected.dtype, f"dtype {actual.dtype} != {expected.dtype}"
    bad = actual != expected
    assert not bad.any(), _report(bad, actual, expected, what)


def assert_angles_below(actual, expected, degrees, *, what="vectors"):
    """Every vector of ``actual`` within ``degrees`` of the same vector of ``expected``."""
    actual = np.asarray(actual)
    expected = np.asarray(expected)
    assert actual.shape == expected.shape, f"shape {actual.shape} != {expected.shape}"
    angle = angle_degrees(actual, expected)
    bad = ~(angle <= degrees)
    if bad.any():
        worst = np.unravel_index(np.nanargmax(np.where(np.isfinite(angle), angle, np.inf)), angle.shape)
        raise AssertionError(
            _report(bad, actual, expected, what)
            + f"\n  worst angle {angle[worst]:.6f}° at {tuple(int(i) for i in worst)} (limit {degrees}°)"
        )
