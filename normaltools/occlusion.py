"""Ambient occlusion, bent normals and thickness of a surface, from rays cast against its ``BVH``.

At each point p with unit normal n, ``rays`` directions are drawn cosine-weighted about n (AO and
the bent normal) or about −n (thickness), and cast with the one ray caster (``normaltools.raycast``):

- **ao**: the fraction of the rays about n that travel ``distance`` without meeting a triangle
  (any-hit rays). The cosine weighting is in the directions' density (cos θ/π), so the fraction
  estimates (1/π)∫ V(ω) cos θ dω: 1 in the open, 0 where everything is within ``distance``.
- **bent**: the normalized mean of the unoccluded directions, object space; exactly n where every
  ray is occluded.
- **thickness**: the mean, over the rays about −n (into the mesh), of the nearest hit's distance,
  a miss counting as ``distance`` (the bakers' convention for subsurface masks).

Directions (the same in the kernel, ``kernels/occlusion.cl``, and the reference,
``normaltools/reference/occlusion.py``, each written from this formula): point i and ray j of R
take the Hammersley point (j/R, φ₂(j)) (φ₂ the base-2 radical inverse), rotated modulo 1 by the
point's Cranley–Patterson shift (r₁, r₂) = the top 24 bits of two PCG hashes (Jarzynski and Olano
2020) of ``pcg(pcg(seed) + i)``; then u₁ → ρ = √u₁, u₂ → φ = 2πu₂, d = (ρ cos φ, ρ sin φ, √(1 − u₁))
in Duff et al.'s (2017) orthonormal basis about n, which is finite for every unit n (n = (0, 0, −1)
included). The set is stratified in cos²θ (one ray per 1/R band), low-discrepancy in both
coordinates, different at every point, and fixed by ``seed``: a bake reproduces bit for bit on
one device. The kernel makes the directions itself; no rays × points array exists on the host.

Offset (self-intersection): the origin is p + ``offset``·n (p − ``offset``·n for thickness) and a
hit counts for tmin < t < ``distance`` with tmin = offset/16. The default offset is
``OFFSET_FRACTION`` (10⁻⁵) of the BVH's bounding-box diagonal: about 170 float32 ulps of the
largest coordinate of a mesh centred on its box, so the rounding of a hit point (a few ulps) never
leaves the origin on the wrong side of its own triangle, and 100 times below a texel of a 2048²
bake of the whole box, so contact shadows in creases are kept. tmin drops hits closer than 1/16 of
the offset (an origin that rounding left on a coincident or overlapping sheet); it lets a ray
through its own plane only where n leans more than acos(1/16) ≈ 86.4° from the face.

The work is cast in batches of about ``BATCH`` rays, ``progress(done, total)`` (points) after each.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from . import runtime
from .errors import InvalidDataError, UsageError
from .reference import occlusion as reference

__all__ = [
    "Occlusion",
    "ambient_occlusion",
    "thickness",
    "default_distance",
    "default_offset",
    "DISTANCE_FRACTION",
    "OFFSET_FRACTION",
    "TMIN_FRACTION",
    "DEFAULT_RAYS",
    "MAX_RAYS",
    "BATCH",
    "program_variants",
]

#: ``default_distance``: this fraction of the bounding-box diagonal of the high mesh.
DISTANCE_FRACTION = 0.1
#: ``default_offset``: this fraction of the BVH's bounding-box diagonal (module docstring).
OFFSET_FRACTION = 1e-5
#: tmin as a fraction of the offset (module docstring).
TMIN_FRACTION = 1 / 16
#: Rays per point when none is given.
DEFAULT_RAYS = 64
#: Most rays per point: the radical inverse φ₂(j) is exact in float32 for j < 2²⁴.
MAX_RAYS = 1 << 24
#: Rays cast per batch (``progress`` is called after each; a batch holds BATCH // rays points).
BATCH = 1 << 20


class Occlusion(NamedTuple):
    """Ambient occlusion and bent normals of N points."""

    #: (N,) float32 in [0, 1]: the cosine-weighted fraction of hemisphere rays about the normal
    #: that reach ``distance`` unoccluded.
    ao: np.ndarray
    #: (N, 3) float32 unit, object space: the normalized mean of the unoccluded ray directions;
    #: exactly the normal where every ray is occluded.
    bent: np.ndarray


def _diagonal(lower, upper) -> float:
    return float(np.linalg.norm(np.asarray(upper, np.float64) - np.asarray(lower, np.float64)))


def default_distance(positions) -> float:
    """The default AO and thickness distance: ``DISTANCE_FRACTION`` (0.1) of the diagonal of the
    axis-aligned bounding box of ``positions`` (the high mesh's vertices).

    Parameters
    ----------
    positions : (V, 3) array_like

    Returns
    -------
    float
        A positive distance; ``InvalidDataError`` for no, non-finite or coincident positions.
    """
    positions = np.asarray(positions, np.float64)
    if positions.ndim != 2 or positions.shape[1] != 3 or len(positions) == 0:
        raise InvalidDataError(f"positions must be a non-empty (V, 3) array, not {positions.shape}")
    if not np.isfinite(positions).all():
        raise InvalidDataError("positions must be finite")
    diagonal = _diagonal(positions.min(axis=0), positions.max(axis=0))
    if not diagonal > 0:
        raise InvalidDataError("the positions span no box (all coincide): give the distance")
    return DISTANCE_FRACTION * diagonal


def default_offset(bvh) -> float:
    """The default self-intersection offset: ``OFFSET_FRACTION`` (10⁻⁵) of the diagonal of the
    BVH's bounding box (module docstring says why).

    Parameters
    ----------
    bvh : BVH

    Returns
    -------
    float
    """
    vertices = bvh.triangles.reshape(-1, 3)
    if len(vertices) == 0:
        return 0.0
    return OFFSET_FRACTION * _diagonal(vertices.min(axis=0), vertices.max(axis=0))


def _whole_number(value, name, low, high):
    try:
        number = int(value)
    except (TypeError, ValueError, OverflowError):
        raise UsageError(f"{name} must be a whole number, not {value!r}") from None
    if number != value or not low <= number <= high:
        raise UsageError(f"{name} must be a whole number from {low} to {high}, not {value!r}")
    return number


def _check(bvh, points, normals, rays, distance, seed, offset):
    from .raycast import BVH

    if not isinstance(bvh, BVH):
        raise UsageError(f"bvh must be a raycast.BVH (raycast.build), not {type(bvh).__name__}")
    points = np.asarray(points, np.float32)
    normals = np.asarray(normals, np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or normals.shape != points.shape:
        raise UsageError(
            f"points and normals must be (N, 3) arrays of one shape, not {points.shape} and {normals.shape}"
        )
    if not np.isfinite(points).all():
        raise InvalidDataError(f"points must be finite ({np.count_nonzero(~np.isfinite(points).all(axis=1))} are not)")
    if not np.isfinite(normals).all():
        raise InvalidDataError(
            f"normals must be finite ({np.count_nonzero(~np.isfinite(normals).all(axis=1))} are not)"
        )
    length = np.linalg.norm(normals, axis=1)
    if (length == 0).any():
        first = int(np.flatnonzero(length == 0)[0])
        raise InvalidDataError(
            f"{np.count_nonzero(length == 0)} normals have zero length (the first is point {first}): no hemisphere"
        )
    unit = np.ascontiguousarray((normals / length[:, None]).astype(np.float32))
    rays = _whole_number(rays, "rays", 1, MAX_RAYS)
    seed = _whole_number(seed, "seed", 0, 2**32 - 1)
    try:
        distance = float(distance)
    except (TypeError, ValueError):
        raise UsageError(f"distance must be a number, not {distance!r}") from None
    if not (math.isfinite(distance) and distance > 0):
        raise UsageError(f"distance must be finite and > 0, not {distance}")
    if offset is None:
        offset = default_offset(bvh)
    else:
        try:
            offset = float(offset)
        except (TypeError, ValueError):
            raise UsageError(f"offset must be a number, not {offset!r}") from None
        if not (math.isfinite(offset) and offset >= 0):
            raise UsageError(f"offset must be finite and >= 0, not {offset}")
    return np.ascontiguousarray(points), unit, rays, distance, seed, offset, offset * TMIN_FRACTION


def _in_batches(count, rays, progress, work):
    """``work(begin, end)`` over batches of about ``BATCH`` rays, ``progress`` after each."""
    step = max(1, BATCH // rays)
    for begin in range(0, count, step):
        end = min(count, begin + step)
        work(begin, end)
        if progress is not None:
            progress(end, count)


def ambient_occlusion(
    bvh,
    points,
    normals,
    *,
    rays=DEFAULT_RAYS,
    distance,
    seed=0,
    offset=None,
    progress: Callable[[int, int], object] | None = None,
    backend=None,
    queue=None,
) -> Occlusion:
    """Ambient occlusion and bent normals at points of a surface (module docstring).

    Parameters
    ----------
    bvh : BVH
        The occluding mesh, ``raycast.build(positions, indices)``.
    points : (N, 3) array_like
        Points on the surface (hit points); computed in float32.
    normals : (N, 3) array_like
        Their normals (made unit length here; zero length or non-finite: ``InvalidDataError``).
    rays : int
        Rays per point, 1 to ``MAX_RAYS``.
    distance : float
        Length of the rays (> 0); ``default_distance(positions)`` is the bake's default.
    seed : int
        0 to 2³² − 1: chooses the directions' rotations (the same seed, the same result).
    offset : float, optional
        The origin's push along the normal (>= 0); default ``default_offset(bvh)``.
    progress : callable, optional
        ``progress(done, total)`` (points) after each batch.
    backend : {"auto", "opencl", "numpy"}, optional
        ``"numpy"`` tests every ray against every triangle (small meshes only).
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    Occlusion
        ``ao`` (N,) float32 in [0, 1] and ``bent`` (N, 3) float32 unit.
    """
    points, normals, rays, distance, seed, offset, tmin = _check(bvh, points, normals, rays, distance, seed, offset)
    count = len(points)
    ao = np.ones(count, np.float32)
    bent = normals.copy()
    if count == 0:
        return Occlusion(ao, bent)

    def numpy():
        triangles = bvh.triangles.reshape(-1, 3, 3)

        def work(begin, end):
            ao[begin:end], bent[begin:end] = reference.ambient_occlusion(
                triangles, points[begin:end], normals[begin:end], rays=rays, distance=distance,
                seed=seed, offset=offset, tmin=tmin, first=begin,
            )  # fmt: skip

        _in_batches(count, rays, progress, work)

    def opencl(queue):
        kernel = runtime.get_kernel(queue.context, "occlusion", "ambient_occlusion", _options(bvh))

        def work(begin, end):
            ao[begin:end], bent[begin:end] = _run(
                queue, kernel, bvh, points[begin:end], normals[begin:end], begin, rays, seed, distance,
                offset, tmin, outputs=(((end - begin,), np.float32), ((end - begin, 3), np.float32)),
            )  # fmt: skip

        _in_batches(count, rays, progress, work)

    runtime.dispatch(backend, queue, numpy=numpy, opencl=opencl)
    return Occlusion(ao, bent)


def thickness(
    bvh,
    points,
    normals,
    *,
    rays=DEFAULT_RAYS,
    distance,
    seed=0,
    offset=None,
    progress: Callable[[int, int], object] | None = None,
    backend=None,
    queue=None,
) -> np.ndarray:
    """Thickness at points of a surface: the mean distance to the nearest hit of rays drawn
    cosine-weighted about −n (into the mesh), a miss counting as ``distance``.

    Parameters are those of ``ambient_occlusion``; the origin is pushed by ``offset`` along −n.

    Returns
    -------
    (N,) float32 ndarray
        In (0, ``distance``]: ``distance`` where no ray meets anything (an open sheet seen from
        behind nothing, a miss everywhere).
    """
    points, normals, rays, distance, seed, offset, tmin = _check(bvh, points, normals, rays, distance, seed, offset)
    count = len(points)
    result = np.full(count, distance, np.float32)
    if count == 0:
        return result

    def numpy():
        triangles = bvh.triangles.reshape(-1, 3, 3)

        def work(begin, end):
            result[begin:end] = reference.thickness(
                triangles, points[begin:end], normals[begin:end], rays=rays, distance=distance,
                seed=seed, offset=offset, tmin=tmin, first=begin,
            )  # fmt: skip

        _in_batches(count, rays, progress, work)

    def opencl(queue):
        kernel = runtime.get_kernel(queue.context, "occlusion", "thickness", _options(bvh))

        def work(begin, end):
            (result[begin:end],) = _run(
                queue, kernel, bvh, points[begin:end], normals[begin:end], begin, rays, seed, distance,
                offset, tmin, outputs=(((end - begin,), np.float32),),
            )  # fmt: skip

        _in_batches(count, rays, progress, work)

    runtime.dispatch(backend, queue, numpy=numpy, opencl=opencl)
    return result


def _options(bvh) -> tuple[str, ...]:
    from .raycast.cast import cast_options

    return cast_options(bvh.stack_size)


# Work-group size: 64 consecutive points (neighbouring texels, as the bake orders them) share a
# group, as the ray casts' groups (raycast/cast.py); each work-item runs as scalar code.
_POINT_GROUP = 64


def _run(queue, kernel, bvh, points, normals, first, rays, seed, distance, offset, tmin, *, outputs):
    import pyopencl as cl

    nodes, blocks, _ = bvh.device_buffers(queue)
    count = len(points)
    in_place = runtime.zero_copy_device(queue)
    inputs = [runtime.host_buffer(queue, a, access="read", in_place=in_place) for a in (points, normals)]
    results = [
        runtime.host_buffer(queue, runtime.aligned_empty(shape, dtype), access="write", in_place=in_place)
        for shape, dtype in outputs
    ]
    kernel.set_args(
        nodes,
        blocks,
        *(buffer for _, buffer in inputs),
        np.int32(count),
        np.uint32(first % 2**32),
        np.int32(rays),
        np.uint32(seed),
        np.float32(distance),
        np.float32(offset),
        np.float32(tmin),
        *(buffer for _, buffer in results),
    )
    size = (count + _POINT_GROUP - 1) // _POINT_GROUP * _POINT_GROUP
    cl.enqueue_nd_range_kernel(queue, kernel, (size,), (_POINT_GROUP,))
    runtime.fetch_outputs(queue, *zip(*results), in_place=in_place)
    del inputs
    return [host for host, _ in results]


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """The program variants of ``kernels/occlusion.cl``: one per stack size a tree can have
    (``raycast.bvh.stack_sizes``)."""
    from .raycast.bvh import stack_sizes
    from .raycast.cast import cast_options

    return [("occlusion", cast_options(size)) for size in stack_sizes()]
