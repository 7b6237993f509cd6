"""The cube-face table and texel storages (``normaltools.cube_texels``) against closed forms: the
table of docs/conventions.md ("Normalization cube map"), written out here again, and each
storage's decoding formula. The host code of both backends uses this module, so it is held
against the conventions rather than against the kernel or the reference."""

from __future__ import annotations

import numpy as np
import pytest
from comparison import assert_close, assert_equal

from normaltools import cube_texels

#: docs/conventions.md: texel (column i, row j) of face f points along this (sc, tc) function.
TABLE = {
    0: lambda sc, tc: (1.0, -tc, -sc),  # +X
    1: lambda sc, tc: (-1.0, -tc, sc),  # -X
    2: lambda sc, tc: (sc, 1.0, tc),  # +Y
    3: lambda sc, tc: (sc, -1.0, -tc),  # -Y
    4: lambda sc, tc: (sc, -tc, 1.0),  # +Z
    5: lambda sc, tc: (-sc, -tc, -1.0),  # -Z
}


@pytest.mark.parametrize("face", range(6), ids=["+X", "-X", "+Y", "-Y", "+Z", "-Z"])
def test_face_direction_is_the_conventions_table(face):
    sc, tc = np.meshgrid(np.float32([-1, -0.375, 0, 0.625, 1]), np.float32([-1, -0.5, 0.25, 1]))
    got = cube_texels.face_direction(np.full(sc.shape, face), sc, tc)
    expected = np.stack(np.broadcast_arrays(*TABLE[face](sc.astype(np.float64), tc.astype(np.float64))), axis=-1)
    assert got.dtype == np.float32
    assert_equal(got, expected.astype(np.float32))


@pytest.mark.parametrize("size", [1, 2, 5, 16])
def test_texel_directions_pass_through_the_texel_centres(size):
    directions = cube_texels.texel_directions(size)
    assert directions.shape == (6, size, size, 3) and directions.dtype == np.float32
    centre = 2 * (np.arange(size) + 0.5) / size - 1
    for face, direction in TABLE.items():
        for row in range(size):
            for column in range(size):
                expected = np.array(direction(centre[column], centre[row]), np.float64)
                assert_close(directions[face, row, column], expected, atol=2.0**-24)


def test_texel_coordinate_is_one_rounding_and_antisymmetric():
    for size in (1, 3, 48, 1000):
        centre = cube_texels.texel_coordinate(np.arange(size), size)
        assert_equal(centre[::-1], -centre)
        assert_close(centre, 2 * (np.arange(size) + 0.5) / size - 1, atol=2.0**-24)


#: Every storage's decoding, by its formula (docs/conventions.md "Encoding normals").
DECODINGS = {
    "unorm8": (np.arange(256, dtype=np.uint8), lambda q: 2 * q / 255 - 1),
    "snorm8": (np.arange(-128, 128).astype(np.int8), lambda q: np.maximum(q / 127, -1)),
    "unorm16": (np.arange(0, 65536, 257, dtype=np.uint16), lambda q: 2 * q / 65535 - 1),
    "half": (np.float16([0, 0.25, 0.5, 1]), lambda c: 2 * c - 1),
    "float": (np.float32([0, 0.125, 0.5, 1]), lambda c: 2 * c - 1),
}


@pytest.mark.parametrize("storage", DECODINGS)
def test_decode_texels_is_each_storages_formula(storage):
    codes, formula = DECODINGS[storage]
    assert np.dtype(cube_texels.STORAGE_DTYPES[storage]) == codes.dtype
    decoded = cube_texels.decode_texels(codes)
    assert decoded.dtype == np.float32
    assert_close(decoded, formula(codes.astype(np.float64)), atol=1e-7)


def test_the_cg_storage_is_stored_and_read_as_unorm8():
    assert cube_texels.STORAGE_DTYPES["cg"] == np.uint8
    assert_close(cube_texels.decode_texels(np.uint8([1, 128, 255])), np.array([-253, 1, 255]) / 255, atol=1e-7)
