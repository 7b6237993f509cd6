"""The analytic torus: surface points and tangent frames, tessellation to a tolerance, measured error.

``P(s,t) = ((M + N cos 2πt) cos 2πs, (M + N cos 2πt) sin 2πs, N sin 2πt)`` with s, t in turns,
M the distance from the centre of the hole to the centre of the tube and N the tube radius. The
frame is ``T = P_s/|P_s|``, ``B = N × T = P_t/|P_t|``, right-handed. Only ring tori (M > N > 0)
are accepted: the horn torus (M = N) has P_s = 0 on its inner circle, where no tangent exists, and
the spindle torus (M < N) intersects itself and its normal flips there; both raise ``UsageError``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import numpy as np

from . import runtime
from .errors import InvalidDataError, UsageError
from .frames import Mesh
from .reference import torus as reference
from .runtime import aligned_empty, fetch_outputs, zero_copy_device
from .torus_distance import distance_to_torus

__all__ = [
    "MAX_VERTICES",
    "MIN_SEGMENTS",
    "TorusSurface",
    "check_torus_radii",
    "torus_surface",
    "surface_options",
    "grid_options",
    "program_variants",
    "torus_segments_for_tolerance",
    "TorusMesh",
    "torus_grid_indices",
    "tessellate_torus",
    "TorusMeshError",
    "measure_torus_error",
]

#: The most vertices ``tessellate_torus`` builds: ≈ 8 GB of mesh (float32 attributes 48 B, int32
#: indices 24 B and parameters 8 B per vertex); the ``torus`` command peaks at ≈ 110-120 B per
#: vertex above its baseline whatever the format (benchmarks/bench_torus_memory.py), ≈ 12 GB here.
MAX_VERTICES = 100_000_000
#: Fewest segments around either direction.
MIN_SEGMENTS = 3
#: Surface points evaluated per call while tessellating (bounds the temporaries).
_SURFACE_BLOCK_POINTS = 1 << 18
#: Per kernel real type, the turns below which ``kernels/torus.cl`` rounds 4x to quarter turns with
#: its rounding constant (SHIFT_LIMIT there); parameters this large need its TORUS_LARGE_TURNS build.
_FAST_TURNS = {np.dtype(np.float32): 2.0**20, np.dtype(np.float64): 2.0**49}


class TorusSurface(NamedTuple):
    """Per-point torus geometry; every field is a ``(..., 3)`` array."""

    position: np.ndarray
    partial_s: np.ndarray
    partial_t: np.ndarray
    normal: np.ndarray
    tangent: np.ndarray
    bitangent: np.ndarray


def check_torus_radii(major, minor) -> tuple[float, float]:
    """The radii as floats, or ``UsageError`` unless they describe a ring torus (M > N > 0)."""
    try:
        major, minor = float(major), float(minor)
    except (TypeError, ValueError):
        raise UsageError(f"torus radii must be numbers, not {major!r} and {minor!r}") from None
    if not (math.isfinite(major) and math.isfinite(minor)) or minor <= 0:
        raise UsageError(f"torus radii must be finite with minor radius N > 0 (got M={major:g}, N={minor:g})")
    if major <= minor:
        if major == minor:
            why = "a horn torus (M = N): P_s = 0 on its inner circle, where no tangent frame exists"
        else:
            why = "a spindle torus (M < N): it intersects itself and its normal flips"
        raise UsageError(f"major radius M={major:g} must exceed minor radius N={minor:g}; this is {why}; choose M > N")
    return major, minor


def _check_radii_range(major, minor, dtype) -> None:
    """``UsageError`` unless ``dtype`` holds the torus: positions and partials (up to
    2π(M + N)) finite, N a normal number with room below it, and N not lost against M."""
    info = np.finfo(dtype)
    name = np.dtype(dtype).name
    if 8 * math.pi * (major + minor) > float(info.max):
        raise UsageError(
            f"torus radii M={major:g}, N={minor:g} overflow {name} (its largest value is "
            f"{float(info.max):.3g}); scale the torus down" + (" or use float64" if name == "float32" else "")
        )
    if minor < float(info.tiny) / float(info.eps) or minor < 4 * float(info.eps) * major:
        raise UsageError(
            f"the tube radius N={minor:g} is below what {name} resolves at M={major:g}; "
            "scale the torus up or choose a larger N" + (" (or use float64)" if name == "float32" else "")
        )


def torus_surface(s, t, *, major, minor, backend=None, queue=None) -> TorusSurface:
    """Position, partial derivatives, normal and tangent frame of the torus at (s, t).

    Parameters
    ----------
    s, t : (...) array_like
        Parameters in turns, broadcast together; [0, 1] covers the torus once.
    major, minor : float
        Radii M and N, M > N > 0.
    backend : {None, "auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    TorusSurface
        ``position``, ``partial_s``, ``partial_t``, ``normal``, ``tangent``, ``bitangent``, each
        ``(..., 3)``; float64 for float64 (or integer) parameters, float32 otherwise.

    Notes
    -----
    ``P_s = 2π(M + N cos 2πt)(−sin 2πs, cos 2πs, 0)``,
    ``P_t = 2πN(−sin 2πt cos 2πs, −sin 2πt sin 2πs, cos 2πt)``,
    ``N = (cos 2πs cos 2πt, sin 2πs cos 2πt, sin 2πt)``, ``T = P_s/|P_s|``, ``B = N × T``.
    Quarter turns are exact (t = 1/4 gives N = (0, 0, 1) bit for bit) and s = 1 repeats s = 0.
    """
    major, minor = check_torus_radii(major, minor)
    s, t = np.asarray(s), np.asarray(t)
    dtype = np.result_type(s.dtype, t.dtype, np.float32)
    if dtype != np.float32:
        dtype = np.dtype(np.float64)
    _check_radii_range(major, minor, dtype)
    s, t = np.broadcast_arrays(s.astype(dtype, copy=False), t.astype(dtype, copy=False))
    # The extent checks finiteness (min and max propagate NaN) and tells the kernel its range.
    largest = np.maximum(-np.minimum(s.min(), t.min()), np.maximum(s.max(), t.max())) if s.size else 0.0
    if not np.isfinite(largest):
        raise InvalidDataError("torus parameters s and t must be finite")
    return runtime.dispatch(
        backend,
        queue,
        numpy=lambda: TorusSurface(*reference.torus_surface(s, t, major=major, minor=minor)),
        opencl=lambda queue: _torus_surface_opencl(queue, s, t, major, minor, largest_turns=float(largest)),
    )


def surface_options(device, dtype, *, large_turns: bool) -> tuple[str, ...]:
    """The build options of ``kernels/torus.cl``'s surface on ``device`` for ``dtype``, with the
    reduction of large turns or without."""
    defines, _ = runtime.device_real_type(device, dtype)
    if large_turns:
        defines["TORUS_LARGE_TURNS"] = None
    return runtime.build_options(defines)


def grid_options(device, dtype) -> tuple[str, ...]:
    """The build options of ``kernels/torus.cl``'s grid on ``device`` for ``dtype``."""
    return runtime.build_options(runtime.device_real_type(device, dtype)[0])


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant this module can build: float32 and float64, with the reduction of
    large turns or without (the grid's are the surface's without it)."""
    variants = []
    for dtype in (np.float32, np.float64):
        variants += [
            grid_options(device, dtype),
            surface_options(device, dtype, large_turns=False),
            surface_options(device, dtype, large_turns=True),
        ]
    return [("torus", options) for options in dict.fromkeys(variants)]


def _torus_surface_opencl(queue, s, t, major, minor, *, largest_turns) -> TorusSurface:
    """One launch of ``kernels/torus.cl``. On a CPU device (``zero_copy_device``) the kernel
    reads s and t and writes the six page-aligned outputs in place (``USE_HOST_PTR``): no
    transfer and no staging copy; elsewhere one copy each way. ``largest_turns`` (the largest
    |s| or |t|) past ``_FAST_TURNS`` builds the kernel that also reduces such turns."""
    shape = s.shape
    _, real = runtime.real_type(queue, s.dtype)
    options = surface_options(queue.device, s.dtype, large_turns=largest_turns >= _FAST_TURNS[real])
    count = s.size
    in_place = zero_copy_device(queue)
    outputs = [aligned_empty(shape + (3,), real) for _ in TorusSurface._fields]
    if count == 0:
        return TorusSurface(*outputs)
    kernel = runtime.get_kernel(queue.context, "torus", "torus_surface", options)
    inputs, input_buffers = zip(
        *(
            runtime.host_buffer(queue, np.ascontiguousarray(x, real).ravel(), access="read", in_place=in_place)
            for x in (s, t)
        )
    )
    output_buffers = [runtime.host_buffer(queue, x, access="write", in_place=in_place)[1] for x in outputs]
    groups = -(-count // 4)  # four points per work-item
    kernel(
        queue, (groups,), None, *input_buffers, real.type(major), real.type(minor), np.uint32(count), *output_buffers
    )
    fetch_outputs(queue, outputs, output_buffers, in_place=in_place)
    # float64 on a device without cl_khr_fp64 computed in float: converted back here.
    return TorusSurface(*(x.astype(s.dtype, copy=False) for x in outputs))


def torus_segments_for_tolerance(major, minor, tolerance) -> tuple[int, int]:
    """The fewest segments (around the ring, around the tube) keeping a grid within ``tolerance``.

    Each direction gets half the budget: a chord of a circle of radius r spanning 1/n of it sags
    ``r (1 − cos(π/n))`` below the arc, so ``n = ceil(π / acos(1 − (ε/2)/r))`` with r = M + N
    around the ring (the outer equator sags most) and r = N around the tube. Inside a quad the two
    sags add up, to ≈ ε at most. Never fewer than ``MIN_SEGMENTS``.

    Parameters
    ----------
    major, minor : float
        Radii M (centre to tube centre) and N (tube).
    tolerance : float
        Largest distance ε of the grid from the surface.

    Returns
    -------
    (int, int)
        Segments around the ring and around the tube.
    """
    major, minor = check_torus_radii(major, minor)
    try:
        tolerance = float(tolerance)
    except (TypeError, ValueError):
        raise UsageError(f"tolerance must be a number, not {tolerance!r}") from None
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise UsageError(f"tolerance must be a positive distance, not {tolerance:g}")

    def segments(radius):
        sag = 0.5 * tolerance / radius  # the largest 1 − cos(π/n) allowed
        if sag >= 1 - math.cos(math.pi / MIN_SEGMENTS):
            return MIN_SEGMENTS
        # 1 − cos θ = 2 sin²(θ/2), so θ = 2 asin(√(sag/2)) without the cancellation of
        # acos(1 − sag), which is acos(1.0) = 0 once sag is below float64's resolution.
        angle = 2 * math.asin(math.sqrt(sag / 2))
        count = math.pi / angle if angle > 0 else math.inf
        if not count < MAX_VERTICES:
            raise UsageError(
                f"tolerance {tolerance:g} is too small for radius {radius:g}: it needs more than "
                f"{MAX_VERTICES:,} segments (more than {MAX_VERTICES:,} vertices); "
                "use a larger tolerance"
            )
        # Guard ceil against a quotient that lands a rounding error above an integer.
        return max(MIN_SEGMENTS, math.ceil(count * (1 - 1e-12)))

    return segments(major + minor), segments(minor)


@dataclasses.dataclass(frozen=True, eq=False, kw_only=True)
class TorusMesh(Mesh):
    """A tessellated torus: a ``Mesh`` plus the grid it came from.

    Vertex ``j·(n_s + 1) + i`` sits at (s, t) = (i/n_s, j/n_t), i = 0..n_s, j = 0..n_t: the seam
    vertices i = n_s and j = n_t duplicate i = 0 and j = 0 with bit-identical positions, normals
    and tangents, so uv can run 0..a and 0..b.

    Attributes
    ----------
    major, minor : float
    segments : (int, int)
        (n_s, n_t), around the ring and around the tube.
    uv_scale : (float, float)
        (a, b): uv = (a·s, b·t); the tangent handedness is w = sign(a·b).
    parameters : (V, 2) ndarray
        (s, t) of each vertex, s = i/n_s and t = j/n_t (1 on the seam, not wrapped to 0).
    """

    major: float
    minor: float
    segments: tuple[int, int]
    uv_scale: tuple[float, float]
    parameters: np.ndarray

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(n_t + 1, n_s + 1): vertex rows of constant t, columns of constant s."""
        return self.segments[1] + 1, self.segments[0] + 1

    @property
    def weld(self) -> np.ndarray:
        """(V,) int: for each vertex the index of the vertex it duplicates (itself off the seam)."""
        n_s, n_t = self.segments
        j, i = np.indices(self.grid_shape)
        return ((j % n_t) * (n_s + 1) + (i % n_s)).ravel().astype(np.int32)

    @property
    def seam(self) -> np.ndarray:
        """(V,) bool: vertices on the seam circles s = 0 (= 1) or t = 0 (= 1)."""
        n_s, n_t = self.segments
        j, i = np.indices(self.grid_shape)
        return ((i % n_s == 0) | (j % n_t == 0)).ravel()


def _check_segments(segments) -> tuple[int, int]:
    try:
        n_s, n_t = (int(n) for n in segments)
        if any(n != float(value) for n, value in zip((n_s, n_t), segments)):
            raise ValueError
    except (TypeError, ValueError):
        raise UsageError(f"segments must be two whole numbers (n_s, n_t), not {segments!r}") from None
    if min(n_s, n_t) < MIN_SEGMENTS:
        raise UsageError(f"segments must be at least {MIN_SEGMENTS} each way, not ({n_s}, {n_t})")
    if (n_s + 1) * (n_t + 1) > MAX_VERTICES:
        raise UsageError(
            f"segments ({n_s}, {n_t}) make {(n_s + 1) * (n_t + 1):,} vertices, more than "
            f"{MAX_VERTICES:,}; use fewer segments or a larger tolerance"
        )
    return n_s, n_t


def _check_uv_scale(uv_scale, dtype) -> tuple[float, float]:
    try:
        a, b = (float(value) for value in uv_scale)
    except (TypeError, ValueError):
        raise UsageError(f"uv_scale must be two numbers (a, b), not {uv_scale!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)) or a == 0 or b == 0:
        raise UsageError(f"uv_scale must be two finite non-zero numbers, not ({a:g}, {b:g})")
    info = np.finfo(dtype)
    if max(abs(a), abs(b)) > float(info.max) or min(abs(a), abs(b)) < float(info.tiny):
        raise UsageError(
            f"uv_scale ({a:g}, {b:g}) is outside the range {np.dtype(dtype).name} uv can "
            f"hold ({float(info.tiny):.3g} to {float(info.max):.3g} in magnitude)"
        )
    return a, b


def _check_tolerance_resolvable(tolerance, major, minor, dtype) -> None:
    """A tolerance finer than the rounding of ``dtype`` positions cannot be met."""
    rounding = 2 * float(np.finfo(dtype).eps) * (major + minor)
    if tolerance < rounding:
        raise UsageError(
            f"tolerance {tolerance:g} is finer than {np.dtype(dtype).name} positions resolve on a torus "
            f"of radius {major + minor:g} (rounding up to {rounding:.3g}); use a larger tolerance"
            + (" or float64" if np.dtype(dtype) == np.float32 else "")
        )


def torus_grid_indices(segments) -> np.ndarray:
    """(2·n_s·n_t, 3) int32 triangles of the (n_t + 1) × (n_s + 1) vertex grid, outward-facing.

    Quad (i, j) with corners v00 = (i, j), v10 = (i+1, j), v01 = (i, j+1), v11 = (i+1, j+1)
    becomes (v00, v10, v11) and (v00, v11, v01): counter-clockwise around N = P_s × P_t.
    """
    n_s, n_t = segments
    width = n_s + 1
    # Filled in int32 column by column: no int64 or stacked temporaries (≈ 30 B per quad).
    v00 = (np.arange(n_t, dtype=np.int32)[:, None] * np.int32(width) + np.arange(n_s, dtype=np.int32)).ravel()
    triangles = np.empty((n_t * n_s, 2, 3), np.int32)
    triangles[:, :, 0] = v00[:, None]
    triangles[:, 0, 1] = v00 + 1
    triangles[:, 0, 2] = triangles[:, 1, 1] = v00 + (width + 1)
    triangles[:, 1, 2] = v00 + width
    return triangles.reshape(-1, 3)


def _torus_grid_host(major, minor, n_s, n_t, a, b, dtype, backend, queue):
    """Positions, normals and tangents of the grid through ``torus_surface``: the n_t × n_s
    distinct points only, in blocks of rows (so that the surface's temporaries stay a few tens of
    MB), then copied onto the seam duplicates."""
    rows, columns = n_t + 1, n_s + 1
    positions = np.empty((rows, columns, 3), dtype)
    normals = np.empty((rows, columns, 3), dtype)
    tangents = np.empty((rows, columns, 4), dtype)
    s_primary = (np.arange(n_s) / n_s).astype(dtype)
    block = max(1, _SURFACE_BLOCK_POINTS // n_s)
    for start in range(0, n_t, block):
        stop = min(n_t, start + block)
        t_grid, s_grid = np.meshgrid((np.arange(start, stop) / n_t).astype(dtype), s_primary, indexing="ij")
        surface = torus_surface(s_grid, t_grid, major=major, minor=minor, backend=backend, queue=queue)
        positions[start:stop, :n_s] = surface.position
        normals[start:stop, :n_s] = surface.normal
        tangents[start:stop, :n_s, :3] = math.copysign(1.0, a) * surface.tangent
        del surface
    for array in (positions, normals, tangents):
        array[:, n_s] = array[:, 0]
        array[n_t] = array[0]
    tangents[:, :, 3] = math.copysign(1.0, a * b)
    return positions, normals, tangents


def _torus_grid_opencl(queue, major, minor, n_s, n_t, a, b, dtype):
    """The whole grid (seam duplicates included) and its triangles in launches of
    ``kernels/torus.cl`` (``turn_angles`` tabulates sin and cos of 2πs and 2πt once per column and
    row, ``torus_grid``, ``torus_grid_indices``), written in place on a CPU
    device (``zero_copy_device``); the same ``torus_at`` as ``torus_surface`` at the same s and t,
    so the same bits as the host path's. ``dtype`` is the kernel's real type."""
    import pyopencl as cl

    _, real = runtime.real_type(queue, dtype)
    rows, columns = n_t + 1, n_s + 1
    in_place = zero_copy_device(queue)
    outputs = [
        aligned_empty((rows, columns, 3), real),
        aligned_empty((rows, columns, 3), real),
        aligned_empty((rows, columns, 4), real),
        aligned_empty((2 * n_s * n_t, 3), np.int32),
    ]
    inputs, input_buffers = zip(
        *(
            runtime.host_buffer(queue, (np.arange(n) / n).astype(real), access="read", in_place=in_place)
            for n in (n_s, n_t)
        )
    )
    output_buffers = [runtime.host_buffer(queue, x, access="write", in_place=in_place)[1] for x in outputs]
    context, mf = queue.context, cl.mem_flags
    options = grid_options(queue.device, dtype)
    angles = []  # sin, cos of 2πs (n_s), then of 2πt (n_t), on the device
    for values, turns in zip(inputs, input_buffers):
        table = [cl.Buffer(context, mf.READ_WRITE, values.nbytes) for _ in range(2)]
        runtime.get_kernel(context, "torus", "turn_angles", options)(
            queue, (-(-values.size // 4),), None, turns, np.uint32(values.size), *table
        )
        angles += table
    runtime.get_kernel(context, "torus", "torus_grid", options)(
        queue,
        (columns, rows),
        None,
        *angles,
        real.type(major),
        real.type(minor),
        np.uint32(n_s),
        np.uint32(n_t),
        real.type(math.copysign(1.0, a)),
        real.type(math.copysign(1.0, a * b)),
        *output_buffers[:3],
    )
    runtime.get_kernel(context, "torus", "torus_grid_indices", options)(
        queue, (n_s, n_t), None, np.uint32(n_s), np.uint32(n_t), output_buffers[3]
    )
    fetch_outputs(queue, outputs, output_buffers, in_place=in_place)
    return outputs


def tessellate_torus(
    major,
    minor,
    *,
    tolerance=None,
    segments=None,
    uv_scale=(1.0, 1.0),
    dtype=np.float32,
    backend=None,
    queue=None,
) -> TorusMesh:
    """A grid mesh of the torus with duplicated seam vertices, normals, tangents and uv.

    Parameters
    ----------
    major, minor : float
        Radii M > N > 0.
    tolerance : float, optional
        Largest distance ε from the mesh to the true surface: the fewest segments that keep each
        direction's chord sag within ε/2 (``torus_segments_for_tolerance``). Give this or
        ``segments``.
    segments : (int, int), optional
        (n_s, n_t) segments around the ring and around the tube, at least 3 each.
    uv_scale : (float, float)
        (a, b): uv = (a·s, b·t), so uv runs 0..a and 0..b and the texture repeats a and b times.
        Negative values mirror the texture; the handedness is w = sign(a·b).
    dtype : {float32, float64}
        Of positions, normals, tangents, uv and parameters.
    backend : {"auto", "opencl", "numpy"}, optional
        Where the surface points are evaluated (``torus_surface``).
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    TorusMesh
        ``positions`` (V, 3), ``normals`` (V, 3), ``tangents`` (V, 4), ``uv`` (V, 2), ``indices``
        (2·n_s·n_t, 3) int32, with V = (n_s + 1)(n_t + 1).

    Notes
    -----
    The tangent points along +u: T = sign(a)·P_s/|P_s|, and B = w·cross(N, T) = sign(b)·P_t/|P_t|
    points along +v. Seam duplicates are evaluated at the wrapped parameters, so they are
    bit-identical to the vertices they duplicate (only uv differs).
    """
    major, minor = check_torus_radii(major, minor)
    if (tolerance is None) == (segments is None):
        raise UsageError("give exactly one of tolerance= (a distance) or segments=(n_s, n_t)")
    try:
        dtype = np.dtype(dtype)
    except TypeError:
        raise UsageError(f"dtype must be float32 or float64, not {dtype!r}") from None
    if dtype not in (np.float32, np.float64):
        raise UsageError(f"dtype must be float32 or float64, not {dtype}")
    _check_radii_range(major, minor, dtype)
    if segments is None:
        segments = torus_segments_for_tolerance(major, minor, tolerance)
    n_s, n_t = _check_segments(segments)
    if tolerance is not None:
        _check_tolerance_resolvable(float(tolerance), major, minor, dtype)
    a, b = _check_uv_scale(uv_scale, dtype)

    rows, columns = n_t + 1, n_s + 1

    def grid(backend, queue):
        if backend == "opencl" and (dtype == np.float32 or runtime.real_type(queue, dtype)[1] == dtype):
            return _torus_grid_opencl(queue, major, minor, n_s, n_t, a, b, dtype)
        return (*_torus_grid_host(major, minor, n_s, n_t, a, b, dtype, backend, queue), torus_grid_indices((n_s, n_t)))

    positions, normals, tangents, indices = runtime.dispatch(
        backend, queue, opencl=lambda queue: grid("opencl", queue), numpy=lambda: grid("numpy", None)
    )
    s_all, t_all = np.arange(columns) / n_s, np.arange(rows) / n_t  # float64, cast once below
    parameters = np.empty((rows, columns, 2), dtype)
    parameters[:, :, 0], parameters[:, :, 1] = s_all, t_all[:, None]
    uv = np.empty((rows, columns, 2), dtype)
    uv[:, :, 0], uv[:, :, 1] = s_all * a, (t_all * b)[:, None]
    positions, normals, tangents = (x.reshape(-1, x.shape[-1]) for x in (positions, normals, tangents))
    parameters, uv = parameters.reshape(-1, 2), uv.reshape(-1, 2)
    return TorusMesh(
        positions=positions,
        indices=indices,
        normals=normals,
        tangents=tangents,
        uv=uv,
        major=major,
        minor=minor,
        segments=(n_s, n_t),
        uv_scale=(a, b),
        parameters=parameters,
    )


class TorusMeshError(NamedTuple):
    """Measured distances from a tessellated torus to the true surface."""

    #: Largest distance of any point of any triangle.
    max_distance: float
    #: Largest distance along the edges around the ring (constant t): the s direction's share.
    ring_edges: float
    #: Largest distance along the edges around the tube (constant s): the t direction's share.
    tube_edges: float


def _barycentric_grid(samples_per_edge: int) -> np.ndarray:
    """(K, 3) barycentric weights (i, j, k)/n with i + j + k = n: vertices, edges and interior."""
    n = samples_per_edge
    weights = [(i, j, n - i - j) for i in range(n + 1) for j in range(n + 1 - i)]
    return np.array(weights, dtype=np.float64) / n


def measure_torus_error(mesh: TorusMesh, *, samples_per_edge: int = 16) -> TorusMeshError:
    """Measure how far a tessellated (undisplaced) torus lies from the true surface.

    Every triangle is sampled on a barycentric grid of ``samples_per_edge`` steps per edge and
    each sample's exact distance to the torus, ``|√((ρ − M)² + z²) − N|``, is taken. Only the
    first column of quads (0 ≤ s ≤ 1/n_s) is sampled: the grid is invariant under rotation by
    1/n_s of a turn about z, so every other column has the same distances.

    Parameters
    ----------
    mesh : TorusMesh
        As made by ``tessellate_torus`` (positions may be float32 or float64).
    samples_per_edge : int

    Returns
    -------
    TorusMeshError
        ``max_distance``, ``ring_edges`` and ``tube_edges``, in the mesh's length unit.
    """
    if not isinstance(mesh, TorusMesh):
        raise UsageError("measure_torus_error needs the TorusMesh that tessellate_torus returns")
    if int(samples_per_edge) < 1:
        raise UsageError(f"samples_per_edge must be at least 1, not {samples_per_edge!r}")
    n_s, n_t = mesh.segments
    positions = np.asarray(mesh.positions, dtype=np.float64)
    column = np.arange(n_t) * (2 * n_s)  # quad (0, j) holds triangles 2·(j·n_s) and 2·(j·n_s) + 1
    triangles = mesh.indices[np.concatenate([column, column + 1])]
    corners = positions[triangles]  # (K, 3 corners, 3)
    weights = _barycentric_grid(int(samples_per_edge))
    samples = np.einsum("wc,kcx->kwx", weights, corners)
    distance = functools.partial(distance_to_torus, major=mesh.major, minor=mesh.minor)

    rows = n_s + 1
    steps = np.linspace(0.0, 1.0, int(samples_per_edge) + 1)[:, np.newaxis, np.newaxis]
    start = positions[np.arange(n_t + 1) * rows]  # (0, j) for every row j
    ring = start + steps * (positions[np.arange(n_t + 1) * rows + 1] - start)
    start = positions[np.arange(n_t) * rows]
    tube = start + steps * (positions[(np.arange(n_t) + 1) * rows] - start)
    return TorusMeshError(
        max_distance=float(distance(samples).max()),
        ring_edges=float(distance(ring).max()),
        tube_edges=float(distance(tube).max()),
    )
