"""Normalization cube maps: kernel against reference, reference against closed-form math."""

from __future__ import annotations

import math

import numpy as np
import pytest
from comparison import assert_close, assert_equal

from normaltools import cubemap
from normaltools.errors import InvalidDataError, UsageError
from normaltools.reference import cubemap as reference
from normaltools.vectors import angle_degrees

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)

STORAGES = tuple(cubemap.STORAGES)
LOOKUP_MODES = [("nearest", True), ("bilinear", False), ("bilinear", True)]
LOOKUP_IDS = ["nearest", "bilinear-clamped", "bilinear-seamless"]

#: Largest per-component error of a stored texel, in units of the decoded vector.
COMPONENT_ERROR = {
    "unorm8": 1 / 255,  # half a step of 2/255
    "cg": 2 / 255,  # (254/255) v plus rounding noise: up to a full step from v at the ends
    "snorm8": 0.5 / 127,
    "unorm16": 1 / 65535,
    "half": 2.0**-11,  # half an ulp of float16 just below 1 (2^-11 / 2), times 2 for expansion
    "float": 1e-6,
}

AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float32)

#: docs/conventions.md's face table, written out literally (not from FACE_AXES): face -> direction(sc, tc).
CONVENTION_FACES = [
    lambda sc, tc: (np.ones_like(sc), -tc, -sc),  # +X (1, -tc, -sc)
    lambda sc, tc: (-np.ones_like(sc), -tc, sc),  # -X (-1, -tc, sc)
    lambda sc, tc: (sc, np.ones_like(sc), tc),  # +Y (sc, 1, tc)
    lambda sc, tc: (sc, -np.ones_like(sc), -tc),  # -Y (sc, -1, -tc)
    lambda sc, tc: (sc, -tc, np.ones_like(sc)),  # +Z (sc, -tc, 1)
    lambda sc, tc: (-sc, -tc, -np.ones_like(sc)),  # -Z (-sc, -tc, -1)
]
#: docs/conventions.md's lookup table, literally: face -> (sc, tc, ma) of a direction (x, y, z).
CONVENTION_LOOKUP = [
    lambda x, y, z: (-z, -y, x),  # +X sc = -rz, tc = -ry
    lambda x, y, z: (z, -y, x),  # -X sc = +rz, tc = -ry
    lambda x, y, z: (x, z, y),  # +Y sc = +rx, tc = +rz
    lambda x, y, z: (x, -z, y),  # -Y sc = +rx, tc = -rz
    lambda x, y, z: (x, -y, z),  # +Z sc = +rx, tc = -ry
    lambda x, y, z: (-x, -y, z),  # -Z sc = -rx, tc = -ry
]


def design_texel_units(size):
    """normalize(direction through every texel centre), (6, N, N, 3) float64, from docs/conventions.md."""
    centre = (2 * (np.arange(size) + 0.5) / size - 1).astype(np.float64)
    tc, sc = np.meshgrid(centre, centre, indexing="ij")  # row j -> tc, column i -> sc
    directions = np.stack([np.stack(CONVENTION_FACES[face](sc, tc), axis=-1) for face in range(6)])
    return directions / np.linalg.norm(directions, axis=-1, keepdims=True)


def design_lookup(directions):
    """Face (largest |component|, ties x before y before z), s and t, in float64, from docs/conventions.md."""
    r = np.asarray(directions, np.float64)
    a = np.abs(r)
    axis = np.where((a[:, 0] >= a[:, 1]) & (a[:, 0] >= a[:, 2]), 0, np.where(a[:, 1] >= a[:, 2], 1, 2))
    face = 2 * axis + (r[np.arange(len(r)), axis] < 0)
    s, t = np.empty(len(r)), np.empty(len(r))
    for f in range(6):
        mask = face == f
        sc, tc, ma = CONVENTION_LOOKUP[f](*r[mask].T)
        s[mask] = (sc / np.abs(ma) + 1) / 2
        t[mask] = (tc / np.abs(ma) + 1) / 2
    return face, s, t


def sign_combinations(vector):
    return np.array(
        [[sx * vector[0], sy * vector[1], sz * vector[2]] for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)],
        np.float32,
    )


