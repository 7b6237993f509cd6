"""Vector helpers: unit vectors with a validity mask, angles in the atan2 form."""

from __future__ import annotations

import numpy as np
import pytest
from comparison import assert_close, assert_equal

from normaltools.errors import InvalidDataError
from normaltools.vectors import (
    DECODED_MIN_LENGTH,
    LENGTH_FLOOR,
    LENGTH_FLOOR_FLOAT64,
    UNIT_OR_FLAT_MIN_LENGTH,
    UNITIZE_THRESHOLD,
    angle_degrees,
    normal_field,
    unit_or,
    unitize,
)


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


# --- unit_or: the plain v / |v| with a named threshold and fallback --------------------------------

FLAT = np.array([0.0, 0.0, 1.0])


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_unit_or_axes_and_pythagorean_vectors_are_exact(dtype):
    vectors = np.array([[2, 0, 0], [0, -0.5, 0], [0, 0, 7], [3, 4, 0], [0, -12, 5]], dtype)
    expected = np.array([[1, 0, 0], [0, -1, 0], [0, 0, 1], [0.6, 0.8, 0], [0, -12 / 13, 5 / 13]]).astype(dtype)
    for unit in (
        unit_or(vectors),
        unit_or(vectors, floor=LENGTH_FLOOR),
        unit_or(vectors, FLAT.astype(dtype), min_length=UNIT_OR_FLAT_MIN_LENGTH),
    ):
        assert unit.dtype == dtype
        assert_equal(unit, vectors / np.linalg.norm(vectors, axis=-1, keepdims=True))  # the plain formula's bits
        assert_close(unit, expected, atol=np.finfo(dtype).eps)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_unit_or_keeps_the_plain_formulas_bits(rng, dtype):
    vectors = (rng.normal(size=(1000, 3)) * 2.0 ** rng.integers(-40, 40, (1000, 1))).astype(dtype)
    length = np.linalg.norm(vectors, axis=-1, keepdims=True)
    assert_equal(unit_or(vectors), vectors / length)
    assert_equal(unit_or(vectors, floor=LENGTH_FLOOR), vectors / np.maximum(length, LENGTH_FLOOR))
    assert_equal(unit_or(vectors, FLAT, min_length=DECODED_MIN_LENGTH), np.where(length > 0.01, vectors / length, FLAT))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("min_length", [UNIT_OR_FLAT_MIN_LENGTH, DECODED_MIN_LENGTH], ids=["unit-or-flat", "decoded"])
def test_unit_or_threshold_is_exclusive(dtype, min_length):
    """|v| = min_length has no direction (``length > min_length`` gives one), nor has a shorter v;
    the next longer one has. ``sqrt(t²) = t`` exactly, so (t, 0, 0) is that length."""
    t = dtype(min_length)
    above = np.nextafter(t, dtype(1))
    below = np.nextafter(t, dtype(0))
    vectors = np.array([[t, 0, 0], [below, 0, 0], [0, above, 0], [0, 0, 0]], dtype)
    fallback = np.array([0, 0, 1], dtype)
    with np.errstate(all="raise"):  # no 0/0 on the way, for the vectors that take the fallback
        unit = unit_or(vectors, fallback, min_length=min_length)
        unchanged = unit_or(vectors, min_length=min_length)
    assert unit.dtype == dtype
    assert_equal(unit, np.array([[0, 0, 1], [0, 0, 1], [0, 1, 0], [0, 0, 1]], dtype))
    assert_equal(unchanged, np.array([[t, 0, 0], [below, 0, 0], [0, 1, 0], [0, 0, 0]], dtype))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_unit_or_zero_length_and_floor(dtype):
    """min_length 0: any non-zero length is a direction, however short, but a vector whose square
    underflows has length 0 (unit_or does not rescale; `unitize` does); a floor divides a vector
    shorter than it by the floor instead (a zero vector stays zero, never NaN)."""
    short, tiny, floor = (1e-15, 1e-35, LENGTH_FLOOR) if dtype == np.float32 else (1e-150, 1e-305, LENGTH_FLOOR_FLOAT64)
    vectors = np.array([[0, 0, 0], [short, 0, 0], [tiny, 0, 0], [-4, 0, 0]], dtype)
    with np.errstate(all="ignore"):  # tiny² underflows
        any_length = unit_or(vectors, np.array([9, 9, 9], dtype), min_length=0.0)
        floored = unit_or(vectors, floor=floor)
    assert_equal(any_length, np.array([[9, 9, 9], [1, 0, 0], [9, 9, 9], [-1, 0, 0]], dtype))
    assert_equal(floored, np.array([[0, 0, 0], [1, 0, 0], [dtype(tiny) / dtype(floor), 0, 0], [-1, 0, 0]], dtype))
    assert 0 < floored[2, 0] < 1


