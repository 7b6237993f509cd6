"""Baking: the displaced torus against the closed form, flat bakes, misses, padding, the
object ↔ tangent round trip, kernel against reference, the render round trip."""

import numpy as np
import pytest
from scipy import ndimage

from normaltools import runtime
from normaltools.bake import bake_normals, object_to_tangent_map, tangent_to_object_map
from normaltools.errors import InvalidDataError, UsageError
from normaltools.frames import Mesh
from normaltools.mikktspace import mikktspace_tangents
from normaltools.torus import tessellate_torus

M, N, K = 1.0, 0.25, 0.03
OPENCL = runtime.opencl_available()
needs_opencl = pytest.mark.skipif(not OPENCL, reason="the large bakes cast on OpenCL")


def wave(s, t, mirrored=False):
    """h and its parameter derivatives: sin(6πs)·cos(4πt)/2, or cos(6πs)·cos(4πt)/2 (symmetric
    under s → 1 − s, for the mirrored layout)."""
    a, b = 2 * np.pi * 3 * s, 2 * np.pi * 2 * t
    if mirrored:
        return (
            0.5 * np.cos(a) * np.cos(b),
            -0.5 * 6 * np.pi * np.sin(a) * np.cos(b),
            -0.5 * 4 * np.pi * np.cos(a) * np.sin(b),
        )
    return (
        0.5 * np.sin(a) * np.cos(b),
        0.5 * 6 * np.pi * np.cos(a) * np.cos(b),
        -0.5 * 4 * np.pi * np.sin(a) * np.sin(b),
    )


def displaced_torus(segments, mirrored=False):
    """P' = P + k·h·N with the closed-form normal of docs/conventions.md "Displacement" at every vertex."""
    mesh = tessellate_torus(M, N, segments=segments, dtype=np.float64)
    s, t = mesh.parameters.T
    positions, normals = closed_form(s, t, mirrored)
    return Mesh(
        positions=positions.astype(np.float32),
        indices=mesh.indices,
        normals=normals.astype(np.float32),
        uv=mesh.uv.astype(np.float32),
        tangents=np.asarray(mesh.tangents, np.float32),
    )


def closed_form(s, t, mirrored=False):
    a, b = 2 * np.pi * s, 2 * np.pi * t
    n = np.stack([np.cos(a) * np.cos(b), np.sin(a) * np.cos(b), np.sin(b)], -1)
    tangent = np.stack([-np.sin(a), np.cos(a), np.zeros_like(a)], -1)
    bitangent = np.stack([-np.sin(b) * np.cos(a), -np.sin(b) * np.sin(a), np.cos(b)], -1)
    r = M + N * np.cos(b)
    p = np.stack([r * np.cos(a), r * np.sin(a), N * np.sin(b)], -1)
    height, d_s, d_t = wave(s, t, mirrored)
    kh, h_s, h_t = K * height, K * d_s, K * d_t
    kappa_s, kappa_t = np.cos(b) / r, 1 / N
    normal = (
        n
        - (h_s / (2 * np.pi * r * (1 + kh * kappa_s)))[:, None] * tangent
        - (h_t / (2 * np.pi * N * (1 + kh * kappa_t)))[:, None] * bitangent
    )
    return p + kh[:, None] * n, normal / np.linalg.norm(normal, axis=1, keepdims=True)


def locate(uv, indices, points):
    """Brute force: the triangle containing each uv point and its barycentrics (test's own)."""
    tri = uv[indices]
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    found = np.full(len(points), -1)
    bary = np.zeros((len(points), 3))
    for start in range(0, len(points), 512):
        q = points[start : start + 512, None, :]
        d = (b[:, 1] - c[:, 1]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 1] - c[:, 1])
        w0 = ((b[:, 1] - c[:, 1]) * (q[..., 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (q[..., 1] - c[:, 1])) / d
        w1 = ((c[:, 1] - a[:, 1]) * (q[..., 0] - c[:, 0]) + (a[:, 0] - c[:, 0]) * (q[..., 1] - c[:, 1])) / d
        w2 = 1 - w0 - w1
        inside = (w0 >= -1e-9) & (w1 >= -1e-9) & (w2 >= -1e-9)
        first = np.argmax(inside, axis=1)
        rows = np.arange(len(first))
        ok = inside[rows, first]
        found[start : start + 512][ok] = first[ok]
        bary[start : start + 512][ok] = np.stack([w0[rows, first], w1[rows, first], w2[rows, first]], -1)[ok]
    return found, bary


def angles(a, b):
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), (a * b).sum(-1)))