def structured_directions():
    """Ties (|x| = |y|, |x| = |y| = |z|), axes, edges, corners, zero, denormal and non-finite."""
    return np.concatenate(
        [
            AXES,
            sign_combinations([1, 1, 0]),
            sign_combinations([1, 0, 1]),
            sign_combinations([0, 1, 1]),
            sign_combinations([1, 1, 1]),
            sign_combinations([2.5, 2.5, 1]),
            sign_combinations([3, 1.5, 0.9]),
            sign_combinations([1, 1 - 1e-7, 0.3]),
            sign_combinations([1, 0.25, 0.5]),  # s, t on texel boundaries of N = 8 (and 4, 2)
            sign_combinations([1, 0.0625, 0.9375]),  # texel centres of N = 8: bilinear weights 0/1
            sign_combinations([1, 1e-40, 3e-39]),  # denormal minor components of a normal major
            np.array(
                [
                    [0, 0, 0],
                    [-0.0, 0, -0.0],
                    [1e-40, 0, 0],
                    [1e-30, 0, 0],
                    [3e38, 3e38, 1],
                    [np.nan, 0, 0],
                    [np.inf, 1, 1],
                    [0, -np.inf, 0],
                    [1, 1, np.nan],
                ],
                np.float32,
            ),
        ]
    )


def random_directions(rng, count):
    directions = rng.standard_normal((count, 3))
    directions *= rng.uniform(0.01, 100, (count, 1))  # any length
    return directions.astype(np.float32)


# --- build ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("storage", STORAGES)
@pytest.mark.parametrize("size", [1, 2, 7, 16, 33, 48, 100, 256])
def test_build_kernel_matches_reference(queue, storage, size):
    # 16, 48 and 256 take the unorm8 span kernel (256: 16 spans, 128 row pairs); the others, and
    # the other storages, the per-position kernel. 256 also stores half denormals near 0.
    actual = cubemap.normalization_cubemap(size, storage=storage, queue=queue)
    expected = reference.normalization_cubemap(size, storage)
    assert actual.dtype == cubemap.storage_dtype(storage)
    assert actual.shape == (6, size, size, 3)
    if storage == "float":
        assert_close(actual, expected, atol=1e-6)
    else:  # integer storage and half: bit for bit
        assert_equal(actual, expected)


def test_backends_agree_through_the_public_function(backend):
    """The public function on this backend against docs/conventions.md's closed form (float64, rounded), and
    against NumPy's public function."""
    cube = cubemap.normalization_cubemap(32, **backend.options)
    assert cube.dtype == np.uint8
    exact = (design_texel_units(32) / 2 + 0.5) * 255
    on_a_boundary = np.abs(exact - np.floor(exact) - 0.5) < 1e-4
    differs = (cube != np.rint(exact)) & ~on_a_boundary
    assert not differs.any(), f"{int(differs.sum())} texels differ from round(255 (u/2 + 1/2))"
    if backend.name == "opencl":
        assert_equal(cube, cubemap.normalization_cubemap(32, backend="numpy"))


def test_face_table_round_trip(rng):
    directions = random_directions(rng, 20000)
    face, sc, tc, valid = reference.select_face(directions)
    assert valid.all()
    assert (np.abs(sc) <= 1).all() and (np.abs(tc) <= 1).all()
    back = reference.face_direction(face, sc, tc)
    assert back.dtype == np.float32
    assert angle_degrees(back, directions).max() < 1e-4
    # the selected face's axis is the largest component, with its sign
    axis, sign = face // 2, np.where(face % 2 == 0, 1, -1)
    major = np.take_along_axis(directions, axis[:, None], axis=1)[:, 0]
    assert (np.sign(major) == sign).all()
    assert (np.abs(major) == np.abs(directions).max(axis=1)).all()


def test_face_matrices_are_signed_permutations():
    """Each matrix is a signed permutation (entries 0 and ±1, one non-zero per row and column),
    and face f's is the conventions': it maps (sc, tc, 1) to the conventions' direction of face f (a swapped
    or re-signed table fails here)."""
    assert reference.FACE_AXES.shape == (6, 3, 3)
    sc, tc = np.meshgrid(np.float32([-0.75, 0.25, 0.5]), np.float32([-0.5, 0.125, 1]))
    for face, axes in enumerate(reference.FACE_AXES):
        assert set(np.unique(axes).tolist()) <= {-1.0, 0.0, 1.0}
        assert_equal(np.abs(axes).sum(axis=0), np.ones(3, np.float32))
        assert_equal(np.abs(axes).sum(axis=1), np.ones(3, np.float32))
        assert_equal(axes @ axes.T, np.eye(3, dtype=np.float32))
        mapped = np.einsum("ij,...j->...i", axes, np.stack([sc, tc, np.ones_like(sc)], axis=-1))
        assert_equal(mapped, np.stack(CONVENTION_FACES[face](sc, tc), axis=-1).astype(np.float32))


