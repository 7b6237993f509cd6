"""Casting rays against a ``BVH``: nearest hit and any hit, on OpenCL or the NumPy reference.

The OpenCL path walks the tree (``kernels/raycast.cl``); the NumPy path tests every ray against
every triangle (``normaltools.reference.raycast``), which is exact and slow: use it on small scenes.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .. import runtime
from ..errors import InvalidDataError, UsageError
from ..reference import raycast as reference
from .bvh import BVH


class Hits(NamedTuple):
    """Nearest hits of a batch of rays; misses have ``triangle = -1``, ``t = -1``, barycentrics 0."""

    #: (R,) float32 ray parameter of the hit (the point is origin + t·direction).
    t: np.ndarray
    #: (R,) int32 index of the triangle hit, in the caller's ``indices``.
    triangle: np.ndarray
    #: (R, 2) float32 (b1, b2): the point is (1 − b1 − b2)·v0 + b1·v1 + b2·v2.
    barycentric: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        """(R,) bool: which rays hit something."""
        return self.triangle >= 0


def _check_rays(origins, directions, tmin, tmax):
    origins = np.asarray(origins, dtype=np.float32)
    directions = np.asarray(directions, dtype=np.float32)
    if origins.shape != directions.shape or origins.ndim < 1 or origins.shape[-1] != 3:
        raise UsageError(
            f"origins and directions must be (..., 3) arrays of one shape, not {origins.shape} "
            f"and {directions.shape}"
        )
    shape = origins.shape[:-1]
    origins = np.ascontiguousarray(origins.reshape(-1, 3))
    directions = np.ascontiguousarray(directions.reshape(-1, 3))
    if not (np.isfinite(origins).all() and np.isfinite(directions).all()):
        raise InvalidDataError("ray origins and directions must be finite")
    tmin = float(tmin)
    if not np.isfinite(tmin) or tmin < 0:
        raise UsageError(f"tmin must be finite and >= 0, not {tmin}")
    tmax = np.broadcast_to(np.asarray(tmax, dtype=np.float32), shape).reshape(-1)
    if np.isnan(tmax).any():
        raise InvalidDataError("tmax must not be NaN")
    return shape, origins, directions, tmin, np.ascontiguousarray(tmax)


def cast(bvh: BVH, origins, directions, *, tmin=0.0, tmax=np.inf, backend=None, queue=None) -> Hits:
    """Nearest hit of each ray ``origin + t·direction``, ``tmin < t < tmax``.

    Parameters
    ----------
    bvh : BVH
        From ``build``.
    origins, directions : (..., 3) array_like
        Ray starts and directions (any length, not zero); computed in float32.
    tmin : float
        Smallest accepted t (an offset for secondary rays).
    tmax : float or (...) array_like
        Largest accepted t (default: unbounded).
    backend, queue
        ``"opencl"`` traverses the BVH; ``"numpy"`` tests all triangles (small scenes only).

    Returns
    -------
    Hits
        Arrays shaped like the rays.
    """
    shape, origins, directions, tmin, tmax = _check_rays(origins, directions, tmin, tmax)
    backend, queue = runtime.resolve_backend(backend, queue)
    if len(origins) == 0:
        t, triangle, barycentric = (np.zeros(0, np.float32), np.zeros(0, np.int32),
                                    np.zeros((0, 2), np.float32))
    elif backend == "numpy":
        t, triangle, barycentric = reference.cast_nearest(
            _original_triangles(bvh), origins, directions, tmin=tmin, tmax=tmax
        )
    else:
        t, triangle, barycentric = _cast_opencl(queue, bvh, origins, directions, tmin, tmax)
    return Hits(t.reshape(shape), triangle.reshape(shape), barycentric.reshape(*shape, 2))


def occluded(bvh: BVH, origins, directions, *, tmin=0.0, tmax=np.inf, backend=None, queue=None) -> np.ndarray:
    """Whether any triangle lies on each ray within ``tmin < t < tmax`` (shadow rays).

    Parameters are those of ``cast``. Returns a bool array shaped like the rays.
    """
    shape, origins, directions, tmin, tmax = _check_rays(origins, directions, tmin, tmax)
    backend, queue = runtime.resolve_backend(backend, queue)
    if len(origins) == 0:
        return np.zeros(shape, bool)
    if backend == "numpy":
        t, _, _ = reference.cast_nearest(_original_triangles(bvh), origins, directions, tmin=tmin, tmax=tmax)
        return (t >= 0).reshape(shape)
    return _occluded_opencl(queue, bvh, origins, directions, tmin, tmax).reshape(shape)


def _original_triangles(bvh: BVH) -> np.ndarray:
    """(F, 3, 3) vertices in the caller's triangle order."""
    triangles = np.empty_like(bvh.triangles)
    triangles[bvh.triangle_ids] = bvh.triangles
    return triangles.reshape(-1, 3, 3)


def _device(queue, array):
    import pyopencl as cl

    flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
    return cl.Buffer(queue.context, flags, hostbuf=array)


def _cast_opencl(queue, bvh, origins, directions, tmin, tmax):
    import pyopencl as cl

    nodes, vertices, ids = bvh.device_buffers(queue)
    count = len(origins)
    t = np.empty(count, np.float32)
    triangle = np.empty(count, np.int32)
    barycentric = np.empty((count, 2), np.float32)
    flags = cl.mem_flags.WRITE_ONLY
    out = [cl.Buffer(queue.context, flags, a.nbytes) for a in (t, triangle, barycentric)]
    kernel = runtime.get_kernel(queue.context, "raycast", "cast_nearest",
                                runtime.build_options({"STACK_SIZE": bvh.stack_size}))
    inputs = [_device(queue, a) for a in (origins, directions, tmax)]  # alive until finish()
    kernel.set_args(nodes, vertices, ids, *inputs, np.float32(tmin), np.int32(count), *out)
    cl.enqueue_nd_range_kernel(queue, kernel, (_round_up(count),), None)
    for host, buffer in zip((t, triangle, barycentric), out):
        cl.enqueue_copy(queue, host, buffer)
    queue.finish()
    return t, triangle, barycentric


def _occluded_opencl(queue, bvh, origins, directions, tmin, tmax):
    import pyopencl as cl

    nodes, vertices, _ = bvh.device_buffers(queue)
    count = len(origins)
    result = np.empty(count, np.uint8)
    out = cl.Buffer(queue.context, cl.mem_flags.WRITE_ONLY, result.nbytes)
    kernel = runtime.get_kernel(queue.context, "raycast", "cast_any",
                                runtime.build_options({"STACK_SIZE": bvh.stack_size}))
    inputs = [_device(queue, a) for a in (origins, directions, tmax)]  # alive until finish()
    kernel.set_args(nodes, vertices, *inputs, np.float32(tmin), np.int32(count), out)
    cl.enqueue_nd_range_kernel(queue, kernel, (_round_up(count),), None)
    cl.enqueue_copy(queue, result, out)
    queue.finish()
    return result.astype(bool)


def _round_up(count, multiple=64):
    return (count + multiple - 1) // multiple * multiple
