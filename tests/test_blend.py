"""Blending normal maps: kernel vs reference, and the closed forms of docs/conventions.md."""

from __future__ import annotations

import numpy as np
import pytest
from comparison import assert_angles_below, assert_close, assert_equal

import normaltools.blend as blend_module
from normaltools import BLEND_METHODS, blend_normals, height_to_normal
from normaltools.errors import InvalidDataError, UsageError
from normaltools.vectors import angle_degrees

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)


METHODS = tuple(BLEND_METHODS)
FLAT_DETAIL_KEEPS_BASE = ("rnm", "whiteout", "udn", "partial-derivative")
FLAT_BASE_GIVES_DETAIL = ("rnm", "whiteout", "partial-derivative")


def _unit(rng, shape, *, z_min=0.2):
    v = rng.normal(size=shape + (3,))
    v[..., 2] = np.abs(v[..., 2]) + z_min * np.linalg.norm(v[..., :2], axis=-1)
    return (v / np.linalg.norm(v, axis=-1, keepdims=True)).astype(np.float32)


def _flat(shape):
    n = np.zeros(shape + (3,), np.float32)
    n[..., 2] = 1
    return n


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(
    "shape,detail_shape,tile",
    [
        ((37, 53), (37, 53), (1, 1)),
        ((1, 1), (1, 1), (1, 1)),
        ((1, 9), (3, 2), (2, 1)),
        ((8, 1), (5, 5), (1, 3)),
        ((24, 40), (7, 11), (2.5, 1.5)),
        ((12, 20), (4, 5), (4, 3)),
    ],
    ids=["odd", "1x1", "1xN", "Nx1", "tiled-fractional", "tiled-aligned"],
)
def test_kernel_matches_reference(queue, rng, method, shape, detail_shape, tile):
    base = rng.normal(size=shape + (3,)).astype(np.float32)  # any vectors: z < 0, unnormalized
    detail = rng.normal(size=detail_shape + (3,)).astype(np.float32)
    mask = rng.random((5, 3)).astype(np.float32)
    for options in ({}, {"strength": 1.7, "mask": mask}, {"strength": 0.3, "detail_y": "directx"}):
        got = blend_normals(base, detail, method=method, tile=tile, queue=queue, **options)
        expected = blend_normals(base, detail, method=method, tile=tile, backend="numpy", **options)
        assert got.dtype == np.float32 and expected.dtype == np.float32
        assert np.isfinite(got).all()
        assert_angles_below(got, expected, 0.01)


@pytest.mark.parametrize("method", METHODS)
def test_copying_path_matches_the_reference(queue, rng, monkeypatch, method):
    """The GPU path (device buffers, one copy each way), forced on this CPU device, blends what the
    reference does and, bit for bit, what the in-place path does."""
    from normaltools.runtime import zero_copy_device

    base = rng.normal(size=(24, 40, 3)).astype(np.float32)
    detail = rng.normal(size=(7, 11, 3)).astype(np.float32)
    options = dict(method=method, tile=(2.5, 1.5), strength=1.7, mask=rng.random((5, 3)).astype(np.float32))
    in_place = blend_normals(base, detail, queue=queue, **options)
    if zero_copy_device(queue):
        assert in_place.ctypes.data % 4096 == 0  # the kernel writes a page-aligned output in place
    monkeypatch.setattr(blend_module, "zero_copy_device", lambda queue: False)
    copied = blend_normals(base, detail, queue=queue, **options)
    assert copied.dtype == np.float32
    assert_angles_below(copied, blend_normals(base, detail, backend="numpy", **options), 0.01)
    assert_equal(copied, in_place)


@pytest.mark.parametrize("method", FLAT_DETAIL_KEEPS_BASE)
def test_flat_detail_returns_base(rng, backend, method):
    base = _unit(rng, (17, 23))
    got = blend_normals(base, _flat((4, 4)), method=method, **backend.options)
    assert_close(got, base, atol=2e-7 if backend.name == "numpy" else 1e-6)


@pytest.mark.parametrize("method", FLAT_BASE_GIVES_DETAIL)
def test_flat_base_returns_detail(rng, backend, method):
    detail = _unit(rng, (17, 23))
    got = blend_normals(_flat((17, 23)), detail, method=method, **backend.options)
    assert_close(got, detail, atol=1e-6)


def test_udn_on_flat_base_keeps_base_z(rng, backend):
    """UDN keeps the base's z = 1: the result is normalize(n2.x, n2.y, 1), flatter than n2."""
    detail = _unit(rng, (9, 13))
    got = blend_normals(_flat((9, 13)), detail, method="udn", **backend.options)
    expected = np.concatenate([detail[..., :2], np.ones((9, 13, 1), np.float32)], axis=-1)
    expected /= np.linalg.norm(expected, axis=-1, keepdims=True)
    assert_close(got, expected, atol=1e-6)
    assert (angle_degrees(got, [0, 0, 1]) <= angle_degrees(detail, [0, 0, 1]) + 1e-4).all()