def test_texel_directions_follow_the_design_table():
    size = 6
    unit = design_texel_units(size)
    directions = reference.texel_directions(size).astype(np.float64)
    assert_close(directions / np.linalg.norm(directions, axis=-1, keepdims=True), unit, atol=1e-7)
    # texel centres: one rounding, exactly antisymmetric (the unorm8 kernel relies on it)
    for n in (1, 7, 48, 1000, 8192):
        centre = reference.texel_coordinate(np.arange(n), n)
        assert centre.dtype == np.float32
        assert_equal(centre[::-1], -centre)
        assert_close(centre, 2 * (np.arange(n) + 0.5) / n - 1, atol=2.0**-24)


#: The closed-form quantization of an exact value x (float64) and how close x may lie to a
#: rounding boundary before float32 arithmetic may legitimately round the other way.
CLOSED_FORM_STORAGE = {
    "unorm8": (lambda u: (u / 2 + 0.5) * 255, np.rint, 1e-4),
    "cg": (lambda u: 128 + 127 * u, np.floor, 1e-4),  # the Cg Tutorial's truncation
    "snorm8": (lambda u: 127 * u, np.rint, 1e-4),
    "unorm16": (lambda u: (u / 2 + 0.5) * 65535, np.rint, 1e-2),
}


@pytest.mark.parametrize("storage", STORAGES)
@pytest.mark.parametrize("size", [5, 32])
def test_build_is_the_closed_form_quantization(backend, storage, size):
    # Truth: docs/conventions.md's table and normalization in float64, then each storage's formula.
    unit = design_texel_units(size)
    cube = cubemap.normalization_cubemap(size, storage=storage, **backend.options)
    assert cube.dtype == cubemap.storage_dtype(storage)
    if storage in CLOSED_FORM_STORAGE:
        scale, quantize, margin = CLOSED_FORM_STORAGE[storage]
        exact = scale(unit)
        boundary = 0.0 if quantize is np.floor else 0.5
        distance = np.abs((exact - boundary) - np.round(exact - boundary))
        # exactly on a boundary (0 -> 127.5 rounds to even, 128; 1 -> 255 for cg) is tested too
        near_boundary = (distance < margin) & (distance > 0)
        assert near_boundary.mean() < 0.01
        expected = quantize(exact)
        assert_equal(np.where(near_boundary, 0, cube.astype(np.float64)), np.where(near_boundary, 0, expected))
        assert (np.abs(cube - expected) <= 1).all()
    elif storage == "half":
        exact = unit / 2 + 0.5
        half_ulp = np.spacing(np.abs(exact).astype(np.float16)).astype(np.float64) / 2
        assert (np.abs(cube.astype(np.float64) - exact) <= half_ulp + 1e-7).all()
    else:
        assert_close(cube, unit / 2 + 0.5, atol=1e-6)


@pytest.mark.parametrize("storage", STORAGES)
def test_texels_are_unit_length_within_their_quantization(backend, storage):
    cube = cubemap.normalization_cubemap(24, storage=storage, **backend.options)
    length = np.linalg.norm(reference.decode_texels(cube).astype(np.float64), axis=-1)
    bound = math.sqrt(3) * COMPONENT_ERROR[storage]
    assert np.abs(length - 1).max() <= bound


@pytest.mark.parametrize("storage", ["unorm8", "float"])
def test_every_texels_major_axis_is_its_face(backend, storage):
    cube = cubemap.normalization_cubemap(16, storage=storage, **backend.options)
    face, _, _, valid = reference.select_face(reference.decode_texels(cube))
    assert valid.all()
    assert_equal(face, np.broadcast_to(np.arange(6)[:, None, None], face.shape).astype(face.dtype))


def unorm8(component):
    """round(255 (v/2 + 1/2)), half to even, computed by hand in float64."""
    return int(np.rint((component / 2 + 0.5) * 255))


def test_hand_computed_corner_texels(backend):
    # N = 2: the top-left texel of +Z has sc = tc = -1/2, direction (-1/2, 1/2, 1).
    cube = cubemap.normalization_cubemap(2, **backend.options)
    length = math.sqrt(0.25 + 0.25 + 1)
    expected = [unorm8(-0.5 / length), unorm8(0.5 / length), unorm8(1 / length)]
    assert expected == [75, 180, 232]
    assert cube[4, 0, 0].tolist() == expected
    # N = 4, +X, row 0, column 0: sc = tc = -3/4, direction (1, 3/4, 3/4).
    cube = cubemap.normalization_cubemap(4, **backend.options, storage="float")
    length = math.sqrt(1 + 2 * 0.5625)
    assert_close(cube[0, 0, 0], np.array([1, 0.75, 0.75]) / length * 0.5 + 0.5, atol=1e-7)
    # -Y, last row, last column: sc = tc = 3/4, direction (3/4, -1, -3/4).
    assert_close(cube[3, 3, 3], np.array([0.75, -1, -0.75]) / length * 0.5 + 0.5, atol=1e-7)


