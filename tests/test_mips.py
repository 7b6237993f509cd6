"""Mip chains of normal maps and of scalar and C-channel fields: exact footprint averages,
constants, seamless tiling, kernel vs reference."""

from __future__ import annotations

import numpy as np
import pytest
from comparison import assert_close

from normaltools import normal_mip_chain
from normaltools.errors import InvalidDataError, UsageError
from normaltools.mips import BORDERS, MIP_FILTERS, downsample_taps, mip_chain, mip_sizes, spread_lengths
from normaltools.reference import mips as reference

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)

SHAPES = [(16, 16), (64, 32), (7, 5), (13, 22), (1, 9), (9, 1), (3, 3), (1, 1)]


def _unit_field(rng, shape):
    v = rng.normal(size=shape + (3,))
    v[..., 2] = np.abs(v[..., 2]) + 0.3
    return (v / np.linalg.norm(v, axis=-1, keepdims=True)).astype(np.float32)


def _overlap_matrix(n0, n):
    """Area of texel j (of n0) inside texel i (of n, footprint [i·n0/n, (i+1)·n0/n)), rows normalized.

    Built from interval overlaps, independently of either implementation's taps.
    """
    edges = np.arange(n + 1) * (n0 / n)
    left = np.maximum(edges[:-1, None], np.arange(n0)[None, :])
    right = np.minimum(edges[1:, None], np.arange(n0)[None, :] + 1)
    area = np.clip(right - left, 0, None)
    return area / area.sum(axis=1, keepdims=True)


def _footprint_weights(sizes):
    """Level-0 weights of each texel of each level: the product of the per-level area matrices.

    For power-of-two sizes this is the plain mean over each 2^k block (checked below).
    """
    weights = [np.eye(sizes[0])]
    for above, size in zip(sizes, sizes[1:]):
        weights.append(_overlap_matrix(above, size) @ weights[-1])
    return weights


@pytest.mark.stability
@pytest.mark.parametrize("shape", [(32, 32), (64, 16), (7, 5), (13, 22), (25, 9), (1, 11)], ids=str)
def test_box_levels_are_exact_footprint_means(rng, backend, shape):
    normals = _unit_field(rng, shape)
    chain = normal_mip_chain(normals, **backend.options)
    assert [level.shape[:2] for level in chain] == mip_sizes(*shape)
    assert chain[-1].shape == (1, 1, 3)
    rows = _footprint_weights([size[0] for size in mip_sizes(*shape)])
    cols = _footprint_weights([size[1] for size in mip_sizes(*shape)])
    for k, level in enumerate(chain):
        assert level.dtype == np.float32
        expected = np.einsum("ij,jkc,lk->ilc", rows[k], normals.astype(np.float64), cols[k])
        assert_close(level, expected, atol=2e-6, what=f"level {k} texels")
    if shape == (32, 32):  # power of two: level k is the plain mean of each 2^k × 2^k block
        for k, level in enumerate(chain):
            block = normals.reshape(32 >> k, 1 << k, 32 >> k, 1 << k, 3).astype(np.float64).mean(axis=(1, 3))
            assert_close(level, block, atol=2e-6, what=f"level {k} texels")


@pytest.mark.parametrize("filter", list(MIP_FILTERS))
@pytest.mark.parametrize("border", list(BORDERS))
@pytest.mark.parametrize("shape", [(16, 16), (7, 5), (1, 6), (2, 3)], ids=str)
def test_constant_map_stays_constant(backend, filter, border, shape):
    n = np.array([0.36, -0.48, 0.8], np.float32)
    chain = normal_mip_chain(np.broadcast_to(n, shape + (3,)), filter=filter, border=border, **backend.options)
    for level in chain:
        assert_close(level, np.broadcast_to(n, level.shape), atol=1e-6, what="texels")


def _tiling_field(shape):
    rows, cols = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    h, w = shape
    v = np.stack(
        [0.6 * np.sin(2 * np.pi * (cols / w + rows / h)), 0.5 * np.cos(2 * np.pi * rows / h), np.ones(shape)], axis=-1
    )
    return (v / np.linalg.norm(v, axis=-1, keepdims=True)).astype(np.float32)


