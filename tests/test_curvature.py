"""Curvature from normal maps: kernel vs reference, sphere cap 1/R, sinusoid, the mask."""

from __future__ import annotations

import numpy as np
import pytest
from comparison import assert_close

from normaltools import curvature_mask, height_to_normal, normal_curvature
from normaltools.errors import InvalidDataError, UsageError

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)


@pytest.mark.parametrize(
    "shape", [(33, 45), (1, 1), (1, 9), (7, 1), (20, 64)], ids=["odd", "1x1", "1xN", "Nx1", "non-square"]
)
@pytest.mark.parametrize("scales", [(0,), (1,), (0.7, 2.5)], ids=["none", "one", "two"])
@pytest.mark.parametrize("border", ["wrap", "reflect"])
@pytest.mark.parametrize("y", ["opengl", "directx"])
def test_kernel_matches_reference(queue, rng, shape, scales, border, y):
    normals = rng.normal(size=shape + (3,)).astype(np.float32)
    normals[0, 0] = 0  # a zero-length texel counts as flat
    got = normal_curvature(normals, scales=scales, y=y, border=border, queue=queue)
    expected = normal_curvature(normals, scales=scales, y=y, border=border, backend="numpy")
    assert got.dtype == np.float32 and expected.dtype == np.float32 and got.shape == shape
    assert np.isfinite(got).all()
    assert_close(got, expected, atol=2e-6)


def _sphere_cap(radius, size=128, y="opengl"):
    rows, cols = np.mgrid[0:size, 0:size].astype(np.float64)
    x, v = cols - size / 2, -(rows - size / 2)
    inside = x * x + v * v < 0.8 * radius * radius
    z = np.sqrt(np.maximum(radius * radius - x * x - v * v, 0))
    n = np.where(inside[..., None], np.stack([x, v, z], axis=-1) / radius, [0.0, 0.0, 1.0])
    if y == "directx":
        n[..., 1] = -n[..., 1]
    return n, np.sqrt(x * x + v * v)


@pytest.mark.parametrize("y", ["opengl", "directx"])
@pytest.mark.parametrize("scales", [(0,), (2,), (1, 3)])
def test_sphere_cap_has_curvature_one_over_r(backend, y, scales):
    radius = 40.0
    normals, distance = _sphere_cap(radius, y=y)
    got = normal_curvature(normals, scales=scales, y=y, **backend.options)
    reach = int(4 * max(scales) + 0.5) + 1  # the Gaussian and the difference stay inside the cap
    interior = distance < np.sqrt(0.8) * radius - reach - 1
    assert_close(got[interior], np.full(int(interior.sum()), 1 / radius), atol=1e-6)
    assert got[distance > np.sqrt(0.8) * radius + reach + 1].max() < 1e-7  # flat outside: 0
    # a dish (concave) is negative
    dish = normals * np.array([-1, -1, 1])
    assert_close(
        normal_curvature(dish, scales=scales, y=y, **backend.options)[interior],
        np.full(int(interior.sum()), -1 / radius),
        atol=1e-6,
    )


@pytest.mark.parametrize("sigma", [0.0, 1.5])
def test_sinusoid_curvature_closed_form(backend, sigma):
    """h = A·sin(ωc) with a small slope: κ ≈ ½·s·A·ω²·sin(ωc) times the central difference's
    sin(ω)/ω and the Gaussian's exp(−σ²ω²/2)."""
    period, amplitude, strength = 32, 1e-3, 2.0
    cols = np.arange(96)
    omega = 2 * np.pi / period
    slope = strength * amplitude * omega * np.cos(omega * cols)
    n = np.stack([-slope, np.zeros_like(slope), np.ones_like(slope)], axis=-1)
    n = np.broadcast_to(n / np.linalg.norm(n, axis=-1, keepdims=True), (5, 96, 3))
    got = normal_curvature(n, scales=(sigma,), **backend.options)
    expected = (
        0.5
        * strength
        * amplitude
        * omega**2
        * np.sin(omega * cols)
        * np.sin(omega)
        / omega
        * np.exp(-0.5 * (sigma * omega) ** 2)
    )
    peak = 0.5 * strength * amplitude * omega**2
    assert_close(got, np.broadcast_to(expected, (5, 96)), atol=1e-4 * peak + 1e-9)