def test_cg_encoding_truncates_128_plus_127v(backend):
    # N = 3: each face's centre texel is its axis exactly.
    cg = cubemap.normalization_cubemap(3, storage="cg", **backend.options)
    rounded = cubemap.normalization_cubemap(3, storage="unorm8", **backend.options)
    assert cg.dtype == rounded.dtype == np.uint8
    assert cg[0, 1, 1].tolist() == [255, 128, 128]  # 128 + 127 = 255; 0 -> 128
    assert cg[1, 1, 1].tolist() == [1, 128, 128]  # 128 - 127 = 1, not 0
    assert rounded[1, 1, 1].tolist() == [0, 128, 128]  # round(0) = 0, round(127.5) = 128 (even)
    # Where truncation and rounding part: N = 2, +Z, texel (0, 0) is (-1/2, 1/2, 1)/sqrt(3/2);
    # 128 + 127 v = (76.15, 179.85, 231.69) truncates to (76, 179, 231) (rounding: 76, 180, 232).
    cg2 = cubemap.normalization_cubemap(2, storage="cg", **backend.options)
    v = np.array([-0.5, 0.5, 1]) / math.sqrt(1.5)
    assert np.floor(128 + 127 * v).tolist() == [76, 179, 231] != np.rint(128 + 127 * v).tolist()
    assert cg2[4, 0, 0].tolist() == [76, 179, 231]
    # and over a whole cube, against the closed form away from integer boundaries
    exact = 128 + 127 * design_texel_units(16)
    cg16 = cubemap.normalization_cubemap(16, storage="cg", **backend.options)
    clear = np.abs(exact - np.rint(exact)) > 1e-4
    assert_equal(cg16[clear], np.floor(exact[clear]).astype(np.uint8))
    assert (np.floor(exact[clear]) != np.rint(exact[clear])).sum() > 1000  # the probe tells them apart
    # the Cg bias: decoded vectors come back short, by about 1/255 on average
    shortfall = 1 - np.linalg.norm(
        reference.decode_texels(cubemap.normalization_cubemap(32, storage="cg", **backend.options)), axis=-1
    )
    assert 0.5 / 255 < shortfall.mean() < 1.5 / 255


def test_snorm8_stores_signed_vectors(backend):
    cube = cubemap.normalization_cubemap(3, storage="snorm8", **backend.options)
    assert cube.dtype == np.int8
    assert cube[1, 1, 1].tolist() == [-127, 0, 0]
    assert cube[4, 1, 1].tolist() == [0, 0, 127]


@pytest.mark.parametrize("size", [0, -3, 1.5, "8", True, cubemap.MAX_FACE_SIZE + 1])
def test_bad_sizes_are_refused(size):
    with pytest.raises(UsageError):
        cubemap.normalization_cubemap(size, backend="numpy")


def test_bad_options_are_refused():
    with pytest.raises(UsageError, match="storage"):
        cubemap.normalization_cubemap(4, storage="rgb10", backend="numpy")
    cube = reference.normalization_cubemap(4)
    with pytest.raises(UsageError, match="filter"):
        cubemap.cubemap_lookup(cube, AXES, filter="trilinear", backend="numpy")
    with pytest.raises(InvalidDataError):
        cubemap.cubemap_lookup(cube[:5], AXES, backend="numpy")
    with pytest.raises(InvalidDataError):
        cubemap.cubemap_lookup(cube, AXES[:, :2], backend="numpy")
    nan_cube = reference.normalization_cubemap(4, "float")
    nan_cube[2, 1, 1, 0] = np.nan
    with pytest.raises(InvalidDataError, match="non-finite"):
        cubemap.cubemap_lookup(nan_cube, AXES, backend="numpy")