@needs_opencl
def test_displaced_torus_matches_closed_form():
    size = 128
    low = tessellate_torus(M, N, segments=(48, 24))
    high = displaced_torus((480, 240))
    result = bake_normals(low, high, size, front=0.05, rear=0.05, backend="opencl")
    assert result.covered.all() and not result.missed.any()
    assert np.isfinite(result.normals).all()
    rows, cols = np.mgrid[1 : size - 1, 1 : size - 1]  # away from the island's border
    uv = np.stack([(cols + 0.5) / size, 1 - (rows + 0.5) / size], -1).reshape(-1, 2)
    indices = np.asarray(low.indices)
    triangle, bary = locate(np.asarray(low.uv, np.float64), indices, uv)
    assert (triangle >= 0).all()
    corners = indices[triangle]
    frames = mikktspace_tangents(low.positions, low.normals, low.uv, low.indices, backend="numpy")
    corner_tangents = frames.tangents.reshape(-1, 3, 4)[triangle]
    blend = lambda v: (bary[..., None] * v).sum(1)  # noqa: E731
    p = blend(np.asarray(low.positions, np.float64)[corners])
    vn = blend(np.asarray(low.normals, np.float64)[corners])
    vt = blend(corner_tangents[..., :3].astype(np.float64))
    w = corner_tangents[:, 0, 3]
    b = w[:, None] * np.cross(vn, vt)
    height = result.height[rows, cols].reshape(-1)
    x = p + height[:, None] * vn / np.linalg.norm(vn, axis=1, keepdims=True)
    s = np.arctan2(x[:, 1], x[:, 0]) / (2 * np.pi) % 1.0
    t = np.arctan2(x[:, 2], np.hypot(x[:, 0], x[:, 1]) - M) / (2 * np.pi) % 1.0
    surface, exact = closed_form(s, t)
    # the hit lies on the displaced surface (within the high mesh's chord error)
    assert np.abs(np.linalg.norm(x - surface, axis=1)).max() < 2e-4
    expected = np.linalg.solve(np.stack([vt, b, vn], axis=2), exact[..., None])[..., 0]
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    baked = result.normals[rows, cols].reshape(-1, 3).astype(np.float64)
    error = angles(baked, expected)
    print("closed form: max", error.max(), "mean", error.mean())
    assert error.max() < 0.05  # float tolerance stated in docs/bake.md (measured ≈ 0.01°)
    # the map encodes to the expected codes within one step of 8 bits
    code = lambda n: np.rint((n * 0.5 + 0.5) * 255)  # noqa: E731
    assert np.abs(code(baked) - code(expected)).max() <= 1


def flat_plane(n=4, *, uv_offset=0.0, uv_scale=1.0):
    """A unit square grid in z = 0 facing +z, uv = offset + scale·(x, y)."""
    y, x = np.mgrid[0 : n + 1, 0 : n + 1] / n
    positions = np.stack([x, y, np.zeros_like(x)], -1).reshape(-1, 3).astype(np.float32)
    uv = (uv_offset + uv_scale * np.stack([x, y], -1).reshape(-1, 2)).astype(np.float32)
    faces = []
    for r in range(n):
        for c in range(n):
            a = r * (n + 1) + c
            faces += [(a, a + 1, a + n + 2), (a, a + n + 2, a + n + 1)]
    normals = np.tile(np.float32([0, 0, 1]), (len(positions), 1))
    return Mesh(positions=positions, indices=np.array(faces, np.int32), normals=normals, uv=uv)


@pytest.mark.stability
@pytest.mark.parametrize("tangents", ["mikktspace", "lengyel"])
def test_flat_high_equal_low_encodes_flat_everywhere_covered(backend, tangents):
    low = tessellate_torus(M, N, segments=(24, 12))
    result = bake_normals(low, low, 48, tangents=tangents, front=0.01, rear=0.01, **backend.options)
    assert result.covered.all() and not result.missed.any()
    code = np.rint((result.normals * 0.5 + 0.5) * 255)
    np.testing.assert_array_equal(code[result.covered], np.tile([128, 128, 255], (result.covered.sum(), 1)))
    assert np.abs(result.height).max() < 1e-5


