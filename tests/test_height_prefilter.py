"""Prefiltering a periodic height map to the vertex spacing (``normaltools.height_prefilter``), a
host step of both backends of ``displace_torus``, against the closed form: a periodic Gaussian of
σ texels scales a sinusoid of ω radians per texel by exp(−σ²ω²/2)."""

from __future__ import annotations

import numpy as np
import pytest
from comparison import assert_close, assert_equal

from normaltools.height_prefilter import prefilter_height, prefilter_sigma


def test_sigma_is_half_the_spacing_above_one_texel():
    assert_equal(prefilter_sigma([0.25, 1.0, 1.5, 8.0]), np.array([0.0, 0.0, 0.75, 4.0]))


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
@pytest.mark.parametrize("spacing", [(1.0, 4.0), (6.0, 0.5), (3.0, 5.0)], ids=str)
def test_a_sinusoid_is_scaled_by_the_gaussians_response(spacing, dtype):
    rows, columns = np.mgrid[:64, :96]
    omega_row, omega_column = 2 * np.pi * 3 / 64, 2 * np.pi * 2 / 96
    height = (np.cos(omega_row * rows) * np.cos(omega_column * columns)).astype(dtype)
    sigma_row, sigma_column = prefilter_sigma(spacing)
    gain = np.exp(-0.5 * ((sigma_row * omega_row) ** 2 + (sigma_column * omega_column) ** 2))
    filtered = prefilter_height(height, spacing)
    assert filtered.dtype == dtype and filtered.shape == height.shape
    # the sampled, truncated kernel departs from the continuous response by ~1e-4 at these σ
    assert_close(filtered, gain * height.astype(np.float64), atol=2e-4)


def test_no_blur_below_one_texel_per_vertex_is_a_copy():
    height = np.random.default_rng(1).random((8, 8)).astype(np.float32)
    filtered = prefilter_height(height, (1.0, 0.5))
    assert filtered is not height
    assert_equal(filtered, height)
