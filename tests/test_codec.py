"""Normal codecs: encode and decode as an inverse pair, kernel against reference, error bounds."""

from __future__ import annotations

import numpy as np
import pytest
from comparison import assert_angles_below, assert_close, assert_equal

from normaltools import decode_normals, encode_normals
from normaltools.errors import InvalidDataError, UsageError
from normaltools.vectors import angle_degrees

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)

ALL_BITS = [8, 16, "half", "float"]
DTYPES = {8: np.uint8, 16: np.uint16, "half": np.float16, "float": np.float32}


def _sphere(rng, count, hemisphere=False):
    v = rng.normal(size=(count, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    if hemisphere:
        v[:, 2] = np.abs(v[:, 2])
    return v.astype(np.float32)


def _special_directions():
    """Axes, diagonals, the equator and the octahedron's folds: where codecs have edge cases."""
    axes = np.eye(3)
    points = [*axes, *-axes]
    for sx in (-1, 1):
        for sy in (-1, 1):
            points += [(sx, sy, 0), (sx, 0, sy), (0, sx, sy)]
            for sz in (-1, 1):
                points.append((sx, sy, sz))
    v = np.array(points, dtype=np.float64)
    return (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32)


# Round-trip bounds per encoding on uniformly random directions (max, mean), in degrees.
# rgb and oct cover the sphere; xy the upper hemisphere (tangent space), split by z since its
# error grows at grazing angles.
BOUNDS = {
    ("rgb", 8): (0.40, 0.18),
    ("rgb", 16): (0.002, 0.001),
    ("rgb", "half"): (0.06, 0.02),
    ("rgb", "float"): (1e-4, 1e-5),
    ("oct", 8): (0.65, 0.33),
    ("oct", 16): (0.003, 0.0013),
    ("oct", "half"): (0.15, 0.035),
    ("oct", "float"): (1e-4, 1e-5),
}


@pytest.mark.parametrize("encoding,bits", list(BOUNDS), ids=[f"{e}-{b}" for e, b in BOUNDS])
def test_round_trip_error_bounds(backend, rng, encoding, bits):
    normals = _sphere(rng, 200_000)
    encoded = encode_normals(normals, encoding=encoding, bits=bits, **backend.options)
    assert encoded.dtype == DTYPES[bits] and encoded.shape == (200_000, 3 if encoding == "rgb" else 2)
    decoded = decode_normals(encoded, encoding=encoding, **backend.options)
    assert decoded.dtype == np.float32
    error = angle_degrees(normals, decoded)
    largest, mean = BOUNDS[(encoding, bits)]
    assert error.max() <= largest, f"max error {error.max():.4f}°"
    assert error.mean() <= mean, f"mean error {error.mean():.4f}°"


@pytest.mark.parametrize(
    "bits,bounds", [(8, [(0.5, 0.7), (0.2, 1.7), (0.0, 6.5)]), (16, [(0.5, 0.003), (0.2, 0.01), (0.0, 0.4)])]
)
def test_xy_error_grows_at_grazing_angles(backend, rng, bits, bounds):
    normals = _sphere(rng, 200_000, hemisphere=True)
    decoded = decode_normals(
        encode_normals(normals, encoding="xy", bits=bits, **backend.options), encoding="xy", **backend.options
    )
    error = angle_degrees(normals, decoded)
    for z_min, largest in bounds:
        band = normals[:, 2] >= z_min
        assert error[band].max() <= largest, f"z ≥ {z_min}: {error[band].max():.4f}°"
    steep = error[normals[:, 2] < 0.1].max()
    assert steep > 4 * error[normals[:, 2] >= 0.5].max()


@pytest.mark.parametrize("bits", ALL_BITS)
@pytest.mark.parametrize("encoding", ["rgb", "xy", "oct"])
def test_kernel_matches_reference(queue, rng, encoding, bits):
    normals = np.concatenate([_sphere(rng, 5000, hemisphere=encoding == "xy"), _special_directions()])
    if encoding == "xy":
        normals = normals[normals[:, 2] >= 0]
    kernel = encode_normals(normals, encoding=encoding, bits=bits, queue=queue)
    reference = encode_normals(normals, encoding=encoding, bits=bits, backend="numpy")
    assert kernel.dtype == reference.dtype == DTYPES[bits]
    if DTYPES[bits] in (np.uint8, np.uint16, np.float16):
        assert_equal(kernel, reference)
    else:
        assert_close(kernel, reference, atol=1e-6)
    for renormalize in (True, False):
        decoded = decode_normals(kernel, encoding=encoding, renormalize=renormalize, queue=queue)
        expected = decode_normals(kernel, encoding=encoding, renormalize=renormalize, backend="numpy")
        assert decoded.dtype == np.float32
        # xy's z = sqrt(1 − x² − y²) cancels near the rim, where a fused multiply-add in the
        # kernel moves z by ~1e-6: compare directions, and lengths.
        assert_angles_below(decoded, expected, 1e-4)
        assert_close(np.linalg.norm(decoded, axis=-1), np.linalg.norm(expected, axis=-1), atol=2e-6)


def test_any_leading_shape(backend, rng):
    normals = _sphere(rng, 6 * 5 * 7).reshape(6, 5, 7, 3)
    encoded = encode_normals(normals, **backend.options)
    assert encoded.shape == (6, 5, 7, 3)
    assert decode_normals(encoded, **backend.options).shape == (6, 5, 7, 3)


def test_flat_normal_codes(backend):
    kwargs = backend.options
    flat = np.float32([[0, 0, 1]])
    assert_equal(encode_normals(flat, **kwargs), np.uint8([[128, 128, 255]]))  # never (127, 127, 255)
    assert_equal(encode_normals(flat, bits=16, **kwargs), np.uint16([[32768, 32768, 65535]]))
    assert_equal(encode_normals(flat, encoding="xy", **kwargs), np.uint8([[128, 128]]))
    assert_equal(encode_normals(flat, encoding="oct", **kwargs), np.uint8([[128, 128]]))
    assert_equal(encode_normals(flat, bits="half", **kwargs), np.float16([[0.5, 0.5, 1.0]]))
    # 128/255·2 − 1 = 1/255: the flat code decodes to within 0.23° of (0, 0, 1)
    decoded = decode_normals(np.uint8([[128, 128, 255]]), **kwargs)
    assert decoded.dtype == np.float32
    assert angle_degrees(decoded, np.float32([[0, 0, 1]]))[0] < 0.32


def test_the_notes_encoding_of_a_direction(backend):
    """rgb = n·0.5 + 0.5: (3, 1.5, 0.9) normalized is (0.864, 0.432, 0.259) → (0.93, 0.72, 0.63)."""
    n = np.float32([3, 1.5, 0.9])
    n /= np.linalg.norm(n)
    stored = encode_normals(n[np.newaxis], bits="float", **backend.options)[0]
    assert_close(stored, np.float32([0.932, 0.716, 0.630]), atol=1e-3)
    assert_close(decode_normals(stored[np.newaxis], **backend.options)[0], n, atol=1e-6)


@pytest.mark.stability
def test_zero_length_decodes_to_flat_and_is_counted(backend):
    kwargs = backend.options
    stored = np.uint8([[128, 128, 128], [127, 127, 127], [128, 128, 255], [255, 128, 128]])
    normals, invalid = decode_normals(stored, return_invalid=True, **kwargs)
    assert normals.dtype == np.float32 and invalid.dtype == bool
    assert np.isfinite(normals).all()
    assert invalid.tolist() == [True, True, False, False]
    assert_equal(normals[:2], np.float32([[0, 0, 1], [0, 0, 1]]))
    for renormalize in (True, False):
        exact_zero = np.float32([[0.5, 0.5, 0.5]])
        normals, invalid = decode_normals(exact_zero, renormalize=renormalize, return_invalid=True, **kwargs)
        assert_equal(normals, np.float32([[0, 0, 1]]))
        assert invalid.tolist() == [True]


@pytest.mark.stability
def test_xy_outside_the_unit_disc_stays_finite(backend):
    kwargs = backend.options
    stored = np.uint8([[255, 255], [0, 0], [255, 0]])  # x² + y² = 2 > 1: z clamps to 0
    normals = decode_normals(stored, encoding="xy", **kwargs)
    assert np.isfinite(normals).all()
    assert_close(normals[:, 2], np.zeros(3, np.float32), atol=0)
    assert_close(np.linalg.norm(normals, axis=1), np.ones(3), atol=1e-6)


@pytest.mark.stability
def test_octahedral_encodes_vectors_near_the_float_limit(backend):
    """Octahedral encoding keeps only the direction; |x| + |y| + |z| of these overflows float32,
    so they are scaled by a power of two first and encode like their unit directions."""
    kwargs = backend.options
    huge = np.float32([[3e38, 3e38, 3e38], [-3e38, 1, -3e38], [0, -3.4e38, 1e30], [3e38, -2e38, -1e38]])
    unit = (huge / np.linalg.norm(huge.astype(np.float64), axis=1, keepdims=True)).astype(np.float32)
    for bits in (16, "float"):
        codes = encode_normals(huge, encoding="oct", bits=bits, **kwargs)
        assert np.isfinite(codes.astype(np.float64)).all()
        assert_equal(codes, encode_normals(unit, encoding="oct", bits=bits, **kwargs))
        assert angle_degrees(decode_normals(codes, encoding="oct", **kwargs), unit).max() < 0.003


@pytest.mark.stability
def test_texels_below_the_horizon_decode_as_stored(backend):
    """z ≤ 0 texels (blue ≤ 128 in rgb, the lower half of the octahedron) are directions, not
    errors: they decode to the unit vector stored, unflagged and unclamped."""
    kwargs = backend.options
    codes = np.uint8([[128, 128, 0], [255, 128, 64], [0, 128, 127]])  # z from −1 to just below 0
    normals, invalid = decode_normals(codes, return_invalid=True, **kwargs)
    expected = codes.astype(np.float64) / 255 * 2 - 1
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    assert not invalid.any() and (normals[:, 2] <= 0).all()
    assert_close(normals, expected.astype(np.float32), atol=1e-6)
    below = np.float32([[0.6, 0.0, -0.8], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    back = decode_normals(encode_normals(below, encoding="oct", bits="float", **kwargs), encoding="oct", **kwargs)
    assert_close(back, below, atol=1e-6)


@pytest.mark.stability
def test_octahedral_folds_and_axes(backend):
    kwargs = backend.options
    directions = _special_directions()
    for bits in (8, 16):
        decoded = decode_normals(
            encode_normals(directions, encoding="oct", bits=bits, **kwargs), encoding="oct", **kwargs
        )
        assert angle_degrees(directions, decoded).max() < (0.65 if bits == 8 else 0.003)
    down = encode_normals(np.float32([[0, 0, -1]]), encoding="oct", bits="float", **kwargs)
    assert_close(decode_normals(down, encoding="oct", **kwargs), np.float32([[0, 0, -1]]), atol=1e-6)


def test_bad_input():
    with pytest.raises(UsageError, match="encoding must be one of"):
        encode_normals(np.zeros((1, 3)), encoding="bc5")
    with pytest.raises(UsageError, match="bits must be"):
        encode_normals(np.zeros((1, 3)), bits=10)
    with pytest.raises(InvalidDataError, match="2 of 3 normals are NaN"):
        encode_normals(np.float32([[np.nan, 0, 1], [0, np.inf, 0], [0, 0, 1]]))
    with pytest.raises(InvalidDataError, match="zero-length"):
        encode_normals(np.zeros((2, 3)), encoding="oct")
    with pytest.raises(InvalidDataError, match="shape"):
        encode_normals(np.zeros((4, 2)))
    with pytest.raises(InvalidDataError, match="2 channels"):
        decode_normals(np.zeros((4, 3), np.uint8), encoding="xy")
    with pytest.raises(InvalidDataError, match="uint8, uint16"):
        decode_normals(np.zeros((4, 3), np.int32))
    with pytest.raises(InvalidDataError, match="NaN"):
        decode_normals(np.float32([[np.nan, 0.5, 1]]))
    for huge in (3e38, -5.0, 2.5):  # c·2 − 1 would overflow, or cannot be a compressed normal
        with pytest.raises(InvalidDataError, match="range-compressed normals lie in"):
            decode_normals(np.float32([[huge, 0.5, 1]]))


@pytest.mark.parametrize("dtype", [">u2", ">f4", ">f2", "<u2"])
@pytest.mark.parametrize("encoding", ["rgb", "oct"])
def test_byte_order_of_stored_normals(queue, rng, encoding, dtype):
    normals = _sphere(rng, 500)
    native = np.dtype(dtype).newbyteorder("=")
    bits = {"u2": 16, "f4": "float", "f2": "half"}[native.str[1:]]
    stored = encode_normals(normals, encoding=encoding, bits=bits, queue=queue)
    swapped = stored.astype(dtype)
    for kwargs in (dict(queue=queue), dict(backend="numpy")):
        decoded = decode_normals(swapped, encoding=encoding, **kwargs)
        assert decoded.dtype == np.float32
        assert_equal(decoded, decode_normals(stored, encoding=encoding, **kwargs))
    assert_equal(encode_normals(normals.astype(">f4"), encoding=encoding, bits=bits, queue=queue), stored)


# --- inputs where a codec used to break --------------------------------------------------------


@pytest.mark.stability
@pytest.mark.parametrize(
    "normals,encoding,bits",
    [
        ([[7e4, 0, 1]], "rgb", "half"),  # 7e4·0.5 + 0.5 stored as given; 1.4e5 overflows half
        ([[1.4e5, 0, 1]], "rgb", "half"),
        ([[1.4e5, 0, 1]], "xy", "half"),
        ([[3e38, 0, 0]], "rgb", "float"),  # 3e38·0.5 + 0.5 fine, but not a normal
        ([[2.0, 0, 0]], "xy", 8),  # no unit vector has a component of 2
    ],
    ids=["rgb-half-7e4", "rgb-half-1.4e5", "xy-half-1.4e5", "rgb-float-3e38", "xy-8-2"],
)
def test_non_unit_vectors_are_refused_by_rgb_and_xy(backend, normals, encoding, bits):
    with pytest.raises(InvalidDataError, match="normalize the normals first"):
        encode_normals(np.float32(normals), encoding=encoding, bits=bits, **backend.options)


@pytest.mark.stability
@pytest.mark.parametrize(
    "vector",
    [[3e38, -3e38, 0], [3e38, 3e38, -3e38], [-3.4e38, 1e38, 2e38], [1e-40, 0, -1e-41], [1e-45, 1e-45, 1e-45]],
    ids=["overflowing-l1", "three-huge-lower", "mixed-huge", "subnormal-lower", "smallest-subnormal"],
)
def test_octahedral_encodes_the_direction_of_any_finite_vector(backend, vector):
    """The L1 norm of [3e38, −3e38, 0] overflowed to inf, which mapped it to +Z; the direction
    (closed form, float64) must come back within the storage's bound."""
    v = np.float32([vector])
    exact = v[0].astype(np.float64)  # the float32 input itself (subnormals are coarse)
    direction = exact / np.linalg.norm(exact)
    for bits, limit in ((8, 0.65), (16, 0.003), ("float", 1e-4)):
        stored = encode_normals(v, encoding="oct", bits=bits, **backend.options)
        decoded = decode_normals(stored, encoding="oct", **backend.options)
        assert np.isfinite(decoded).all()
        assert angle_degrees(decoded, direction[np.newaxis])[0] < limit, bits