@pytest.mark.stability
def test_a_low_mesh_without_normals_is_smooth_across_its_uv_seams(backend):
    """The low torus has copies of its vertices along both uv seams; the high is the same surface
    with one vertex per position (no seams, no uv). Computed without a weld, each copy's normal on
    the low sees only its side's triangles, so the low's normals disagree with the high's along
    the seams and the bake shows them (1,988 texels off flat by > 0.1°, up to 7.5°, before); welded by position
    (``smooth_normals``), both get the same area-weighted normals and the map is flat."""
    low = tessellate_torus(M, N, segments=(48, 24))
    _, first, inverse = np.unique(low.positions, axis=0, return_index=True, return_inverse=True)
    high = Mesh(positions=low.positions[first], indices=inverse.reshape(-1)[low.indices].astype(np.int32))
    assert high.vertex_count < low.vertex_count  # the seams' copies are gone
    bare = Mesh(positions=low.positions, indices=low.indices, uv=low.uv)
    result = bake_normals(bare, high, 128, front=0.01, rear=0.01, **backend.options)
    assert result.covered.any() and not result.missed[result.covered].any()
    covered = result.normals[result.covered]
    angles = np.degrees(np.arccos(np.clip(covered[:, 2] / np.linalg.norm(covered, axis=1), -1, 1)))
    assert angles.max() < 0.01, f"{np.count_nonzero(angles > 0.1)} texels off flat by > 0.1°, up to {angles.max():.2f}°"


def test_position_weld_joins_bitwise_equal_positions_only():
    from normaltools.frames import position_weld

    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0], [1, 0, 1e-7], [1, 0, 0]], np.float32)
    np.testing.assert_array_equal(position_weld(positions), [0, 1, 0, 3, 1])
    assert position_weld(np.zeros((0, 3), np.float32)).shape == (0,)


def test_object_space_flat_bake_is_the_low_normal(backend):
    low = tessellate_torus(M, N, segments=(24, 12))
    result = bake_normals(low, low, 32, space="object", front=0.01, rear=0.01, **backend.options)
    rows, cols = np.mgrid[0:32, 0:32]
    s, t = (cols + 0.5) / 32, 1 - (rows + 0.5) / 32
    exact = np.stack(
        [
            np.cos(2 * np.pi * s) * np.cos(2 * np.pi * t),
            np.sin(2 * np.pi * s) * np.cos(2 * np.pi * t),
            np.sin(2 * np.pi * t),
        ],
        -1,
    )
    # the mesh's interpolated vertex normal vs the true torus normal: the 24 × 12 facet error
    assert angles(result.normals, exact).max() < 8


@pytest.mark.stability
def test_rays_that_miss_are_reported_flat_and_finite(backend):
    low = flat_plane(4, uv_offset=0.1, uv_scale=0.8)
    high = flat_plane(2)
    high = high.replace(positions=high.positions * np.float32([0.5, 1, 1]) + np.float32([0, 0, 0.01]))  # x < 0.5 only
    result = bake_normals(low, high, 40, front=0.05, rear=0.05, padding=0, **backend.options)
    rows, cols = np.mgrid[0:40, 0:40]
    x = ((cols + 0.5) / 40 - 0.1) / 0.8
    assert result.missed[result.covered & (x > 0.55)].all()
    assert not result.missed[result.covered & (x < 0.45)].any()
    np.testing.assert_array_equal(
        result.normals[result.missed], np.tile(np.float32([0, 0, 1]), (result.missed.sum(), 1))
    )
    assert (result.height[result.missed] == 0).all()
    np.testing.assert_allclose(result.height[result.covered & ~result.missed], 0.01, atol=1e-6)
    assert np.isfinite(result.normals).all() and np.isfinite(result.height).all()