@pytest.mark.parametrize("filter", list(MIP_FILTERS))
def test_wrap_chain_of_a_shifted_tile_is_the_shifted_chain(backend, filter):
    # With wrap, the seam is an ordinary place: shifting the tile by 8 texels shifts level k by
    # 8 / 2^k texels exactly, so no level can treat the edges differently from the interior.
    normals = _tiling_field((64, 32))
    shifted = np.roll(normals, (8, -8), axis=(0, 1))
    chain = normal_mip_chain(normals, filter=filter, border="wrap", levels=4, **backend.options)
    moved = normal_mip_chain(shifted, filter=filter, border="wrap", levels=4, **backend.options)
    for k, (level, other) in enumerate(zip(chain, moved)):
        s = 8 >> k
        assert_close(other, np.roll(level, (s, -s), axis=(0, 1)), atol=2e-6, what=f"level {k} texels")


@pytest.mark.parametrize("filter", list(MIP_FILTERS))
@pytest.mark.parametrize("shape", [(64, 32), (48, 40), (27, 35)], ids=str)
def test_wrap_keeps_a_tiling_map_seamless_at_every_level(backend, filter, shape):
    # The step across the wrap seam is no larger than the largest step inside the level.
    chain = normal_mip_chain(_tiling_field(shape), filter=filter, border="wrap", **backend.options)
    for k, level in enumerate(chain):
        for axis in (0, 1):
            if level.shape[axis] < 4:
                continue
            inside = np.abs(np.diff(level, axis=axis)).max()
            seam = np.abs(np.take(level, 0, axis=axis) - np.take(level, -1, axis=axis)).max()
            assert seam <= inside * 1.05 + 1e-6, f"level {k} axis {axis}: seam step {seam} > {inside}"


@pytest.mark.parametrize("shape", [(32, 32), (7, 5), (13, 22)], ids=str)
def test_box_lengths_are_at_most_one_and_measure_the_spread(queue, rng, shape):
    normals = _unit_field(rng, shape)
    for level in normal_mip_chain(normals, queue=queue)[1:]:
        length = np.linalg.norm(level, axis=-1)
        assert length.max() <= 1 + 1e-6
        assert length.min() < 0.999  # random normals spread: the averages are short
    # Two opposite normals side by side average to nothing: a zero vector, finite, no NaN.
    pair = np.zeros((2, 2, 3), np.float32)
    pair[:, 0] = (1, 0, 0)
    pair[:, 1] = (-1, 0, 0)
    top = normal_mip_chain(pair, queue=queue)[1]
    assert np.all(np.isfinite(top)) and np.abs(top).max() == 0
    assert spread_lengths(top)[0, 0] == 0


@pytest.mark.parametrize("filter", list(MIP_FILTERS))
@pytest.mark.parametrize("border", list(BORDERS))
@pytest.mark.parametrize("shape", SHAPES, ids=str)
def test_kernel_matches_reference(queue, rng, filter, border, shape):
    normals = _unit_field(rng, shape)
    expected = reference.normal_mip_chain(normals, border=border, filter=filter)
    actual = normal_mip_chain(normals, border=border, filter=filter, queue=queue)
    assert len(actual) == len(expected)
    for level, truth in zip(actual, expected):
        assert level.dtype == np.float32
        assert_close(level, truth, atol=3e-6, what="texels")


