"""``render.scenes.icosphere``, the sphere mesh the occlusion, curvature and texture-set tests and the
ray-casting bench build on: checked against the sphere itself, not against its own output."""

from __future__ import annotations

import math

import numpy as np
import pytest

from normaltools.errors import UsageError
from normaltools.render.scenes import icosphere


@pytest.mark.parametrize("level", [0, 1, 3])
def test_a_closed_outward_surface_on_the_sphere(level):
    radius, centre = 2.5, np.array([1.0, -2.0, 0.5])
    sphere = icosphere(level, radius=radius, centre=centre)
    positions, faces = sphere.positions, sphere.indices.astype(np.int64)
    assert len(faces) == 20 * 4**level
    assert len(positions) == 10 * 4**level + 2  # Euler: V − E + F = 2 with E = 3F/2
    offsets = positions - centre
    assert np.allclose(np.linalg.norm(offsets, axis=1), radius, rtol=0, atol=1e-12)
    assert np.allclose(sphere.normals, offsets / radius, rtol=0, atol=1e-12)
    # closed and consistently wound: every directed edge once, its reverse once
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    directed = {tuple(e) for e in edges.tolist()}
    assert len(directed) == len(edges) and all((b, a) in directed for a, b in directed)
    # counter-clockwise from outside: each face's normal points away from the centre, and the
    # enclosed volume (divergence theorem) is the inscribed polyhedron's: below the ball's, and
    # above the ball of the smallest face distance from the centre
    a, b, c = (offsets[faces[:, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    assert (np.einsum("ij,ij->i", normal, a + b + c) > 0).all()
    volume = np.einsum("ij,ij->", a, np.cross(b, c)) / 6
    inner = np.min(np.abs(np.einsum("ij,ij->i", normal / np.linalg.norm(normal, axis=1, keepdims=True), a)))
    assert 4 / 3 * math.pi * inner**3 < volume < 4 / 3 * math.pi * radius**3


@pytest.mark.parametrize("level", [-1, 11, 1.5, True, "2"])
def test_a_level_out_of_range_is_refused(level):
    with pytest.raises(UsageError, match="level"):
        icosphere(level)