@pytest.mark.parametrize("padding", [0, 1, 3, None])
def test_padding_fills_exactly_the_texels_within_p(padding):
    """The island is inset in the map; dilation reaches exactly P texels (Chebyshev), copying
    the nearest covered texel; beyond it the flat normal. None: the documented default, 4
    (docs/bake.md)."""
    low = flat_plane(3, uv_offset=0.3, uv_scale=0.4)
    high = low.replace(normals=np.tile(np.float32([0.6, 0, 0.8]), (low.vertex_count, 1)))
    given = {} if padding is None else {"padding": padding}
    result = bake_normals(low, high, 37, front=0.01, rear=0.01, backend="numpy", **given)
    padding = 4 if padding is None else padding
    covered = result.covered
    reach = (
        ndimage.binary_dilation(covered, structure=np.ones((3, 3), bool), iterations=padding) if padding else covered
    )
    tilted = np.isclose(result.normals[..., 0], 0.6, atol=1e-5)
    np.testing.assert_array_equal(tilted, reach)
    np.testing.assert_array_equal(result.normals[~reach], np.tile(np.float32([0, 0, 1]), ((~reach).sum(), 1)))
    # conservative coverage: every texel the island's square [0.3, 0.7]² touches with area
    edges = np.floor(np.array([0.3, 0.7]) * 37).astype(int)
    expected = np.zeros((37, 37), bool)
    expected[37 - 1 - edges[1] : 37 - edges[0], edges[0] : edges[1] + 1] = True
    np.testing.assert_array_equal(covered, expected)


@pytest.mark.parametrize("tangents", ["mikktspace", "lengyel"])
def test_object_tangent_round_trip(backend, tangents):
    low = tessellate_torus(M, N, segments=(16, 8), uv_scale=(2, 1))
    rng = np.random.default_rng(1)
    tangent_map = rng.normal(size=(40, 56, 3)) * [0.4, 0.4, 0.2] + [0, 0, 1]
    tangent_map = (tangent_map / np.linalg.norm(tangent_map, axis=2, keepdims=True)).astype(np.float32)
    obj, covered = tangent_to_object_map(tangent_map, low, tangents=tangents, **backend.options)
    back, covered2 = object_to_tangent_map(obj, low, tangents=tangents, **backend.options)
    np.testing.assert_array_equal(covered, covered2)
    assert angles(back[covered], tangent_map[covered]).max() < 1e-3
    code = lambda n: np.rint((n * 0.5 + 0.5) * 255)  # noqa: E731
    assert np.abs(code(back) - code(tangent_map)).max() <= 1
    # the object map is not the tangent map (the conversion did something)
    assert angles(obj[covered], tangent_map[covered]).max() > 30


@pytest.mark.skipif(not OPENCL, reason="kernel vs reference needs an OpenCL device")
@pytest.mark.parametrize("space", ["tangent", "object"])
def test_kernel_matches_reference(space):
    low = tessellate_torus(M, N, segments=(12, 6))
    high = displaced_torus((36, 18))
    a = bake_normals(low, high, 23, front=0.05, rear=0.05, space=space, supersample=2, padding=2, backend="numpy")
    b = bake_normals(low, high, 23, front=0.05, rear=0.05, space=space, supersample=2, padding=2, backend="opencl")
    np.testing.assert_array_equal(a.covered, b.covered)
    np.testing.assert_array_equal(a.missed, b.missed)
    assert angles(a.normals, b.normals).max() < 0.01
    np.testing.assert_allclose(a.height, b.height, atol=1e-5)


def test_cage_rays_start_on_the_cage(backend):
    low = flat_plane(2)
    cage = low.replace(positions=low.positions + np.float32([0, 0, 0.2]))
    high = low.replace(
        positions=low.positions + np.float32([0, 0, 0.05]),
        normals=np.tile(np.float32([0, 0.6, 0.8]), (low.vertex_count, 1)),
    )
    result = bake_normals(low, high, 8, cage=cage, rear=0.01, **backend.options)
    assert not result.missed.any()
    np.testing.assert_allclose(result.height[result.covered], 0.05, atol=1e-5)
    np.testing.assert_allclose(result.normals[result.covered], np.tile([0, 0.6, 0.8], (64, 1)), atol=1e-5)
    # without the cage and with front below the high surface, every ray misses
    assert bake_normals(low, high, 8, front=0.01, rear=0.01, **backend.options).missed.all()