def test_unit_or_nan_has_no_direction():
    vectors = np.float32([[np.nan, 0, 1], [0, 0, 2]])
    assert_equal(unit_or(vectors, np.float32([0, 0, 1]), min_length=0.0), np.float32([[0, 0, 1], [0, 0, 1]]))
    floored = unit_or(vectors, floor=LENGTH_FLOOR)  # no threshold: a NaN length spreads to the vector
    assert np.isnan(floored[0]).all() and floored[1].tolist() == [0, 0, 1]


def test_unit_or_fallback_dtype_promotes_and_needs_a_threshold():
    """The result is NumPy's promotion of the vectors and the fallback (the callers' dtypes stay)."""
    assert unit_or(np.float32([[0, 0, 3]]), FLAT, min_length=DECODED_MIN_LENGTH).dtype == np.float64
    assert unit_or(np.float32([[0, 0, 3]]), FLAT.astype(np.float32), min_length=DECODED_MIN_LENGTH).dtype == np.float32
    with pytest.raises(TypeError, match="needs min_length"):
        unit_or(np.float32([[0, 0, 3]]), FLAT)


def test_named_thresholds():
    assert (UNITIZE_THRESHOLD, UNIT_OR_FLAT_MIN_LENGTH, DECODED_MIN_LENGTH) == (1e-12, 1e-6, 0.01)
    assert (LENGTH_FLOOR, LENGTH_FLOOR_FLOAT64) == (1e-30, 1e-300)
    assert np.float32(LENGTH_FLOOR) > 0 and np.float32(LENGTH_FLOOR_FLOAT64) == 0  # hence float64 only


# --- normal_field: the one check of an array of normals ------------------------------------------


def test_normal_field_returns_contiguous_float32():
    field = np.zeros((3, 4, 3))[:, ::-1]  # float64, not contiguous
    checked = normal_field(field)
    assert checked.dtype == np.float32 and checked.flags.c_contiguous and checked.shape == (3, 4, 3)
    assert normal_field([[0, 0, 1]], image=False, floats_only=False).dtype == np.float32  # a list of ints
    assert normal_field(np.zeros((0, 3)), image=False).shape == (0, 3)  # (..., 3): empty is fine
    assert normal_field(np.zeros((2, 1, 2, 3)), image=False).shape == (2, 1, 2, 3)


@pytest.mark.parametrize(
    ("normals", "options", "message"),
    [
        (np.zeros((4, 3)), {}, r"^normals are \(H, W, 3\) arrays of vectors; got shape \(4, 3\) \(decode"),
        (np.zeros((2, 2, 4)), {"what": "base normals"}, r"^base normals are \(H, W, 3\) arrays"),
        (np.zeros((4, 2)), {"image": False}, r"^normals are \(\.\.\., 3\) arrays of vectors; got shape \(4, 2\)"),
        (np.zeros(()), {"image": False}, r"got shape \(\)"),
        (np.zeros((0, 2, 3)), {}, r"^normals are empty \(shape \(0, 2, 3\)\)"),
        (np.zeros((2, 2, 3), np.uint8), {}, r"^normals are float vectors, not uint8 \(stored codes\?"),
        (np.float32([[[np.nan, 0, 1], [0, np.inf, 0], [0, 0, 1]]] * 2), {}, r"^4 of 6 normals are NaN or infinite$"),
        (np.float64([[np.nan, 0, 1], [0, 1e39, 0], [0, 0, 1]]), {"image": False}, r"^2 of 3 normals are NaN"),
    ],
    ids=["rank", "channels", "any-leading", "scalar", "empty", "codes", "nan", "float32-overflow"],
)
def test_normal_field_refuses(normals, options, message):
    """Float64 beyond float32's range is infinite once cast, and refused as such."""
    with pytest.raises(InvalidDataError, match=message), np.errstate(over="ignore"):
        normal_field(normals, **options)
