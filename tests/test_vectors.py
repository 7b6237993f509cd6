"""Vector helpers: unit vectors with a validity mask, angles in the atan2 form."""

from __future__ import annotations

import numpy as np
import pytest
from comparison import assert_close, assert_equal

from normaltools.vectors import angle_degrees, unitize


@pytest.mark.stability
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_unitize_lengths_beyond_the_float_range(dtype):
    """|v|² overflows for components near the float limit: those vectors still have a direction
    (found by scaling with a power of two first); zero, NaN and infinite ones are invalid zeros."""
    big = np.finfo(dtype).max / 2
    vectors = np.array(
        [[big, big, 0], [-big, big, big], [0, 0, big], [0, 0, 0], [np.inf, 0, 0], [np.nan, 1, 1], [3, 4, 0]], dtype
    )
    with np.errstate(all="raise"):  # no overflow on the way
        unit, valid = unitize(vectors)
    assert unit.dtype == dtype
    assert valid.tolist() == [True, True, True, False, False, False, True]
    s2, s3 = 1 / np.sqrt(2), 1 / np.sqrt(3)
    expected = np.array([[s2, s2, 0], [-s3, s3, s3], [0, 0, 1], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0.6, 0.8, 0]])
    assert_close(unit, expected.astype(dtype), atol=2 * np.finfo(dtype).eps)


def test_unitize_threshold_and_ordinary_vectors_are_unchanged(rng):
    vectors = rng.normal(size=(1000, 3)).astype(np.float32)
    unit, valid = unitize(vectors)
    assert valid.all()
    assert_equal(unit, vectors / np.sqrt(np.sum(vectors * vectors, axis=-1))[:, None])  # the plain formula's bits
    tiny, tiny_valid = unitize(np.float64([[1e-13, 0, 0], [1e-11, 0, 0]]))
    assert tiny_valid.tolist() == [False, True] and tiny[0].tolist() == [0, 0, 0]


def test_angle_is_atan2_of_cross_and_dot():
    assert_close(
        angle_degrees([[1, 0, 0], [1, 0, 0], [1, 0, 0]], [[0, 2, 0], [-3, 0, 0], [1, 1e-9, 0]]),
        np.array([90.0, 180.0, np.degrees(1e-9)]),
        atol=1e-12,
    )
