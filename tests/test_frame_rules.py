"""The rules shared by every tangent-frame computation (``normaltools.frame_rules``), against the
closed form: Duff et al.'s basis written out at the poles and the equator, and its defining
properties (unit, orthogonal, ``cross(n, b1) = b2``) everywhere."""

from __future__ import annotations

import numpy as np
import pytest
from comparison import assert_close

from normaltools import frame_rules
from normaltools.frame_rules import FALLBACK, FrameStatus

#: (n, b1, b2) by hand from σ = copysign(1, n_z), a = −1/(σ + n_z), b = n_x n_y a:
#: b1 = (1 + σ n_x² a, σ b, −σ n_x), b2 = (b, σ + n_y² a, −n_y).
CLOSED_FORM = [
    ((0, 0, 1), (1, 0, 0), (0, 1, 0)),
    ((0, 0, -1), (1, 0, 0), (0, -1, 0)),
    ((1, 0, 0), (0, 0, -1), (0, 1, 0)),  # σ = +1 (n_z = +0), a = −1
    ((0, 1, 0), (1, 0, 0), (0, 0, -1)),
    ((0.6, 0, 0.8), (0.8, 0, -0.6), (0, 1, 0)),  # a = −1/1.8, 1 − 0.36/1.8 = 0.8
]


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
@pytest.mark.parametrize("normal, b1, b2", CLOSED_FORM, ids=[str(n) for n, _, _ in CLOSED_FORM])
def test_duff_basis_matches_the_closed_form(normal, b1, b2, dtype):
    got1, got2 = frame_rules.orthonormal_basis(np.array([normal], dtype))
    assert got1.dtype == got2.dtype == dtype
    limit = 1e-7 if dtype == np.float32 else 1e-15
    assert_close(got1[0], np.array(b1, np.float64), atol=limit, what="b1")
    assert_close(got2[0], np.array(b2, np.float64), atol=limit, what="b2")


def test_duff_basis_is_right_handed_orthonormal(rng):
    normals = rng.normal(size=(500, 3))
    normals[:50, 2] = -0.0  # the equator from below: copysign, not sign
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    b1, b2 = frame_rules.orthonormal_basis(normals)
    ones = np.ones(len(normals))
    assert_close(np.linalg.norm(b1, axis=-1), ones, atol=1e-14)
    assert_close(np.linalg.norm(b2, axis=-1), ones, atol=1e-14)
    assert_close(np.sum(b1 * normals, -1), 0 * ones, atol=1e-14)
    assert_close(np.cross(normals, b1), b2, atol=1e-14, what="cross(n, b1) = b2")


def test_fallback_is_every_flag_that_replaces_the_frame():
    assert FALLBACK == FrameStatus.NO_CONTRIBUTION | FrameStatus.TANGENT_PARALLEL | FrameStatus.UP_PARALLEL
    assert not FALLBACK & FrameStatus.MIRRORED_UV  # reported, the frame is kept