@pytest.mark.parametrize("border", list(BORDERS))
@pytest.mark.parametrize("n", [2, 3, 5, 8, 13])
def test_taps_sum_to_one_and_stay_inside(border, n):
    for filter in MIP_FILTERS:
        index, weight = downsample_taps(n, filter=filter, border=border)
        assert index.shape[0] == max(1, n // 2)
        assert index.min() >= 0 and index.max() < n
        assert_close(weight.sum(axis=1), np.ones(index.shape[0]), atol=1e-12)


def test_box_ignores_the_border_and_kaiser_does_not(rng):
    normals = _unit_field(rng, (12, 10))
    boxes = [normal_mip_chain(normals, border=b, backend="numpy") for b in BORDERS]
    kaisers = [normal_mip_chain(normals, border=b, filter="kaiser", backend="numpy") for b in BORDERS]
    for chain in boxes[1:]:
        for level, first in zip(chain, boxes[0]):
            assert np.array_equal(level, first)
    assert not np.allclose(kaisers[0][1], kaisers[1][1])


def test_levels_limit_and_level_zero_is_the_input(rng):
    normals = _unit_field(rng, (20, 12)).astype(np.float64)
    chain = normal_mip_chain(normals, levels=2, backend="numpy")
    assert len(chain) == 2 and chain[1].shape == (10, 6, 3)
    assert chain[0].dtype == np.float32 and np.array_equal(chain[0], normals.astype(np.float32))
    assert len(normal_mip_chain(normals, levels=99, backend="numpy")) == 5  # 20 → 10 → 5 → 2 → 1


@pytest.mark.parametrize(
    "bad,error",
    [
        (dict(normals=np.zeros((4, 4))), InvalidDataError),
        (dict(normals=np.zeros((0, 4, 3))), InvalidDataError),
        (dict(normals=np.full((4, 4, 3), np.nan)), InvalidDataError),
        (dict(levels=0), UsageError),
        (dict(levels=True), UsageError),
        (dict(filter="lanczos"), UsageError),
        (dict(border="repeat"), UsageError),
    ],
    ids=["2d", "empty", "nan", "levels0", "levelsbool", "filter", "border"],
)
def test_bad_input_is_refused(bad, error):
    arguments = dict(normals=np.zeros((4, 4, 3), np.float32))
    arguments.update(bad)
    with pytest.raises(error):
        normal_mip_chain(arguments.pop("normals"), backend="numpy", **arguments)


def _kaiser_matrix(n):
    """The Kaiser-windowed sinc of the docs, written out here: output texel i of m = n // 2 takes
    source texel p (wrapped) with weight sinc(d)·I0(4·√(1 − (d/3)²)), d = (p + ½ − (i + ½)·n/m)/(n/m)
    in output texels, |d| < 3 (radius 3, β = 4), each row normalized to unit sum."""
    from scipy.special import i0

    m = n // 2
    scale = n / m
    matrix = np.zeros((m, n))
    for i in range(m):
        centre = (i + 0.5) * scale
        for p in range(int(np.floor(centre - 3 * scale)) - 1, int(np.ceil(centre + 3 * scale)) + 2):
            d = (p + 0.5 - centre) / scale
            if abs(d) < 3:
                matrix[i, p % n] += np.sinc(d) * i0(4.0 * np.sqrt(1 - (d / 3) ** 2))
    return matrix / matrix.sum(axis=1, keepdims=True)


@pytest.mark.parametrize("shape", [(24, 24), (23, 26)], ids=str)
def test_kaiser_level_is_the_filter_in_closed_form(rng, backend, shape):
    """Level 1 of the Kaiser chain is the separable closed-form filter applied to level 0 (wrap):
    a changed window shape (β), radius or normalization moves every texel."""
    normals = _unit_field(rng, shape)
    chain = normal_mip_chain(normals, filter="kaiser", border="wrap", levels=2, **backend.options)
    rows, cols = _kaiser_matrix(shape[0]), _kaiser_matrix(shape[1])
    expected = np.einsum("ij,jkc,lk->ilc", rows, normals.astype(np.float64), cols)
    assert chain[1].dtype == np.float32
    assert_close(chain[1], expected, atol=2e-6, what="level 1 texels")


# --- scalar and C-channel fields (heights, roughness, AO): mip_chain ----------------------------


@pytest.mark.parametrize("channels", [None, 1, 2, 4], ids=["scalar", "c1", "c2", "c4"])
@pytest.mark.parametrize("shape", [(32, 32), (13, 22), (1, 11), (7, 5)], ids=str)
def test_scalar_and_channel_box_levels_are_exact_footprint_means(rng, backend, channels, shape):
    # The same closed form as for normals: each channel is its own area average; nothing renormalized.
    values = rng.random(shape + (() if channels is None else (channels,))).astype(np.float32)
    chain = mip_chain(values, **backend.options)
    rows = _footprint_weights([size[0] for size in mip_sizes(*shape)])
    cols = _footprint_weights([size[1] for size in mip_sizes(*shape)])
    field = values.reshape(shape + (-1,)).astype(np.float64)
    for k, level in enumerate(chain):
        assert level.dtype == np.float32 and level.shape == mip_sizes(*shape)[k] + values.shape[2:]
        expected = np.einsum("ij,jkc,lk->ilc", rows[k], field, cols[k]).reshape(level.shape)
        assert_close(level, expected, atol=2e-6, what=f"level {k} values")


@pytest.mark.parametrize("filter", list(MIP_FILTERS))
@pytest.mark.parametrize("border", list(BORDERS))
@pytest.mark.parametrize("channels", [None, 2], ids=["scalar", "c2"])
@pytest.mark.parametrize("shape", [(16, 16), (13, 22), (1, 9), (3, 3)], ids=str)
def test_scalar_kernel_matches_reference(queue, rng, filter, border, channels, shape):
    values = rng.random(shape + (() if channels is None else (channels,))).astype(np.float32)
    expected = reference.mip_chain(values, border=border, filter=filter)
    actual = mip_chain(values, border=border, filter=filter, queue=queue)
    assert len(actual) == len(expected)
    for level, truth in zip(actual, expected):
        assert level.dtype == np.float32 and level.shape == truth.shape
        assert_close(level, truth, atol=3e-6, what="values")


def test_a_channel_filters_alone(rng, backend):
    # Each channel's levels do not depend on the other channels: the scalar chain of a normal
    # map's x is the x of its vector chain, bit for bit (roughness was packed as (α², 0, 0) before).
    normals = _unit_field(rng, (24, 20))
    for filter in MIP_FILTERS:
        vectors = normal_mip_chain(normals, filter=filter, border="clamp", **backend.options)
        scalars = mip_chain(np.ascontiguousarray(normals[:, :, 0]), filter=filter, border="clamp", **backend.options)
        packed = mip_chain(
            np.stack([normals[:, :, 0], 0 * normals[:, :, 0], 0 * normals[:, :, 0]], axis=-1),
            filter=filter,
            border="clamp",
            **backend.options,
        )
        for vector, scalar, pack in zip(vectors, scalars, packed):
            assert np.array_equal(pack[:, :, 0], scalar)
            assert_close(vector[:, :, 0], scalar, atol=1e-6, what="x")


@pytest.mark.parametrize(
    "bad,error",
    [
        (np.zeros(4), InvalidDataError),
        (np.zeros((4, 4, 0)), InvalidDataError),
        (np.zeros((4, 4, 2, 2)), InvalidDataError),
        (np.full((4, 4), np.inf), InvalidDataError),
        (np.zeros((4, 4), bool), InvalidDataError),
    ],
    ids=["1d", "no-channels", "4d", "inf", "bool"],
)
def test_bad_fields_are_refused(bad, error):
    with pytest.raises(error):
        mip_chain(bad, backend="numpy")


def test_a_stored_level_is_the_direction_of_the_average_however_spread():
    """Each stored level is renormalized from the unnormalized average whatever its length: two
    normals 152° apart, (±0.97, 0.2, 0.1) normalized, in a checkerboard average to length 0.22
    and are stored as (0, 2, 1)/√5; only an average of (near) zero length, with no direction, is
    stored flat."""
    from normaltools.blocks import encode_mip_chain

    spread = np.array([[0.97, 0.2, 0.1], [-0.97, 0.2, 0.1]])
    spread /= np.linalg.norm(spread, axis=1, keepdims=True)
    checker = (np.add.outer(np.arange(4), np.arange(4)) % 2).astype(int)
    opposite = np.where(checker[..., None] == 0, [0.6, 0.0, 0.8], [-0.6, 0.0, -0.8])
    for normals, expected in ((spread[checker], [0.0, 2 / 5**0.5, 1 / 5**0.5]), (opposite, [0.0, 0.0, 1.0])):
        levels, _ = encode_mip_chain(normals.astype(np.float32), format="rgba16f", backend="numpy")
        decoded = levels[1][..., :3].astype(np.float64) * 2 - 1
        np.testing.assert_allclose(decoded, np.broadcast_to(expected, (2, 2, 3)), atol=2e-3)
