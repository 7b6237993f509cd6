"""The samples are what their generator makes, and the brick wall tiles."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from comparison import assert_equal

from normaltools import read_image

SAMPLES = Path(__file__).resolve().parent.parent / "samples"


def _generator():
    spec = importlib.util.spec_from_file_location("make_samples", SAMPLES / "make_samples.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", ["brick.png", "bump.png", "sinusoid.png"])
def test_committed_samples_match_their_generator(name):
    generator = _generator()
    stored = read_image(SAMPLES / name)
    assert stored.dtype == np.uint16 and stored.shape[2] == 1
    assert_equal(stored[:, :, 0], generator.to_unorm16(generator.SAMPLES[name]()))


def test_brick_wall_is_tileable():
    """Wrapping the wall onto itself continues the bond: the last column's neighbour across the
    seam is the first column, as in the middle of the wall (a seam looks like any other column)."""
    wall = _generator().brick_wall()
    seam = np.abs(wall[:, -1] - wall[:, 0]).mean()
    typical = np.abs(np.diff(wall, axis=1)).mean()
    assert seam < 2 * typical
    seam_rows = np.abs(wall[-1] - wall[0]).mean()
    assert seam_rows < 2 * np.abs(np.diff(wall, axis=0)).mean()
