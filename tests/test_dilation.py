"""Padding around uv islands (``normaltools.dilation``), a host step of both backends of
``bake_normals``, against a brute-force search: each uncovered texel within ``padding``
(Chebyshev distance) of a covered one takes the value of its nearest covered texel."""

from __future__ import annotations

import numpy as np
import pytest
from comparison import assert_equal

from normaltools.dilation import dilate


def _nearest_by_search(covered):
    """(Chebyshev distance, row, column) of the nearest covered texel of every texel, by brute force,
    and whether that nearest texel is unique."""
    rows, columns = np.nonzero(covered)
    grid_rows, grid_columns = np.indices(covered.shape)
    distance = np.maximum(np.abs(grid_rows[..., None] - rows), np.abs(grid_columns[..., None] - columns))
    nearest = distance.min(axis=-1)
    unique = (distance == nearest[..., None]).sum(axis=-1) == 1
    which = distance.argmin(axis=-1)
    return nearest, rows[which], columns[which], unique


@pytest.mark.parametrize("padding", [0, 1, 3, 40])
def test_uncovered_texels_take_their_nearest_covered_value(padding):
    rng = np.random.default_rng(padding)
    covered = np.zeros((23, 31), bool)
    covered[rng.integers(0, 23, 9), rng.integers(0, 31, 9)] = True
    values = rng.random((23, 31, 3)).astype(np.float32)
    fill = np.float32([0, 0, 1])
    result, filled = dilate(values, covered, padding, fill)
    distance, row, column, unique = _nearest_by_search(covered)
    assert result.dtype == np.float32 and result is not values
    assert_equal(result[covered], values[covered])
    assert_equal(filled, ~covered & (distance <= padding))
    beyond = ~covered & (distance > padding)
    assert_equal(result[beyond], np.broadcast_to(fill, result[beyond].shape))
    decided = filled & unique  # where two covered texels are equally near, either is right
    assert_equal(result[decided], values[row[decided], column[decided]])


def test_a_single_texel_pads_a_square():
    covered = np.zeros((9, 9), bool)
    covered[4, 4] = True
    values = np.zeros((9, 9), np.float32)
    values[4, 4] = 7
    result, _ = dilate(values, covered, 2, np.float32(-1))
    square = np.full((9, 9), -1, np.float32)
    square[2:7, 2:7] = 7
    assert_equal(result, square)


def test_nothing_covered_is_all_fill_and_everything_covered_is_unchanged():
    values = np.ones((4, 5), np.float32)
    assert_equal(dilate(values, np.zeros((4, 5), bool), 3, np.float32(0))[0], np.zeros((4, 5), np.float32))
    assert_equal(dilate(values, np.ones((4, 5), bool), 3, np.float32(0))[0], values)
