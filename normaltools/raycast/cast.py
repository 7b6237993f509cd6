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

__all__ = [
    "Hits",
    "cast",
    "occluded",
    "cast_camera",
    "CAMERA_TILE",
    "camera_parameters",
    "enqueue_cast_camera",
    "cast_options",
    "camera_options",
    "LISTED_SUPERSAMPLES",
    "program_variants",
]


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
            f"origins and directions must be (..., 3) arrays of one shape, not {origins.shape} and {directions.shape}"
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


def cast(
    bvh: BVH, origins, directions, *, tmin=0.0, tmax: float | np.ndarray = np.inf, backend=None, queue=None
) -> Hits:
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
    backend : {"auto", "opencl", "numpy"}, optional
        ``"opencl"`` traverses the BVH; ``"numpy"`` tests all triangles (small scenes only).
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    Hits
        Arrays shaped like the rays.
    """
    shape, origins, directions, tmin, tmax = _check_rays(origins, directions, tmin, tmax)

    def numpy():
        if len(origins) == 0:
            return np.zeros(0, np.float32), np.zeros(0, np.int32), np.zeros((0, 2), np.float32)
        return reference.cast_nearest(_original_triangles(bvh), origins, directions, tmin=tmin, tmax=tmax)

    t, triangle, barycentric = runtime.dispatch(
        backend,
        queue,
        numpy=numpy,
        opencl=lambda queue: _cast_opencl(queue, bvh, origins, directions, tmin, tmax) if len(origins) else numpy(),
    )
    return Hits(t.reshape(shape), triangle.reshape(shape), barycentric.reshape(*shape, 2))


def occluded(
    bvh: BVH, origins, directions, *, tmin=0.0, tmax: float | np.ndarray = np.inf, backend=None, queue=None
) -> np.ndarray:
    """Whether any triangle lies on each ray within ``tmin < t < tmax`` (shadow rays).

    Parameters are those of ``cast``. Returns a bool array shaped like the rays.
    """
    shape, origins, directions, tmin, tmax = _check_rays(origins, directions, tmin, tmax)

    def numpy():
        if len(origins) == 0:
            return np.zeros(shape, bool)
        t, _, _ = reference.cast_nearest(_original_triangles(bvh), origins, directions, tmin=tmin, tmax=tmax)
        return (t >= 0).reshape(shape)

    return runtime.dispatch(
        backend,
        queue,
        numpy=numpy,
        opencl=lambda queue: (
            _occluded_opencl(queue, bvh, origins, directions, tmin, tmax).reshape(shape) if len(origins) else numpy()
        ),
    )


def cast_camera(bvh: BVH, camera, *, supersample=1, backend=None, queue=None) -> Hits:
    """Nearest hits of a camera's primary rays, the rays generated where they are cast.

    The same hits as ``cast(bvh, *camera.rays(supersample))``: the OpenCL kernel computes each
    ray from the camera's parameters, bit for bit as ``Camera.rays`` does, so no ray array is
    made or transferred.

    Parameters
    ----------
    bvh : BVH
    camera : Camera
    supersample : int
        N: N×N samples per pixel (``Camera.rays``).
    backend : {"auto", "opencl", "numpy"}, optional
        As for ``cast``.
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    Hits
        Arrays shaped (H, W, N², ...), sample ``j·N + i`` of a pixel as in ``Camera.rays``.
    """
    from .camera import Camera

    if not isinstance(camera, Camera):
        raise UsageError(f"camera must be a raycast.Camera, not {type(camera).__name__}")
    n = _supersample(supersample)
    return runtime.dispatch(
        backend,
        queue,
        opencl=lambda queue: _cast_camera_opencl(queue, bvh, camera, n),
        numpy=lambda: cast(bvh, *camera.rays(n), backend="numpy"),
    )


def _cast_camera_opencl(queue, bvh, camera, n):
    import pyopencl as cl

    shape = (camera.height, camera.width, n * n)
    count = camera.height * camera.width * n * n
    t = np.empty(count, np.float32)
    triangle = np.empty(count, np.int32)
    barycentric = np.empty((count, 2), np.float32)
    out = [cl.Buffer(queue.context, cl.mem_flags.WRITE_ONLY, a.nbytes) for a in (t, triangle, barycentric)]
    keep = enqueue_cast_camera(queue, bvh, camera, n, *out)
    for host, buffer in zip((t, triangle, barycentric), out):
        cl.enqueue_copy(queue, host, buffer)
    queue.finish()
    del keep
    return Hits(t.reshape(shape), triangle.reshape(shape), barycentric.reshape(*shape, 2))


def _supersample(supersample):
    n = int(supersample)
    if n != supersample or n < 1:
        raise UsageError(f"supersample must be a whole number >= 1, not {supersample}")
    return n


#: Work-group shape of the camera cast (a tile of the sample grid; measured in
#: benchmarks/bench_render.py).
CAMERA_TILE = (8, 8)


def camera_parameters(camera) -> np.ndarray:
    """eye, forward, right, true_up and tan(fov/2) as 13 float64, the ``cast_camera`` kernel's."""
    import math

    forward, right, true_up = camera.basis()
    k = math.tan(math.radians(camera.fov) / 2)
    return np.array([*camera.eye, *forward, *right, *true_up, k], np.float64)