def test_bump_top_is_convex():
    rows, cols = np.mgrid[0:48, 0:48]
    h = np.exp(-((rows - 24) ** 2 + (cols - 24) ** 2) / 50.0)
    k = normal_curvature(height_to_normal(h, strength=4, backend="numpy"), backend="numpy")
    assert k[24, 24] > 0 and k[24, 24] == k.max()


def test_mask_maps_convex_light_concave_dark():
    k = np.array([[-10.0, -0.1, 0.0, 0.1, 10.0]], np.float32)
    assert_close(curvature_mask(k, gain=5), np.array([[0.0, 0.25, 0.5, 0.75, 1.0]]), atol=1e-7)
    assert curvature_mask(k).dtype == np.float32


@pytest.mark.stability
@pytest.mark.parametrize("shape", [(1, 1), (1, 5), (4, 1), (2, 2)], ids=["1x1", "1xN", "Nx1", "2x2"])
def test_tiny_maps_and_texels_without_direction_stay_finite(rng, backend, shape):
    """A 1×1 map has no neighbour (κ = 0); zero-length texels count as flat (0, 0, 1), exactly;
    grazing (z = 0) and z < 0 texels are normalized like any other: finite curvature."""
    normals = rng.normal(size=shape + (3,)).astype(np.float32)
    normals.reshape(-1, 3)[0] = 0  # one texel without direction
    flat_instead = normals.copy()
    flat_instead.reshape(-1, 3)[0] = (0, 0, 1)
    for border in ("wrap", "reflect"):
        got = normal_curvature(normals, scales=(0, 1), border=border, **backend.options)
        assert got.shape == shape and np.isfinite(got).all()
        assert_close(got, normal_curvature(flat_instead, scales=(0, 1), border=border, **backend.options), atol=1e-7)
        if shape == (1, 1):
            assert (got == 0).all()
    grazing = np.zeros((6, 7, 3), np.float32)
    grazing[..., 2] = 1
    grazing[1, 1] = (1, 0, 0)
    grazing[4, 4] = (1, 0, -1)
    assert np.isfinite(normal_curvature(grazing, **backend.options)).all()


def test_options_are_checked():
    flat = np.dstack([np.zeros((4, 4)), np.zeros((4, 4)), np.ones((4, 4))])
    for bad in ({"scales": ()}, {"scales": (-1,)}, {"border": "clamp"}, {"y": "up"}):
        with pytest.raises(UsageError):
            normal_curvature(flat, **bad)
    with pytest.raises(InvalidDataError):
        normal_curvature(flat[..., :2])


@pytest.mark.parametrize("sigma", [1.0, 2.0])
def test_impulse_response_is_the_truncated_gaussian_in_closed_form(backend, sigma):
    """One tilted texel (n.x = ε) in a flat map: the curvature is ½ of the central difference
    along the columns of ε·g(row)·g(col), g the Gaussian exp(−t²/2σ²) over |t| ≤ round(4σ)
    (scipy.ndimage's truncation), normalized; zero beyond that reach. A Gaussian truncated at 3σ
    has another support and other weights."""
    size, centre, epsilon = 41, 20, 0.1
    normals = np.zeros((size, size, 3), np.float32)
    normals[..., 2] = 1
    normals[centre, centre, 0] = epsilon
    got = normal_curvature(normals, scales=(sigma,), border="wrap", **backend.options)
    radius = int(4 * sigma + 0.5)
    t = np.arange(size) - centre
    g = np.where(np.abs(t) <= radius, np.exp(-0.5 * (t / sigma) ** 2), 0.0)
    g /= g.sum()
    nx = epsilon / np.sqrt(1 + epsilon**2)  # the tilted texel, normalized
    smoothed = nx * np.outer(g, g)
    expected = 0.5 * (np.roll(smoothed, -1, axis=1) - np.roll(smoothed, 1, axis=1)) / 2
    assert got.dtype == np.float32
    assert_close(got, expected, atol=1e-7)
    assert (got[np.abs(t) > radius, :] == 0).all() and (got[:, np.abs(t) > radius + 1] == 0).all()