def test_bad_input_is_refused():
    low = flat_plane(2)
    with pytest.raises(UsageError):
        bake_normals(low, low, 0)
    with pytest.raises(UsageError):
        bake_normals(low, low, 8, space="world")
    with pytest.raises(UsageError):
        bake_normals(low, low, 8, front=-1.0)
    with pytest.raises(UsageError):
        bake_normals(low, low, 8, tangents="analytic")
    with pytest.raises(InvalidDataError):
        bake_normals(low.replace(uv=None), low, 8)
    with pytest.raises(InvalidDataError):
        bake_normals(low, low.replace(positions=np.full_like(low.positions, np.nan)), 8)
    with pytest.raises(InvalidDataError):
        bake_normals(low, low, 8, cage=flat_plane(3))


def _render_pair(low_mesh, high, normal_map, size=(120, 90), reference_map=None, reference_mesh=None):
    """|reference − low with the map| per pixel: the reference is the high mesh with its own normals,
    or (``high`` None) ``reference_mesh`` (default ``low_mesh``) with ``reference_map``."""
    from normaltools.raycast import Camera
    from normaltools.render import Scene, render
    from normaltools.shading import Light, Material

    camera = Camera(eye=(0.4, -2.2, 1.6), target=(0, 0, 0), up=(0, 0, 1), fov=40, width=size[0], height=size[1])
    # a directional light and no specular: the image is 0.1 + 0.9·max(n·l, 0), a measure of n
    light = Light((0.3, -0.5, 1.0), directional=True)
    material = Material(ambient=0.1, diffuse=0.9, specular=0.0)
    options = dict(texture_filter="bilinear", backend="opencl")
    if high is not None:
        reference = render(Scene("high", camera, high, None, light, material), **options)
    else:
        reference = render(
            Scene("exact", camera, reference_mesh or low_mesh, reference_map, light, material), **options
        )
    baked = render(Scene("low", camera, low_mesh, normal_map, light, material), **options)
    inside = ndimage.binary_erosion((reference.coverage == 1) & (baked.coverage == 1), iterations=2)
    return np.abs(reference.image - baked.image).max(axis=2), inside, camera


def _hit_parameters(mesh, camera):
    from normaltools.raycast import build, cast

    origins, directions = camera.rays()
    hits = cast(
        build(mesh.positions, mesh.indices, backend="opencl"), origins[:, :, 0], directions[:, :, 0], backend="opencl"
    )
    x = origins[:, :, 0] + hits.t[..., None] * directions[:, :, 0]
    return np.arctan2(x[..., 1], x[..., 0]) / (2 * np.pi) % 1.0


@needs_opencl
def test_render_round_trip():
    """High rendered with its own normals vs low + baked map with the same MikkTSpace frames."""
    from normaltools.bake import mesh_with_tangents

    low = tessellate_torus(M, N, segments=(48, 24))
    high = displaced_torus((480, 240))
    result = bake_normals(low, high, 256, front=0.05, rear=0.05, backend="opencl")
    low_mikk, _ = mesh_with_tangents(low, "mikktspace", backend="opencl")
    error, inside, camera = _render_pair(low_mikk, high, result.normals)
    # the floor: the low mesh with the exact closed-form normals at its own points as its map;
    # what remains is the parallax of the ±0.015 displacement, which no normal map carries
    rows, cols = np.mgrid[0:256, 0:256]
    _, exact = closed_form(((cols + 0.5) / 256).ravel(), (1 - (rows + 0.5) / 256).ravel())
    exact_map, _ = object_to_tangent_map(exact.reshape(256, 256, 3), low, backend="opencl")
    floor, _, _ = _render_pair(low_mikk, high, exact_map)
    p99, p99_floor = np.percentile(error[inside], 99), np.percentile(floor[inside], 99)
    print("round trip: max", error[inside].max(), "p99", p99, "floor p99", p99_floor)
    assert p99 < 0.05 and error[inside].max() < 0.1
    assert abs(p99 - p99_floor) < 0.005
    # Lengyel's frames welded across the seams (the renderer's "lengyel"): on this well-tessellated
    # torus without mirrored uv they differ from MikkTSpace's only slightly; the difference of the
    # two renders, measured (docs/bake.md), stays below the parallax floor but is not zero
    low_lengyel, _ = low.with_lengyel_tangents(weld=low.weld, backend="opencl")
    error_l, inside_l, _ = _render_pair(low_lengyel, high, result.normals)
    both = inside & inside_l
    print("Lengyel at render time: p99", np.percentile(error_l[both], 99), "max", error_l[both].max())
    assert 0 < np.abs(error_l - error)[both].max() < 0.02