def enqueue_cast_camera(queue, bvh, camera, supersample, out_t, out_triangle, out_barycentric, *, tile=None):
    """Enqueue the camera cast into device buffers (t, triangle, barycentric), sample order of
    ``Camera.rays``; nothing is waited for. Returns what must stay alive until the queue finishes."""
    import pyopencl as cl

    n = int(supersample)
    nodes, blocks, ids = bvh.device_buffers(queue)
    parameters = camera_parameters(camera)
    if "cl_khr_fp64" not in queue.device.extensions:  # the kernel then computes the camera in float
        parameters = parameters.astype(np.float32)
    params = _device(queue, parameters)
    kernel = runtime.get_kernel(queue.context, "raycast", "cast_camera", camera_options(bvh.stack_size, n))
    kernel.set_args(
        nodes,
        blocks,
        ids,
        params,
        np.int32(camera.width),
        np.int32(camera.height),
        out_t,
        out_triangle,
        out_barycentric,
    )
    tile = tuple(tile or CAMERA_TILE)
    size = (_round_up(camera.width * n, tile[0]), _round_up(camera.height * n, tile[1]))
    cl.enqueue_nd_range_kernel(queue, kernel, size, tile)
    return params


def cast_options(stack_size: int) -> tuple[str, ...]:
    """The build options of ``kernels/raycast.cl``'s casts of rays for a BVH's stack size."""
    return runtime.build_options({"STACK_SIZE": stack_size})


def camera_options(stack_size: int, supersample: int) -> tuple[str, ...]:
    """The build options of ``kernels/raycast.cl``'s camera cast."""
    return runtime.build_options({"STACK_SIZE": stack_size, "SUPERSAMPLE": supersample})


#: The supersampling factors whose camera casts ``program_variants`` lists: the render command's
#: ``--supersample`` range (the library takes any N >= 1; a larger one builds its own program).
LISTED_SUPERSAMPLES = range(1, 17)


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant of ``kernels/raycast.cl`` the library builds: the LBVH hierarchy's
    (no options), the casts' for every stack size a tree can have (``bvh.stack_sizes``), and the
    camera cast's for those × ``LISTED_SUPERSAMPLES``."""
    from .bvh import stack_sizes

    return [
        ("raycast", ()),
        *[("raycast", cast_options(size)) for size in stack_sizes()],
        *[("raycast", camera_options(size, n)) for size in stack_sizes() for n in LISTED_SUPERSAMPLES],
    ]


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
    nodes, blocks, ids = bvh.device_buffers(queue)
    count = len(origins)
    in_place = runtime.zero_copy_device(queue)
    outputs = [
        runtime.host_buffer(queue, runtime.aligned_empty(shape, dtype), access="write", in_place=in_place)
        for shape, dtype in (((count,), np.float32), ((count,), np.int32), ((count, 2), np.float32))
    ]
    inputs = [runtime.host_buffer(queue, a, access="read", in_place=in_place) for a in (origins, directions, tmax)]
    kernel = runtime.get_kernel(queue.context, "raycast", "cast_nearest", cast_options(bvh.stack_size))
    kernel.set_args(
        nodes, blocks, ids, *(b for _, b in inputs), np.float32(tmin), np.int32(count), *(b for _, b in outputs)
    )
    _enqueue_rays(queue, kernel, count)
    runtime.fetch_outputs(queue, *zip(*outputs), in_place=in_place)
    t, triangle, barycentric = (host for host, _ in outputs)
    return t, triangle, barycentric


def _occluded_opencl(queue, bvh, origins, directions, tmin, tmax):
    nodes, blocks, _ = bvh.device_buffers(queue)
    count = len(origins)
    in_place = runtime.zero_copy_device(queue)
    result, out = runtime.host_buffer(
        queue, runtime.aligned_empty((count,), np.uint8), access="write", in_place=in_place
    )
    inputs = [runtime.host_buffer(queue, a, access="read", in_place=in_place) for a in (origins, directions, tmax)]
    kernel = runtime.get_kernel(queue.context, "raycast", "cast_any", cast_options(bvh.stack_size))
    kernel.set_args(nodes, blocks, *(b for _, b in inputs), np.float32(tmin), np.int32(count), out)
    _enqueue_rays(queue, kernel, count)
    runtime.fetch_outputs(queue, [result], [out], in_place=in_place)
    return result.astype(bool)


# Work-group size of the casts of given rays: consecutive rays (neighbouring pixels or texels, as
# the callers order them) share a group; the kernels run each work-item as scalar code.
_RAY_GROUP = 64


def _enqueue_rays(queue, kernel, count):
    import pyopencl as cl

    cl.enqueue_nd_range_kernel(queue, kernel, (_round_up(count, _RAY_GROUP),), (_RAY_GROUP,))


def _round_up(count, multiple=64):
    return (count + multiple - 1) // multiple * multiple