# --- lookups ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("size", [1, 8, 9])
@pytest.mark.parametrize("storage", STORAGES)
@pytest.mark.parametrize(("filter", "seamless"), LOOKUP_MODES, ids=LOOKUP_IDS)
def test_lookup_kernel_matches_reference(queue, rng, size, storage, filter, seamless):
    # Bit for bit, as docs/cubemap.md claims: the same float32 operations in the same order.
    cube = reference.normalization_cubemap(size, storage)
    directions = np.concatenate([structured_directions(), random_directions(rng, 3000)])
    before = directions.copy()
    actual = cubemap.cubemap_lookup(cube, directions, filter=filter, seamless=seamless, queue=queue)
    expected = reference.cubemap_lookup(cube, directions, filter, seamless)
    assert actual.dtype == np.float32
    assert_equal(actual, expected)
    assert np.isfinite(actual).all()
    assert np.array_equal(directions, before, equal_nan=True)  # the input is not touched


@pytest.mark.parametrize(("filter", "seamless"), LOOKUP_MODES, ids=LOOKUP_IDS)
def test_lookup_reads_four_channel_cubes_and_any_shape(queue, rng, filter, seamless):
    cube = reference.normalization_cubemap(6, "unorm16")
    rgba = np.concatenate([cube, np.full(cube.shape[:3] + (1,), 7, np.uint16)], axis=3)
    directions = random_directions(rng, 60).reshape(3, 4, 5, 3)
    actual = cubemap.cubemap_lookup(rgba, directions, filter=filter, seamless=seamless, queue=queue)
    assert actual.shape == (3, 4, 5, 3) and actual.dtype == np.float32
    expected = reference.cubemap_lookup(cube, directions.reshape(-1, 3), filter, seamless)
    assert_close(actual.reshape(-1, 3), expected, atol=1e-6)


@pytest.mark.stability
def test_ties_follow_the_rule_x_then_y_then_z(backend):
    ties = np.concatenate([sign_combinations([1, 1, 0]), sign_combinations([0, 1, 1]), sign_combinations([1, 1, 1])])
    face, _, _, _ = reference.select_face(ties)
    x_before_y = np.where(ties[:, 0] > 0, 0, 1)
    y_before_z = np.where(ties[:, 1] > 0, 2, 3)
    expected = np.where(ties[:, 0] != 0, x_before_y, y_before_z)
    assert_equal(face, expected.astype(face.dtype))
    # nearest lookups on a cube whose faces are told apart by their texels: the kernel picks
    # the same face as the rule (each face is filled with its own index)
    labelled = np.broadcast_to(np.arange(6, dtype=np.float32)[:, None, None, None] / 8, (6, 4, 4, 3)).copy()
    looked_up = cubemap.cubemap_lookup(labelled, ties, filter="nearest", **backend.options)
    assert_close((looked_up[:, 0] + 1) / 2 * 8, expected.astype(np.float32), atol=1e-5)


def test_face_selection_follows_the_design_lookup_table(rng):
    directions = np.concatenate([random_directions(rng, 20000), structured_directions()[:-9]])
    face, sc, tc, valid = reference.select_face(directions)
    expected_face, s, t = design_lookup(directions)
    assert valid.all()
    assert_equal(face, expected_face.astype(face.dtype))
    assert_close((sc + 1) / 2, s, atol=1e-7)
    assert_close((tc + 1) / 2, t, atol=1e-7)


def labelled_cube(size):
    """A float32 cube whose texel (face f, row j, column i) decodes to (f, i, j) / 8."""
    face, row, column = np.meshgrid(np.arange(6), np.arange(size), np.arange(size), indexing="ij")
    decoded = np.stack([face, column, row], axis=-1).astype(np.float32) / 8
    return decoded / 2 + np.float32(0.5)


def test_nearest_takes_texel_floor_s_n(backend, rng):
    size = 8
    directions = random_directions(rng, 5000)
    face, s, t = design_lookup(directions)
    away = (np.abs(s * size - np.round(s * size)) > 1e-4) & (np.abs(t * size - np.round(t * size)) > 1e-4)
    result = cubemap.cubemap_lookup(labelled_cube(size), directions[away], filter="nearest", **backend.options) * 8
    expected = np.stack([face, np.floor(s * size), np.floor(t * size)], axis=-1)[away]
    assert_close(result, expected, atol=1e-5)


@pytest.mark.parametrize("seamless", [False, True])
def test_bilinear_interpolates_between_texel_centres(backend, seamless, rng):
    # The labels are linear in (column, row), so inside a face bilinear filtering returns them
    # at texel coordinates (s N - 1/2, t N - 1/2) exactly: texel centres sit at s = (i + 1/2)/N.
    size = 8
    directions = random_directions(rng, 5000)
    face, s, t = design_lookup(directions)
    inner = (np.minimum(s, t) > 0.5 / size) & (np.maximum(s, t) < 1 - 0.5 / size)
    result = cubemap.cubemap_lookup(labelled_cube(size), directions[inner], seamless=seamless, **backend.options) * 8
    expected = np.stack([face, s * size - 0.5, t * size - 0.5], axis=-1)[inner]
    assert_close(result, expected, atol=1e-4)