@needs_opencl
def test_mirrored_uv_bakes_and_renders_without_a_seam():
    """Both halves of the torus share the map (u = 0.05 + 0.9·(1 − |2s − 1|)); MikkTSpace splits
    the mirror lines, so the render has no seam there; Lengyel's frames (not split) do."""
    from normaltools.bake import mesh_with_tangents

    low = tessellate_torus(M, N, segments=(48, 24))
    u, v = np.asarray(low.uv).T
    low = low.replace(uv=np.stack([0.05 + 0.9 * (1 - np.abs(2 * u - 1)), 0.05 + 0.9 * v], -1).astype(np.float32))
    high = displaced_torus((480, 240), mirrored=True)
    result = bake_normals(low, high, 256, front=0.05, rear=0.05, backend="opencl")
    assert np.isfinite(result.normals).all() and not result.missed.any()
    low_mikk, _ = mesh_with_tangents(low, "mikktspace", backend="opencl")
    assert low_mikk.vertex_count > low.vertex_count  # the mirror lines were split
    # the truth of the shading: the low mesh with the exact closed-form normals at its own
    # points (texel u = 0.05 + 0.9·2s on both halves) as its map
    rows, cols = np.mgrid[0:256, 0:256]
    u, v = (cols + 0.5) / 256, 1 - (rows + 0.5) / 256
    _, exact = closed_form(np.clip((u - 0.05) / 0.9, 0, 1).ravel() / 2, np.clip((v - 0.05) / 0.9, 0, 1).ravel(), True)
    exact_map, _ = object_to_tangent_map(exact.reshape(256, 256, 3), low, backend="opencl")
    error, inside, camera = _render_pair(low_mikk, None, result.normals, reference_map=exact_map)
    s = _hit_parameters(low, camera)
    mirror = inside & (np.minimum(np.abs(s - 0.5), np.minimum(s, 1 - s)) * 48 < 1)
    elsewhere = inside & ~mirror
    print("vs exact map: mirror line max", error[mirror].max(), "elsewhere", error[elsewhere].max())
    assert mirror.sum() > 20
    # no seam: along the mirror lines the baked map renders as the exact one does, as elsewhere
    assert error[mirror].max() < 0.01 and error[elsewhere].max() < 0.01
    low_lengyel, _ = mesh_with_tangents(low, "lengyel", backend="opencl")
    error_l, inside_l, _ = _render_pair(
        low_lengyel, None, result.normals, reference_map=exact_map, reference_mesh=low_mikk
    )
    line = mirror & inside_l
    print(
        "mirror line, Lengyel frames at render time: max", error_l[line].max(), "p95", np.percentile(error_l[line], 95)
    )
    assert error_l[line].max() > 0.05


def test_cli_bake_writes_the_map_and_height_in_one_transaction(tmp_path):
    from normaltools.cli.main import main
    from normaltools.io import read_image, write_mesh

    low = tessellate_torus(M, N, segments=(16, 8))
    high = displaced_torus((64, 32))
    write_mesh(tmp_path / "low.glb", low)
    write_mesh(tmp_path / "high.ply", high)
    out, height = tmp_path / "n.png", tmp_path / "h.exr"
    argv = [
        "bake",
        str(tmp_path / "low.glb"),
        str(tmp_path / "high.ply"),
        str(out),
        "--size",
        "32",
        "--front",
        "0.06",
        "--rear",
        "0.06",
        "--height-out",
        str(height),
        "-q",
    ]
    assert main(argv) == 0
    pixels = read_image(out)
    assert pixels.shape[:2] == (32, 32) and pixels.dtype == np.uint8
    assert read_image(height).dtype == np.float32
    # the baked wave tilts the map: not flat
    assert np.abs(pixels[..., 0].astype(int) - 128).max() > 5
    before = out.read_bytes()
    assert main(argv) == 2  # exists, no --overwrite: nothing written
    assert out.read_bytes() == before
    assert main(argv + ["--overwrite", "--y", "directx"]) == 0
    flipped = read_image(out)
    assert np.abs(flipped[..., 1].astype(int) + pixels[..., 1].astype(int) - 256).max() <= 1