@pytest.mark.parametrize("filter", ["sobel3", "central", "spectral"])
def test_partial_derivative_equals_summed_heights(rng, backend, filter):
    rows, cols = np.mgrid[0:32, 0:48]
    h1 = np.sin(2 * np.pi * cols / 16) * np.cos(2 * np.pi * rows / 8)
    h2 = rng.random((32, 48))
    n1 = height_to_normal(h1, strength=3, filter=filter, backend="numpy")
    n2 = height_to_normal(h2, strength=3, filter=filter, backend="numpy")
    summed = height_to_normal(h1 + h2, strength=3, filter=filter, backend="numpy")
    got = blend_normals(n1, n2, method="partial-derivative", **backend.options)
    assert_angles_below(got, summed, 1e-4)


def test_rnm_rotates_the_detail_exactly(rng, backend):
    base = _unit(rng, (21, 19))
    detail = _unit(rng, (21, 19))
    got = blend_normals(base, detail, method="rnm", **backend.options)
    assert_close(angle_degrees(got, base), angle_degrees(detail, [0, 0, 1]), atol=2e-3)
    # and it is a rotation: the angle between two details is kept
    other = _unit(rng, (21, 19))
    got_other = blend_normals(base, other, method="rnm", **backend.options)
    assert_close(angle_degrees(got, got_other), angle_degrees(detail, other), atol=3e-3)


@pytest.mark.parametrize("method", FLAT_DETAIL_KEEPS_BASE)
def test_zero_strength_and_zero_mask_return_base(rng, backend, method):
    base = _unit(rng, (10, 14))
    detail = _unit(rng, (10, 14))
    assert_close(blend_normals(base, detail, method=method, strength=0, **backend.options), base, atol=1e-6)
    mask = np.zeros((3, 3), np.uint8)
    assert_close(blend_normals(base, detail, method=method, mask=mask, **backend.options), base, atol=1e-6)
    full = blend_normals(base, detail, method=method, **backend.options)
    ones = blend_normals(base, detail, method=method, mask=np.full((2, 5), 255, np.uint8), **backend.options)
    assert_close(ones, full, atol=1e-6)


def test_strength_scales_detail_slopes(rng, backend):
    detail = _unit(rng, (6, 7))
    got = blend_normals(_flat((6, 7)), detail, method="partial-derivative", strength=2.5, **backend.options)
    slopes = got[..., :2] / got[..., 2:]
    assert_close(slopes, 2.5 * detail[..., :2] / detail[..., 2:], rtol=1e-4, atol=1e-5)


def test_tile_repeats_the_detail(rng, backend):
    base = _unit(rng, (12, 20))
    detail = _unit(rng, (4, 5))
    got = blend_normals(base, detail, tile=(4, 3), **backend.options)
    expected = blend_normals(base, np.tile(detail, (3, 4, 1)), **backend.options)
    assert_close(got, expected, atol=1e-6)


def test_detail_y_flips_the_detail_green(rng, backend):
    base, detail = _unit(rng, (5, 6)), _unit(rng, (5, 6))
    flipped = detail * np.array([1, -1, 1], np.float32)
    got = blend_normals(base, flipped, detail_y="directx", **backend.options)
    assert_close(got, blend_normals(base, detail, **backend.options), atol=1e-6)
    # both in DirectX = the OpenGL blend, mirrored
    mirror = np.array([1, -1, 1], np.float32)
    dx = blend_normals(base * mirror, detail * mirror, y="directx", detail_y="directx", **backend.options)
    assert_close(dx * mirror, blend_normals(base, detail, **backend.options), atol=1e-6)


@pytest.mark.stability
@pytest.mark.parametrize("method", METHODS)
def test_degenerate_texels_give_documented_results(backend, method):
    """z < 0 counts as z = 0, zero length as flat; (0, 0, −1) has no upper direction: flat."""
    base = np.array([[[0, 0, -1], [0, 0, 0], [1, 0, -0.5], [0, 0, 1]]], np.float32)
    detail = np.array([[[0, 0, 0], [0, 0, -1], [0, 1, -1], [-1, 0, 0]]], np.float32)
    got = blend_normals(base, detail, method=method, **backend.options)
    assert np.isfinite(got).all()
    assert_close(np.linalg.norm(got, axis=-1), np.ones((1, 4)), atol=1e-6)
    expected = blend_normals(
        np.array([[[0, 0, 1], [0, 0, 1], [1, 0, 0], [0, 0, 1]]], np.float32),
        np.array([[[0, 0, 1], [0, 0, 1], [0, 1, 0], [-1, 0, 0]]], np.float32),
        method=method,
        backend="numpy",
    )
    assert_close(got, expected, atol=1e-6)


def test_bad_input_is_refused():
    flat = _flat((4, 4))
    with pytest.raises(UsageError):
        blend_normals(flat, flat, method="overlay")
    with pytest.raises(UsageError):
        blend_normals(flat, flat, tile=(0, 1))
    with pytest.raises(UsageError):
        blend_normals(flat, flat, strength=float("nan"))
    with pytest.raises(InvalidDataError):
        blend_normals(flat[..., :2], flat)
    with pytest.raises(InvalidDataError, match="decode"):
        blend_normals(np.full((4, 4, 3), 128, np.uint8), flat)  # stored codes, not vectors
    with pytest.raises(InvalidDataError):
        blend_normals(flat, np.full((2, 2, 3), np.nan, np.float32))
    with pytest.raises(InvalidDataError):
        blend_normals(flat, flat, mask=np.zeros((2, 2, 3)))
