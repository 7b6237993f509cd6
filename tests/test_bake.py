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


def h(s, t):
    return 0.5 * np.sin(2 * np.pi * 3 * s) * np.cos(2 * np.pi * 2 * t)


def displaced_torus(segments):
    """P' = P + k·h·N with the closed-form normal of DESIGN.md "Displacement" at every vertex."""
    mesh = tessellate_torus(M, N, segments=segments, dtype=np.float64)
    s, t = mesh.parameters.T
    positions, normals = closed_form(s, t)
    return Mesh(positions=positions.astype(np.float32), indices=mesh.indices,
                normals=normals.astype(np.float32), uv=mesh.uv)


def closed_form(s, t):
    a, b = 2 * np.pi * s, 2 * np.pi * t
    n = np.stack([np.cos(a) * np.cos(b), np.sin(a) * np.cos(b), np.sin(b)], -1)
    tangent = np.stack([-np.sin(a), np.cos(a), np.zeros_like(a)], -1)
    bitangent = np.stack([-np.sin(b) * np.cos(a), -np.sin(b) * np.sin(a), np.cos(b)], -1)
    r = M + N * np.cos(b)
    p = np.stack([r * np.cos(a), r * np.sin(a), N * np.sin(b)], -1)
    kh = K * h(s, t)
    h_s = K * 0.5 * 2 * np.pi * 3 * np.cos(2 * np.pi * 3 * s) * np.cos(2 * np.pi * 2 * t)
    h_t = -K * 0.5 * 2 * np.pi * 2 * np.sin(2 * np.pi * 3 * s) * np.sin(2 * np.pi * 2 * t)
    kappa_s, kappa_t = np.cos(b) / r, 1 / N
    normal = (n - (h_s / (2 * np.pi * r * (1 + kh * kappa_s)))[:, None] * tangent
              - (h_t / (2 * np.pi * N * (1 + kh * kappa_t)))[:, None] * bitangent)
    return p + kh[:, None] * n, normal / np.linalg.norm(normal, axis=1, keepdims=True)


def locate(uv, indices, points):
    """Brute force: the triangle containing each uv point and its barycentrics (test's own)."""
    tri = uv[indices]
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    found = np.full(len(points), -1)
    bary = np.zeros((len(points), 3))
    for start in range(0, len(points), 512):
        q = points[start:start + 512, None, :]
        d = (b[:, 1] - c[:, 1]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 1] - c[:, 1])
        w0 = ((b[:, 1] - c[:, 1]) * (q[..., 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (q[..., 1] - c[:, 1])) / d
        w1 = ((c[:, 1] - a[:, 1]) * (q[..., 0] - c[:, 0]) + (a[:, 0] - c[:, 0]) * (q[..., 1] - c[:, 1])) / d
        w2 = 1 - w0 - w1
        inside = (w0 >= -1e-9) & (w1 >= -1e-9) & (w2 >= -1e-9)
        first = np.argmax(inside, axis=1)
        rows = np.arange(len(first))
        ok = inside[rows, first]
        found[start:start + 512][ok] = first[ok]
        bary[start:start + 512][ok] = np.stack([w0[rows, first], w1[rows, first], w2[rows, first]], -1)[ok]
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
    rows, cols = np.mgrid[1:size - 1, 1:size - 1]  # away from the island's border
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