def test_cli_bake_torus_and_bad_input(tmp_path):
    from normaltools.cli.main import main
    from normaltools.io import read_image, write_image

    rows, cols = np.mgrid[0:32, 0:64]
    write_image(tmp_path / "h.png", (32768 + 20000 * np.sin(cols / 64 * 2 * np.pi * 2)).astype(np.uint16))
    out = tmp_path / "n.png"
    assert (
        main(
            [
                "bake-torus",
                str(out),
                "--height",
                str(tmp_path / "h.png"),
                "--displace",
                "0.02",
                "--size",
                "48",
                "--segments",
                "24",
                "12",
                "-q",
            ]
        )
        == 0
    )
    assert read_image(out).shape[:2] == (48, 48)
    bad = tmp_path / "bad.png"
    assert main(["bake-torus", str(bad), "--height", str(tmp_path / "missing.png"), "--displace", "0.02"]) == 1
    assert (
        main(
            [
                "bake-torus",
                str(bad),
                "--height",
                str(tmp_path / "h.png"),
                "--displace",
                "0.02",
                "--space",
                "object",
                "--y",
                "directx",
            ]
        )
        == 2
    )
    assert (
        main(
            [
                "bake-torus",
                str(bad),
                "--height",
                str(tmp_path / "h.png"),
                "--displace",
                "0.02",
                "--height-out",
                str(tmp_path / "x.png"),
            ]
        )
        == 2
    )
    assert not bad.exists()


def test_raster_batches_agree(monkeypatch):
    """The rasterizer's batches (pairs of triangle and texel) give the raster of one batch."""
    from normaltools.reference import bake as reference

    mesh = tessellate_torus(M, N, segments=(12, 6))
    uv = np.asarray(mesh.uv) * 0.8 + 0.1
    whole = reference.rasterize_uv(uv, mesh.indices, 50, 37)
    monkeypatch.setattr(reference, "RASTER_CHUNK", 97)
    batched = reference.rasterize_uv(uv, mesh.indices, 50, 37)
    np.testing.assert_array_equal(whole[0], batched[0])
    np.testing.assert_array_equal(whole[1], batched[1])
    assert (whole[0] >= 0).mean() > 0.5


@pytest.mark.skipif(not OPENCL, reason="the raster kernel needs an OpenCL device")
@pytest.mark.parametrize("size", [(50, 37), (64, 64)])
def test_raster_kernel_matches_reference(size):
    from normaltools.bake import rasterize_uv
    from normaltools.reference import bake as reference

    rng = np.random.default_rng(8)
    mesh = tessellate_torus(M, N, segments=(12, 6))
    cases = [
        np.asarray(mesh.uv) * 0.8 + 0.1,  # an island sharing edges
        rng.random((60, 2)) * 1.2 - 0.1,
    ]  # random overlapping triangles, some off the map
    faces = [np.asarray(mesh.indices), rng.integers(0, 60, (40, 3))]
    for uv, indices in zip(cases, faces):
        a = reference.rasterize_uv(uv, indices, *size)
        b = rasterize_uv(uv, indices, *size, backend="opencl")
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        assert (a[0] >= 0).any()


def test_default_front_and_rear_are_two_percent_of_the_low_meshs_diagonal(backend):
    """The documented default (2 % of the low mesh's bounding-box diagonal, before and behind):
    the unit square's diagonal is √2, so 0.0283. A high surface 0.025 above or below is reached
    from every covered texel; one 0.031 away is missed by every ray (1.77 % and 2.19 %)."""
    low = flat_plane(4)
    for offset, reached in ((0.025, True), (-0.025, True), (0.031, False), (-0.031, False)):
        high = flat_plane(2)
        high = high.replace(positions=high.positions + np.float32([0, 0, offset]))
        result = bake_normals(low, high, 16, padding=0, **backend.options)
        assert result.covered.all()
        if reached:
            assert not result.missed.any(), offset
            np.testing.assert_allclose(result.height, offset, atol=1e-6)
        else:
            assert result.missed.all(), offset
