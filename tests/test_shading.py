"""Shading: kernel against the NumPy reference for every option, closed-form values, the flat-map
identities, the world/tangent relation, the cube map variant, and no NaN at the edge cases."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from comparison import assert_close

from normaltools.codec import decode_normals, encode_normals
from normaltools.cubemap import normalization_cubemap
from normaltools.errors import InvalidDataError, UsageError
from normaltools.reference import shading as reference
from normaltools.shading import Light, Material, Surface, shade
from normaltools.vectors import angle_degrees

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)


def _random_surface(rng, count, *, orthonormal=False):
    position = rng.uniform(-2, 2, size=(count, 3)).astype(np.float32)
    normal = rng.normal(size=(count, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    tangent = rng.normal(size=(count, 3))
    tangent -= np.sum(tangent * normal, 1, keepdims=True) * normal
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    if not orthonormal:  # interpolated vertex vectors: shorter than 1 and not orthogonal
        normal = normal * rng.uniform(0.7, 1.0, size=(count, 1))
        tangent = tangent * rng.uniform(0.6, 1.0, size=(count, 1)) + 0.2 * normal
    w = rng.choice([-1.0, 1.0], size=(count, 1))
    uv = rng.uniform(-3, 5, size=(count, 2))
    hit = rng.uniform(size=count) > 0.1
    return Surface(
        position,
        normal.astype(np.float32),
        np.concatenate([tangent, w], 1).astype(np.float32),
        uv.astype(np.float32),
        hit,
    )


def _random_map(rng, shape=(7, 5)):
    n = rng.normal(size=(*shape, 3))
    n[..., 2] = np.abs(n[..., 2]) + 0.5
    return (n / np.linalg.norm(n, axis=-1, keepdims=True)).astype(np.float32)


CASES = list(itertools.product(["world", "tangent"], ["math", "cubemap"], [False, True], [False, True]))


@pytest.mark.parametrize(
    "lighting, normalize, directional, with_map", CASES, ids=["-".join(map(str, case)) for case in CASES]
)
def test_kernel_matches_reference(queue, rng, lighting, normalize, directional, with_map):
    surface = _random_surface(rng, 3001)
    light = Light((0.3, -0.5, 0.8) if directional else (3.0, -2.0, 4.0), directional=directional, color=(1.0, 0.9, 0.7))
    material = Material(ambient=0.05, diffuse=0.7, specular=0.6, shininess=20, albedo=(0.8, 0.5, 0.3))
    options = dict(
        eye=(0.5, -6, 3),
        light=light,
        material=material,
        lighting=lighting,
        normalize=normalize,
        cubemap=normalization_cubemap(16, backend="numpy"),
        normal_map=_random_map(rng) if with_map else None,
        shadow=rng.uniform(size=3001) > 0.7,
        background=(0.2, 0.3, 0.4),
    )
    kernel = shade(surface, **options, queue=queue)
    expected = shade(surface, **options, backend="numpy")
    assert kernel.color.dtype == np.float32 and kernel.normal.dtype == np.float32
    assert_close(kernel.color, expected.color, atol=5e-5, what="colours")
    assert_close(kernel.normal, expected.normal, atol=5e-6, what="normals")
    assert np.all(kernel.color[~surface.hit] == np.float32([0.2, 0.3, 0.4]))


def test_closed_form_lambert_and_blinn(backend):
    # N = +Z at the origin; the light 60° from N in the XZ plane (directional), the eye along N.
    surface = Surface(
        np.zeros((1, 3), np.float32),
        np.float32([[0, 0, 1]]),
        np.float32([[1, 0, 0, 1]]),
        np.zeros((1, 2), np.float32),
        np.array([True]),
    )
    light = Light((math.sin(math.pi / 3), 0, math.cos(math.pi / 3)), directional=True)
    compute = backend.options
    result = shade(surface, eye=(0, 0, 5), light=light, **compute)
    expected = 0.1 + 0.8 * 0.5 + 0.5 * math.cos(math.pi / 6) ** 32  # h is 30° from N
    np.testing.assert_allclose(result.color[0], expected, rtol=2e-6)


def test_flat_float_map_reproduces_unperturbed_shading_exactly(rng, backend):
    surface = _random_surface(rng, 2000)
    compute = backend.options
    flat = np.zeros((9, 6, 3), np.float32)
    flat[..., 2] = 1
    for lighting in ("world", "tangent"):
        plain = shade(surface, eye=(0, -5, 2), lighting=lighting, **compute)
        mapped = shade(surface, eye=(0, -5, 2), normal_map=flat, lighting=lighting, **compute)
        assert np.array_equal(mapped.color, plain.color)
        assert np.array_equal(mapped.normal, plain.normal)


def test_eight_bit_flat_map_is_within_its_decoding_error(queue, rng):
    surface = _random_surface(rng, 2000, orthonormal=True)
    flat = np.zeros((8, 8, 3), np.float32)
    flat[..., 2] = 1
    decoded = decode_normals(encode_normals(flat, bits=8, backend="numpy"), backend="numpy")
    # (128, 128, 255) decodes to (1/255, 1/255, 1) renormalized: atan(√2/255) = 0.318° off.
    offset = math.degrees(math.atan(math.sqrt(2) / 255))
    assert 0.31 < offset < 0.32
    plain = shade(surface, eye=(0, -5, 2), queue=queue)
    mapped = shade(surface, eye=(0, -5, 2), normal_map=decoded, queue=queue)
    hit = surface.hit
    angles = angle_degrees(mapped.normal[hit], plain.normal[hit])
    # An orthonormal frame carries the tilt unchanged into world space.
    assert angles.max() < 0.32 and angles.min() > 0.31
    # Colour moves by at most kd·Δ + ks·32·Δ for a tilt Δ (radians) of n.
    assert np.abs(mapped.color - plain.color).max() < (0.8 + 0.5 * 32) * math.radians(0.32)


def test_world_and_tangent_lighting_agree_for_orthonormal_frames_only(queue, rng):
    normal_map = _random_map(rng)
    orthonormal = _random_surface(rng, 2000, orthonormal=True)
    world = shade(orthonormal, eye=(0, -5, 2), normal_map=normal_map, queue=queue)
    tangent = shade(orthonormal, eye=(0, -5, 2), normal_map=normal_map, lighting="tangent", queue=queue)
    assert_close(tangent.color, world.color, atol=3e-5)
    skewed = _random_surface(rng, 2000)
    world = shade(skewed, eye=(0, -5, 2), normal_map=normal_map, queue=queue)
    tangent = shade(skewed, eye=(0, -5, 2), normal_map=normal_map, lighting="tangent", queue=queue)
    assert np.abs(tangent.color - world.color).max() > 0.05


def test_cube_map_normalization_costs_what_the_cube_map_is_worth(queue, rng):
    surface = _random_surface(rng, 2000, orthonormal=True)
    exact = shade(surface, eye=(0, -5, 2), queue=queue)
    fine = shade(
        surface,
        eye=(0, -5, 2),
        normalize="cubemap",
        cubemap=normalization_cubemap(256, storage="float", queue=queue),
        queue=queue,
    )
    coarse = shade(
        surface,
        eye=(0, -5, 2),
        normalize="cubemap",
        cubemap_filter="nearest",
        cubemap=normalization_cubemap(8, queue=queue),
        queue=queue,
    )
    fine_error = np.abs(fine.color - exact.color).max()
    coarse_error = np.abs(coarse.color - exact.color).max()
    assert fine_error < 2e-3 < 0.05 < coarse_error


@pytest.mark.stability
def test_no_nan_at_the_edge_cases(backend):
    compute = backend.options
    position = np.float32([[0, 0, 0], [0, 0, 0], [0, 0, 0], [1, 1, 1], [0, 0, 0], [0, 0, 0]])
    normal = np.float32([[0, 0, 1], [0, 0, 1], [0, 0, 1], [0, 0, 1], [0, 0, 0], [0, 0, 1]])
    tangent = np.float32([[1, 0, 0, 1], [1, 0, 0, 1], [0, 0, 0, 1], [1, 0, 0, 1], [0, 0, 0, 1], [0, 0, 1, -1]])
    surface = Surface(position, normal, tangent, np.zeros((6, 2), np.float32), np.ones(6, bool))
    zero_map = np.zeros((2, 2, 3), np.float32)  # no direction anywhere: the flat normal
    for light in (
        Light((0, 0, -3)),
        Light((1, 0, 0), directional=True),
        Light((1, 1, 1)),
        Light((0, 0, -1), directional=True),
    ):
        for lighting in ("world", "tangent"):
            for eye in ((0, 0, 5), (1, 1, 1), (0, 0, -5)):
                for normal_map in (None, zero_map):
                    result = shade(
                        surface,
                        eye=eye,
                        light=light,
                        normal_map=normal_map,
                        lighting=lighting,
                        material=Material(shininess=0.0),
                        **compute,
                    )
                    assert np.isfinite(result.color).all() and np.isfinite(result.normal).all()
    # A light exactly behind the surface leaves the ambient term alone.
    behind = shade(surface, eye=(0, 0, 5), light=Light((0, 0, -1), directional=True), **compute)
    np.testing.assert_array_equal(behind.color[0], np.float32([0.1, 0.1, 0.1]))
    # Grazing light (l ⟂ n): no diffuse, no specular.
    grazing = shade(surface, eye=(0, 0, 5), light=Light((1, 0, 0), directional=True), **compute)
    np.testing.assert_allclose(grazing.color[0], 0.1, atol=1e-7)


def test_bilinear_repeat_sampling_of_the_map(rng):
    normal_map = _random_map(rng, (5, 7))
    rows, cols = np.mgrid[0:5, 0:7]
    uv = np.stack([(cols + 0.5) / 7, 1 - (rows + 0.5) / 5], -1).reshape(-1, 2).astype(np.float32)
    centres = reference.sample_normal_map(normal_map, uv)
    assert_close(centres, normal_map.reshape(-1, 3), atol=1e-6)
    shifted = reference.sample_normal_map(normal_map, uv + np.float32([3, -2]))
    assert_close(shifted, centres, atol=1e-5)
    # Half-way between two texels: their renormalized mean, across the wrap too.
    between = reference.sample_normal_map(normal_map, np.float32([[0.0, 1 - 0.5 / 5]]))
    mean = normal_map[0, 0] + normal_map[0, 6]
    assert_close(between[0], mean / np.linalg.norm(mean), atol=1e-6)


def test_bad_input_is_refused(rng):
    surface = _random_surface(rng, 10)
    with pytest.raises(UsageError):
        shade(surface, eye=(0, 0, 1), lighting="object", backend="numpy")
    with pytest.raises(UsageError):
        shade(surface, eye=(0, 0, 1), normalize="cubemap", backend="numpy")
    with pytest.raises(InvalidDataError):
        shade(surface, eye=(0, 0, 1), normal_map=np.full((2, 2, 3), np.nan), backend="numpy")
    with pytest.raises(UsageError):
        Material(shininess=-1)
    with pytest.raises(UsageError):
        Light((0, 0, 0), directional=True)


def test_trilinear_mip_sampling_kernel_matches_reference(queue, rng):
    from normaltools.mips import normal_mip_chain

    surface = _random_surface(rng, 3000)
    chain = normal_mip_chain(_random_map(rng, (16, 24)), backend="numpy")
    lod = rng.uniform(-2, len(chain) + 1, size=3000).astype(np.float32)
    lod[:100] = np.round(lod[:100])
    kernel = shade(surface, eye=(0, -5, 2), normal_map=chain, lod=lod, queue=queue)
    expected = shade(surface, eye=(0, -5, 2), normal_map=chain, lod=lod, backend="numpy")
    assert_close(kernel.color, expected.color, atol=5e-5, what="colours")
    assert_close(kernel.normal, expected.normal, atol=5e-6, what="normals")


def test_trilinear_levels(rng):
    from normaltools.mips import normal_mip_chain

    normal_map = _random_map(rng, (16, 8))
    chain = normal_mip_chain(normal_map, backend="numpy")
    uv = rng.uniform(-1, 2, size=(500, 2)).astype(np.float32)
    # λ <= 0 is level 0's bilinear sample exactly; a whole λ = k is level k's, renormalized.
    assert np.array_equal(
        reference.sample_mip_chain(chain, uv, np.full(500, -3.0)), reference.sample_normal_map(normal_map, uv)
    )
    for k in range(1, len(chain)):
        assert_close(
            reference.sample_mip_chain(chain, uv, np.full(500, float(k))),
            reference.sample_normal_map(chain[k], uv),
            atol=1e-6,
        )
    # The coarsest level is the renormalized mean of the whole map.
    mean = normal_map.reshape(-1, 3).mean(axis=0)
    assert_close(
        reference.sample_mip_chain(chain, uv[:3], np.full(3, 99.0)),
        np.tile(mean / np.linalg.norm(mean), (3, 1)),
        atol=1e-5,
    )