@pytest.mark.stability
@pytest.mark.parametrize("size", [1, 2, 7, 8192])
def test_seamless_neighbours_are_the_adjacent_texels(size):
    # Truth: the point where the face edge crosses the border texel's row or column lies on
    # both faces; the neighbour is the texel of the other face containing it (docs/conventions.md's
    # lookup table, float64). Above N ~ 4096 projecting the border texel's centre instead
    # picks the wrong texel near the corners.
    index = np.arange(size)
    for face in range(6):
        for column, row in [
            (np.full(size, -1), index),
            (np.full(size, size), index),
            (index, np.full(size, -1)),
            (index, np.full(size, size)),
        ]:
            other, other_column, other_row = reference.neighbour_texel(np.full(size, face), column, row, size)
            sc = np.clip(2 * (column + 0.5) / size - 1, -1, 1)
            tc = np.clip(2 * (row + 0.5) / size - 1, -1, 1)
            edge_point = np.stack(CONVENTION_FACES[face](sc, tc), axis=-1)
            for f in range(6):
                mask = other == f
                osc, otc, ma = CONVENTION_LOOKUP[f](*edge_point[mask].T)
                assert_close(np.abs(ma), np.ones_like(ma))  # the point is on face f's plane
                assert_equal(other_column[mask], np.clip(np.floor((osc + 1) / 2 * size), 0, size - 1).astype(np.int64))
                assert_equal(other_row[mask], np.clip(np.floor((otc + 1) / 2 * size), 0, size - 1).astype(np.int64))
            assert (other != face).all() and (other // 2 != face // 2).all()  # an adjacent face


@pytest.mark.stability
def test_float64_directions_of_any_magnitude(backend):
    cube = reference.normalization_cubemap(5, "float")
    huge = np.array([[1e300, 0, 0], [0, -1e-300, 0], [3e38, 3e38, 1e30], [0, 0, 0], [np.nan, 1, 1]])
    with np.errstate(all="raise"):
        result = cubemap.cubemap_lookup(cube, huge, filter="nearest", **backend.options)
    assert_close(result[:2], AXES[[0, 3]], atol=1e-6)  # not overflowed to inf, not flushed to 0
    assert_equal(
        result[2], cubemap.cubemap_lookup(cube, np.float32([[1, 1, 1e-8]]), filter="nearest", **backend.options)[0]
    )
    assert_equal(result[3:], np.zeros((2, 3), np.float32))


@pytest.mark.stability
@pytest.mark.parametrize(("filter", "seamless"), LOOKUP_MODES, ids=LOOKUP_IDS)
def test_directions_without_direction_give_zero(backend, filter, seamless):
    cube = reference.normalization_cubemap(5)
    nothing = np.array(
        [[0, 0, 0], [-0.0, -0.0, 0], [1e-40, -1e-39, 0], [np.nan, 1, 1], [1, np.inf, 0], [-np.inf, -np.inf, -np.inf]],
        np.float32,
    )
    result = cubemap.cubemap_lookup(cube, nothing, filter=filter, seamless=seamless, **backend.options)
    assert result.dtype == np.float32
    assert_equal(result, np.zeros_like(nothing))


@pytest.mark.parametrize("filter", ["nearest", "bilinear"])
def test_axes_land_on_face_centres(backend, filter):
    # Odd N: the axis goes through the centre texel, which stores the axis exactly.
    cube = reference.normalization_cubemap(5, "float")
    assert_close(cubemap.cubemap_lookup(cube, AXES * 3, filter=filter, **backend.options), AXES, atol=1e-7)
    _, sc, tc, _ = reference.select_face(AXES)
    assert_equal(sc, np.zeros(6, np.float32))
    assert_equal(tc, np.zeros(6, np.float32))


@pytest.mark.parametrize("size", [32, 64, 256])
def test_the_notes_example(backend, size):
    # (3, 1.5, 0.9) -> rgb (0.93, 0.72, 0.63) -> bias -0.5, scale 2 -> (0.86, 0.43, 0.26)
    cube = cubemap.normalization_cubemap(size, **backend.options)
    vector = cubemap.cubemap_lookup(cube, [3, 1.5, 0.9], **backend.options)
    assert vector.shape == (3,) and vector.dtype == np.float32
    rgb = (vector.astype(np.float64) + 1) / 2
    assert np.round(rgb, 2).tolist() == [0.93, 0.72, 0.63]
    assert np.round((rgb - 0.5) * 2, 2).tolist() == [0.86, 0.43, 0.26]


@pytest.mark.stability
def test_seamless_bilinear_is_continuous_across_every_edge_and_corner(backend, rng):
    size, step = 8, np.float32(1e-4)
    cube = reference.normalization_cubemap(size, "float")
    along = rng.uniform(-1, 1, 50).astype(np.float32)
    jumps = {True: [], False: []}
    for face in range(6):
        for edge in range(4):  # sc = +1, sc = -1, tc = +1, tc = -1
            edge_value = np.float32(1 if edge % 2 == 0 else -1)
            inside, outside = edge_value * (1 - step), edge_value * (1 + step)
            if edge < 2:
                a = reference.face_direction(np.full(50, face), np.full(50, inside), along)
                b = reference.face_direction(np.full(50, face), np.full(50, outside), along)
            else:
                a = reference.face_direction(np.full(50, face), along, np.full(50, inside))
                b = reference.face_direction(np.full(50, face), along, np.full(50, outside))
            assert (reference.select_face(b)[0] != face).all()  # b is on the neighbouring face
            for seamless in (True, False):
                va = cubemap.cubemap_lookup(cube, a, seamless=seamless, **backend.options)
                vb = cubemap.cubemap_lookup(cube, b, seamless=seamless, **backend.options)
                jumps[seamless].append(np.abs(va - vb).max())
    assert max(jumps[True]) < 1e-3  # moving 2e-4 of a face changes the result by about that
    assert max(jumps[False]) > 2e-2  # clamped filtering jumps at the edges (the test can tell)
    # every cube corner, approached inside each of its three faces
    for corner in sign_combinations([1, 1, 1]):
        near = np.repeat(corner[None], 3, axis=0) * np.float32(1 - step)
        near[np.arange(3), np.arange(3)] = corner  # the major axis of face k is axis k
        values = cubemap.cubemap_lookup(cube, near, seamless=True, **backend.options)
        assert np.abs(values - values[0]).max() < 1e-3


# --- error against closed forms ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_float_errors(session_queue):
    """Errors at N = 16 with float storage through the OpenCL path (NumPy cross-checked below)."""
    size = 16
    cube = reference.normalization_cubemap(size, "float")
    return size, {
        mode: cubemap.cubemap_error(cube, filter=mode[0], seamless=mode[1], samples=100_000, queue=session_queue)
        for mode in LOOKUP_MODES
    }


def test_nearest_error_is_half_a_texel_diagonal_at_the_face_centre(small_float_errors):
    size, errors = small_float_errors
    # The texel corner at the face centre is sqrt(2)/N (in the face plane) from the texel centre.
    closed_form = math.degrees(math.atan(math.sqrt(2) / size))  # ~ 81.03 / N
    assert errors[("nearest", True)].max == pytest.approx(closed_form, rel=0.01)
    assert closed_form * size == pytest.approx(81.03, rel=0.005)


def test_clamped_bilinear_error_is_half_a_texel_at_the_edge(small_float_errors):
    size, errors = small_float_errors
    # At an edge midpoint the clamped result is the edge texel, half a texel in: (1 - 1/N, 0, 1).
    closed_form = 45 - math.degrees(math.atan(1 - 1 / size))  # ~ 28.65 / N
    assert errors[("bilinear", False)].max == pytest.approx(closed_form, rel=0.02)


def test_seamless_bilinear_error_inside_a_face_and_at_the_corners(small_float_errors, queue, rng):
    size, errors = small_float_errors
    # Inside a face (away from the edge band) bilinear interpolation is second order: ~ 19°/N^2.
    cube = reference.normalization_cubemap(size, "float")
    directions = random_directions(rng, 200_000)
    _, sc, tc, _ = reference.select_face(directions)
    interior = (np.abs(sc) < 1 - 2 / size) & (np.abs(tc) < 1 - 2 / size)
    angles = angle_degrees(cubemap.cubemap_lookup(cube, directions[interior], queue=queue), directions[interior])
    assert angles.max() * size**2 == pytest.approx(19, rel=0.1)
    # Near a cube corner the neighbour's texel is not where the extrapolated grid puts it; at
    # the edge it has half the weight, so the error there is half that displacement (first order).
    h = 1 / size
    displacement = angle_degrees(np.array([-1 + h, -1, 1 - h]), np.array([-1 + h, -1 - h, 1]))
    assert errors[("bilinear", True)].max == pytest.approx(displacement / 2, rel=0.05)
    # and seamless still beats clamping, which beats nearest
    assert errors[("bilinear", True)].max < errors[("bilinear", False)].max < errors[("nearest", True)].max


def test_error_measurement_agrees_between_backends(queue):
    cube = reference.normalization_cubemap(8, "unorm8")
    a = cubemap.cubemap_error(cube, filter="nearest", samples=20_000, backend="numpy")
    b = cubemap.cubemap_error(cube, filter="nearest", samples=20_000, queue=queue)
    assert a == pytest.approx(b, rel=1e-6)
    assert a.lattice_points == 6 * 17**2


def test_8bit_storage_floor(backend):
    # Per component the rounding error is uniform in +-1/255; the angle sees the two components
    # perpendicular to the vector: RMS sqrt(2) * (2/255)/sqrt(12) rad, max below sqrt(3)/255 rad.
    cube = cubemap.normalization_cubemap(64, **backend.options)
    angles = angle_degrees(reference.decode_texels(cube), reference.texel_directions(64))
    assert np.sqrt(np.mean(angles**2)) == pytest.approx(
        math.degrees(math.sqrt(2) * (2 / 255) / math.sqrt(12)), rel=0.05
    )
    bound = math.degrees(math.sqrt(3) / 255)
    assert 0.8 * bound < cubemap.storage_floor("unorm8", **backend.options) <= bound


# --- choosing a size -------------------------------------------------------------------------------------


def test_choose_finds_the_smallest_size_that_meets_the_target(backend):
    choice = cubemap.choose_cubemap(2.0, filter="nearest", storages=["float"], samples=20_000, **backend.options)
    assert choice.storage == "float" and choice.error.max <= 2.0
    assert choice.nbytes == 6 * choice.size**2 * 12
    # nearest: max ~ atan(sqrt(2)/N), so the answer is about 41 (not necessarily exactly: measured)
    assert abs(choice.size - 81.03 / 2.0) <= 2
    smaller = cubemap.normalization_cubemap(choice.size - 1, storage="float", **backend.options)
    assert cubemap.cubemap_error(smaller, filter="nearest", samples=20_000, **backend.options).max > 2.0


def test_choose_prefers_fewer_bytes(backend):
    choice = cubemap.choose_cubemap(1.0, filter="bilinear", seamless=True, samples=20_000, **backend.options)
    assert choice.storage == "unorm8"  # the 8-bit floor (0.39°) leaves room: 3 bytes a texel win
    assert choice.error.max <= 1.0


@pytest.mark.stability
def test_choose_refuses_a_target_below_the_storage_floor(backend):
    floor = cubemap.storage_floor("unorm8", **backend.options)
    with pytest.raises(UsageError, match=f"storage floor of unorm8 \\({floor:.3g}°"):
        cubemap.choose_cubemap(0.2, storages=["unorm8"], **backend.options)
    with pytest.raises(UsageError, match="positive"):
        cubemap.choose_cubemap(0, **backend.options)
    with pytest.raises(UsageError, match="no face size up to 64"):
        cubemap.choose_cubemap(0.5, filter="nearest", storages=["float"], max_size=64, **backend.options)


# --- inputs where a cube map method used to break ----------------------------------------------------


@pytest.mark.stability
@pytest.mark.parametrize("value", [1e38, 3.4e38, -1e38, 2.5, -1.5], ids=["1e38", "3.4e38", "-1e38", "2.5", "-1.5"])
def test_lookups_refuse_float_texels_that_are_no_compressed_vectors(backend, value):
    """A cube of 1e38 texels looked up to inf (2c − 1 and the bilinear sums overflow) or NaN."""
    cube = np.full((6, 4, 4, 3), value, np.float32)
    with pytest.raises(InvalidDataError, match="range-compressed vectors lie in"):
        cubemap.cubemap_lookup(cube, np.float32([[1, 0.2, 0.1]]), **backend.options)
    with pytest.raises(InvalidDataError, match="range-compressed vectors lie in"):
        cubemap.cubemap_error(cube, samples=10, lattice=False, **backend.options)


@pytest.mark.stability
@pytest.mark.parametrize("seed", [-1, 1.5, "0", True], ids=["-1", "1.5", "str", "bool"])
def test_error_measurement_refuses_a_bad_seed(seed):
    cube = reference.normalization_cubemap(4, "unorm8")
    with pytest.raises(UsageError, match="seed must be a whole number"):
        cubemap.cubemap_error(cube, samples=10, seed=seed, backend="numpy")
