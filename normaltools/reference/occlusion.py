"""NumPy reference for ambient occlusion, bent normals and thickness: clarity over speed.

The directions are made here from the documented formula (docs/bake.md, "Ambient occlusion"), in
float64, without the kernel's code: the PCG hash of Jarzynski and Olano (2020) in 64-bit integers
reduced mod 2³², the radical inverse from the binary digits, Duff et al.'s (2017) basis with both
of its vectors written out. The rays are cast by the reference ray caster (``raycast.cast_nearest``:
every ray against every triangle, float64), so this checks the kernel's direction set, its
traversal and its float32 arithmetic together. Small scenes only.
"""

from __future__ import annotations

import numpy as np

from .raycast import cast_nearest

__all__ = ["pcg_hash", "radical_inverse_2", "rotations", "duff_basis", "directions", "ambient_occlusion", "thickness"]

_MASK = 0xFFFFFFFF


def pcg_hash(v):
    """The PCG hash of 32-bit words (Jarzynski and Olano 2020): an LCG step, then PCG's RXS-M-XS.

    Parameters
    ----------
    v : array_like of int
        Values mod 2³².

    Returns
    -------
    ndarray of int64 in [0, 2³²)
    """
    state = (np.asarray(v, np.int64) * 747796405 + 2891336453) & _MASK
    word = (((state >> ((state >> 28) + 4)) ^ state) * 277803737) & _MASK
    return (word >> 22) ^ word


def radical_inverse_2(j):
    """φ₂(j): the binary digits of j mirrored about the point, j = Σ bₖ2ᵏ → Σ bₖ2⁻ᵏ⁻¹.

    Parameters
    ----------
    j : array_like of int, 0 <= j < 2²⁴

    Returns
    -------
    ndarray of float64 in [0, 1)
    """
    j = np.asarray(j, np.int64)
    result = np.zeros(j.shape)
    for k in range(24):
        result += ((j >> k) & 1) * 0.5 ** (k + 1)
    return result


def rotations(indices, seed):
    """The Cranley–Patterson shift (r₁, r₂) of each point index for ``seed``: the top 24 bits of
    h₁ = pcg(pcg(pcg(seed) + i)) and of h₂ = pcg(h₁), as fractions.

    Returns
    -------
    (N, 2) float64
    """
    h1 = pcg_hash(pcg_hash((int(pcg_hash(seed)) + np.asarray(indices, np.int64)) & _MASK))
    h2 = pcg_hash(h1)
    return np.stack([(h1 >> 8) / 2.0**24, (h2 >> 8) / 2.0**24], axis=-1)


def duff_basis(n):
    """Duff et al. 2017, "Building an orthonormal basis, revisited": (b₁, b₂) with (b₁, b₂, n)
    right-handed orthonormal, for unit n; the sign is copysign(1, n_z), so n_z = 0 and
    n = (0, 0, −1) are as good as any.

    Returns
    -------
    b1, b2 : (N, 3) float64
    """
    n = np.asarray(n, np.float64)
    x, y, z = n[:, 0], n[:, 1], n[:, 2]
    sign = np.copysign(1.0, z)
    a = -1.0 / (sign + z)
    b = x * y * a
    b1 = np.stack([1.0 + sign * x * x * a, sign * b, -sign * x], axis=1)
    b2 = np.stack([b, sign + y * y * a, -y], axis=1)
    return b1, b2


def directions(normals, rays, seed, first=0):
    """The ``rays`` cosine-weighted directions about each unit normal of points ``first``,
    ``first + 1``, …: the Hammersley point (j/R, φ₂(j)) shifted mod 1 by the point's rotation,
    then ρ = √u₁, φ = 2πu₂, d = ρ cos φ·b₁ + ρ sin φ·b₂ + √(1 − u₁)·n.

    Parameters
    ----------
    normals : (N, 3) array_like, unit
    rays : int
    seed : int
    first : int
        The index of the first point in the whole set.

    Returns
    -------
    (N, rays, 3) float64
    """
    normals = np.asarray(normals, np.float64)
    shift = rotations(first + np.arange(len(normals)), seed)
    j = np.arange(rays)
    u1 = np.mod(j / rays + shift[:, :1], 1.0)
    u2 = np.mod(radical_inverse_2(j) + shift[:, 1:], 1.0)
    rho, phi = np.sqrt(u1), 2 * np.pi * u2
    b1, b2 = duff_basis(normals)
    x, y, z = rho * np.cos(phi), rho * np.sin(phi), np.sqrt(1.0 - u1)
    return x[:, :, None] * b1[:, None, :] + y[:, :, None] * b2[:, None, :] + z[:, :, None] * normals[:, None, :]


def _cast(triangles, points, normals, sign, rays, distance, seed, offset, tmin, first):
    """t of the nearest hit (−1 on a miss) of every ray, and the directions: (N, R), (N, R, 3)."""
    normals = np.asarray(normals, np.float64)
    d = directions(sign * normals, rays, seed, first)
    origins = np.asarray(points, np.float64) + sign * offset * normals
    origins = np.broadcast_to(origins[:, None, :], d.shape).reshape(-1, 3)
    t, _, _ = cast_nearest(triangles, origins, d.reshape(-1, 3), tmin=tmin, tmax=distance)
    return t.reshape(len(normals), rays), d


def ambient_occlusion(triangles, points, normals, *, rays, distance, seed=0, offset=0.0, tmin=0.0, first=0):
    """AO and bent normals: the fraction of the rays about n from p + offset·n that meet no triangle
    at tmin < t < distance, and the normalized sum of those rays (n where there is none).

    Parameters
    ----------
    triangles : (F, 3, 3) array_like
    points, normals : (N, 3) array_like
        Normals unit.
    rays, distance, seed, offset, tmin, first
        As ``normaltools.occlusion``; ``first`` is the index of ``points[0]`` in the whole set.

    Returns
    -------
    ao : (N,) float32
    bent : (N, 3) float32
    """
    t, d = _cast(triangles, points, normals, 1.0, rays, distance, seed, offset, tmin, first)
    free = t < 0
    ao = free.mean(axis=1)
    total = (d * free[:, :, None]).sum(axis=1)
    length = np.linalg.norm(total, axis=1)
    bent = np.where((length > 0)[:, None], total / np.where(length > 0, length, 1)[:, None], normals)
    return ao.astype(np.float32), bent.astype(np.float32)


def thickness(triangles, points, normals, *, rays, distance, seed=0, offset=0.0, tmin=0.0, first=0):
    """Thickness: the mean over the rays about −n from p − offset·n of the nearest hit's t at
    tmin < t < distance, a miss counting as ``distance``.

    Parameters are those of ``ambient_occlusion``. Returns (N,) float32.
    """
    t, _ = _cast(triangles, points, normals, -1.0, rays, distance, seed, offset, tmin, first)
    return np.where(t >= 0, t, distance).mean(axis=1).astype(np.float32)
