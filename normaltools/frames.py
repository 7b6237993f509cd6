"""Tangent frames for triangle meshes: Lengyel's method, the fixed "tangent = up" rule, Duff et
al.'s orthonormal basis, area-weighted vertex normals, and world ↔ tangent conversion.

One contract everywhere (glTF, MikkTSpace): a tangent is ``(T, w)`` with ``w = ±1`` and
``B = w · cross(N, T)``; tangent space is +X = +u, +Y = +v, +Z = N; world → tangent is
``(x·T, x·B, x·N)`` and tangent → world ``x T + y B + z N``, exact inverses for orthonormal
frames. Failures never emit NaN: they get a documented fallback frame and a ``FrameStatus`` flag
(``normaltools.frame_rules``: the rules kernel, host and reference share).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from . import frame_rules, runtime
from .errors import InvalidDataError, UsageError
from .frame_rules import DETERMINANT_TOLERANCE, FALLBACK, PARALLEL_TOLERANCE, FrameStatus
from .mikktspace_topology import row_classes
from .reference import frames as reference
from .vectors import angle_degrees, unitize

__all__ = [
    "DETERMINANT_TOLERANCE",
    "PARALLEL_TOLERANCE",
    "FIXED_UP_METHODS",
    "FrameStatus",
    "Mesh",
    "TangentFrames",
    "FrameErrors",
    "lengyel_tangents",
    "fixed_up_tangents",
    "orthonormal_basis",
    "vertex_normals",
    "position_weld",
    "smooth_normals",
    "flat_normals_mesh",
    "with_missing_normals",
    "MISSING_NORMAL_RULES",
    "vertex_triangle_adjacency",
    "orthogonalize_tangents",
    "world_to_tangent",
    "tangent_to_world",
    "frame_errors",
    "kernel_options",
    "program_variants",
    "check_vertex_array",
    "check_indices",
]

#: The two forms of the notes' fixed "tangent = up" rule; both give the same T.
FIXED_UP_METHODS = {
    "gram-schmidt": "T = normalize(up − (up·N) N)",
    "cross": "B0 = normalize(cross(up, N)), T = cross(N, B0)",
}


@dataclasses.dataclass(frozen=True, eq=False)
class Mesh:
    """An indexed triangle mesh: arrays only, one row per vertex (or triangle).

    Attributes
    ----------
    positions : (V, 3) ndarray, float
    indices : (F, 3) ndarray, int32
        Counter-clockwise seen from the side the normals point to.
    normals : (V, 3) ndarray or None
        Unit vertex normals.
    tangents : (V, 4) ndarray or None
        Unit tangent (along +u) and handedness w = ±1: ``B = w · cross(N, T)``.
    uv : (V, 2) ndarray or None
        Texture coordinates, v up (OpenGL convention; the glTF writer flips v).
    groups : (F,) ndarray of int or None
        The part or material each triangle belongs to, 0 … G − 1 (the readers fill it from glTF
        primitives' materials, OBJ ``usemtl`` or ``o``/``g``); the bake's ``id`` map colours them.
    group_names : tuple of str or None
        The name of each group (``group_names[g]``), where the file gives one.
    """

    positions: np.ndarray
    indices: np.ndarray
    normals: np.ndarray | None = None
    tangents: np.ndarray | None = None
    uv: np.ndarray | None = None
    groups: np.ndarray | None = None
    group_names: tuple[str, ...] | None = None

    @property
    def vertex_count(self) -> int:
        return len(self.positions)

    @property
    def triangle_count(self) -> int:
        return len(self.indices)

    def replace(self, **changes):
        """A copy with some arrays replaced (the other arrays are shared, not copied)."""
        return dataclasses.replace(self, **changes)

    def with_lengyel_tangents(self, *, weld=None, backend=None, queue=None):
        """This mesh with Lengyel tangents, and the frames' status: ``(mesh, TangentFrames)``."""
        if self.normals is None or self.uv is None:
            raise UsageError("Lengyel tangents need vertex normals and uv")
        frames = lengyel_tangents(
            self.positions, self.normals, self.uv, self.indices, weld=weld, backend=backend, queue=queue
        )
        return self.replace(tangents=frames.tangents), frames


class TangentFrames(NamedTuple):
    """Tangents and what happened at each vertex."""

    #: (V, 4): unit T and w = ±1.
    tangents: np.ndarray
    #: (V,) uint8 ``FrameStatus`` flags; 0 where the method worked.
    status: np.ndarray

    @property
    def fallback_count(self) -> int:
        """Vertices that got the fallback frame (no contribution, T ∥ N, or N ∥ up)."""
        return int(np.count_nonzero(self.status & FALLBACK))

    @property
    def mirrored_count(self) -> int:
        """Vertices shared by triangles of opposite uv orientation (reported, not split)."""
        return int(np.count_nonzero(self.status & FrameStatus.MIRRORED_UV))

    def count(self, flag) -> int:
        """How many vertices carry ``flag``."""
        return int(np.count_nonzero(self.status & int(flag)))


def check_vertex_array(name, values, columns):
    """``values`` as an ``(n, columns)`` floating array (integers become float64); raises
    `UsageError` for another shape and `InvalidDataError` for NaN or infinite values, naming
    ``name``."""
    array = np.asarray(values)
    if array.ndim != 2 or array.shape[1] != columns:
        raise UsageError(f"{name} must have shape (n, {columns}), not {array.shape}")
    if not np.issubdtype(array.dtype, np.floating):
        array = array.astype(np.float64)
    if not np.isfinite(array).all():
        raise InvalidDataError(f"{name} contains NaN or infinite values")
    return array


def check_indices(indices, vertex_count):
    """``indices`` as an ``(F, 3)`` integer array; raises `UsageError` for another shape or dtype
    and `InvalidDataError` for an index outside ``0 .. vertex_count - 1``."""
    indices = np.asarray(indices)
    if indices.ndim != 2 or indices.shape[1] != 3 or not np.issubdtype(indices.dtype, np.integer):
        raise UsageError(f"indices must be an (F, 3) integer array, not {indices.dtype} {indices.shape}")
    if indices.size and (indices.min() < 0 or indices.max() >= vertex_count):
        raise InvalidDataError(
            f"indices refer to vertices outside 0..{vertex_count - 1} (found {indices.min()}..{indices.max()})"
        )
    if vertex_count >= 2**31:
        raise UsageError("meshes of 2**31 vertices or more are not supported")
    return np.ascontiguousarray(indices, dtype=np.int32)


def _unit_normals(normals, dtype):
    unit, valid = unitize(np.asarray(normals, dtype))
    if not valid.all():
        first = int(np.argmin(valid))
        raise InvalidDataError(
            f"{np.count_nonzero(~valid)} vertex normals have zero length (the first at vertex "
            f"{first}); compute normals first (vertex_normals)"
        )
    return unit


def _compute_dtype(*arrays):
    dtype = np.result_type(*arrays, np.float32)
    return np.dtype(np.float64) if dtype != np.float32 else np.dtype(np.float32)


def vertex_triangle_adjacency(indices, vertex_count, *, weld=None):
    """Vertex → triangle adjacency in compressed sparse row form, for the gather kernels.

    Parameters
    ----------
    indices : (F, 3) integer ndarray
    vertex_count : int
    weld : (V,) integer ndarray, optional
        Vertex ids to use in place of each corner's own (seam duplicates → one vertex).

    Returns
    -------
    offsets : (V + 1,) int32
        The triangles of vertex v are ``triangles[offsets[v]:offsets[v + 1]]``.
    triangles : (3F,) int32
        Triangle ids, ascending within each vertex (a triangle using a vertex twice appears twice).
    """
    corners = np.asarray(indices).ravel()
    if weld is not None:
        corners = np.asarray(weld)[corners]
    order = np.argsort(corners, kind="stable")
    counts = np.bincount(corners, minlength=vertex_count)
    offsets = np.zeros(vertex_count + 1, np.int32)
    np.cumsum(counts, out=offsets[1:])
    return offsets, (order // 3).astype(np.int32)


def lengyel_tangents(positions, normals, uv, indices, *, weld=None, backend=None, queue=None) -> TangentFrames:
    """Per-vertex tangents with handedness by Lengyel's method, for any indexed triangle mesh.

    Parameters
    ----------
    positions : (V, 3) array_like
    normals : (V, 3) array_like
        Vertex normals (normalized here; zero-length ones are an error).
    uv : (V, 2) array_like
        Texture coordinates, v up.
    indices : (F, 3) integer array_like
    weld : (V,) integer array_like, optional
        For each vertex, the vertex it duplicates (e.g. ``TorusMesh.weld``). Duplicates pool the
        triangles of both sides of a seam (each solved with its own uv); without it a seam vertex
        sees one side only. The pooled sums (T, B, |T| and the orientation counts) are shared by
        the welded group, and then each vertex is Gram–Schmidt orthogonalized against its *own*
        normal, so ``T ⟂ N`` holds at every vertex. Duplicates with bit-identical normals get
        bit-identical frames; duplicates whose normals differ get frames that differ as their
        normals do (and may differ in status, e.g. only one of them ``TANGENT_PARALLEL``).
    backend : {None, "auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    TangentFrames
        ``tangents`` (V, 4) in the dtype of ``positions`` (float32 stays float32) and ``status``
        (V,) uint8 flags: ``NO_CONTRIBUTION`` and ``TANGENT_PARALLEL`` vertices get the fallback
        frame (Duff et al. basis vector, w = +1); ``MIRRORED_UV`` vertices are reported, not split.

    Notes
    -----
    Per triangle ``[T; B] = 1/(s1 t2 − s2 t1) · [[t2, −t1], [−s2, s1]] · [Q1; Q2]``; per vertex the
    unweighted sums (over the welded group with ``weld``), ``T' = normalize(T − (N·T)N)`` with the
    vertex's own N, ``w = sign(dot(cross(N, T'), ΣB))``. Without ``weld``, seam vertices of a mesh
    with duplicated seams see the triangles of one side only.
    """
    positions = check_vertex_array("positions", positions, 3)
    dtype = _compute_dtype(positions)
    positions = positions.astype(dtype, copy=False)
    vertex_count = len(positions)
    normals = check_vertex_array("normals", normals, 3)
    uv = check_vertex_array("uv", uv, 2).astype(dtype, copy=False)
    if len(normals) != vertex_count or len(uv) != vertex_count:
        raise UsageError(
            f"positions, normals and uv need one row per vertex ({vertex_count}), "
            f"not {len(normals)} normals and {len(uv)} uv"
        )
    normals = _unit_normals(normals, dtype)
    indices = check_indices(indices, vertex_count)
    weld = _check_weld(weld, vertex_count)

    def numpy():
        return TangentFrames(*reference.lengyel_tangents(positions, normals, uv, indices, weld=weld))

    return runtime.dispatch(
        backend,
        queue,
        numpy=numpy,
        opencl=lambda queue: _lengyel_opencl(queue, positions, normals, uv, indices, weld) if vertex_count else numpy(),
    )


def _check_weld(weld, vertex_count):
    if weld is None:
        return None
    weld = np.asarray(weld)
    if weld.shape != (vertex_count,) or not np.issubdtype(weld.dtype, np.integer):
        raise UsageError(f"weld must be ({vertex_count},) integers, not {weld.dtype} {weld.shape}")
    if vertex_count and (weld.min() < 0 or weld.max() >= vertex_count):
        raise InvalidDataError("weld refers to vertices outside the mesh")
    if (weld[weld] != weld).any():
        raise InvalidDataError("weld must map every vertex to a vertex that maps to itself")
    return weld


def _to_device(queue, array, dtype):
    import pyopencl.array as cl_array

    return cl_array.to_device(queue, np.ascontiguousarray(array, dtype=dtype).ravel())


def _input_buffer(queue, array, dtype):
    """A read-only buffer of ``array``: the host array itself on a CPU device
    (``runtime.zero_copy_device``, ``USE_HOST_PTR``, no copy), else one transfer. The caller keeps
    the returned host array alive until the kernels are done."""
    from .runtime import zero_copy_device

    host = np.ascontiguousarray(array, dtype=dtype).ravel()
    if not host.size:
        host = np.zeros(1, dtype)
    return runtime.host_buffer(queue, host, access="read", in_place=zero_copy_device(queue))


def kernel_options(device, dtype=None, *, welded: bool = False, cross: bool = False) -> tuple[str, ...]:
    """The build options of ``kernels/frames.cl`` on ``device``: the real type of ``dtype``
    (None: the adjacency kernels, which have none), for welded vertices, for the cross-product
    form of the fixed-up rule."""
    defines = {} if dtype is None else runtime.device_real_type(device, dtype)[0]
    if welded:
        defines["WELDED"] = None
    if cross:
        defines["FIXED_UP_CROSS"] = None
    return runtime.build_options(defines)


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant this module can build: the adjacency's (welded or not) and, for
    float32 and float64, the plain, welded and cross-product builds."""
    variants = [kernel_options(device, welded=welded) for welded in (False, True)]
    for dtype in (np.float32, np.float64):
        variants += [
            kernel_options(device, dtype),
            kernel_options(device, dtype, welded=True),
            kernel_options(device, dtype, cross=True),
        ]
    return [("frames", options) for options in dict.fromkeys(variants)]


def _kernel(queue, name, options):
    return runtime.get_kernel(queue.context, "frames", name, options)


#: The most corners one vertex (or welded group) may have for the device-built adjacency, whose
#: per-vertex insertion sort is quadratic; a mesh with a busier vertex gets the host's argsort.
_DEVICE_ADJACENCY_MAX_CORNERS = 64


def _device_adjacency(queue, index_buffer, weld_buffer, triangle_count, vertex_count, weld):
    """``vertex_triangle_adjacency(indices, vertex_count, weld=weld)`` as two device buffers
    (offsets, triangles), built by the ``count_corners``/``fill_corners``/``sort_corners``
    kernels; only the counts' prefix sum runs on the host. Falls back to the host function where
    a vertex has more than ``_DEVICE_ADJACENCY_MAX_CORNERS`` corners."""
    import pyopencl as cl
    import pyopencl.array as cl_array

    options = kernel_options(queue.device, welded=weld is not None)
    corner_count = 3 * triangle_count
    counts = cl_array.zeros(queue, max(1, vertex_count), np.int32)
    if corner_count:
        _kernel(queue, "count_corners", options)(
            queue, (corner_count,), None, index_buffer, weld_buffer, np.uint32(corner_count), counts.data
        )
    counts_host = counts.get()[:vertex_count]
    if counts_host.size and counts_host.max() > _DEVICE_ADJACENCY_MAX_CORNERS:
        index_host = np.empty((triangle_count, 3), np.int32)
        cl.enqueue_copy(queue, index_host, index_buffer)
        offsets, triangles = vertex_triangle_adjacency(index_host, vertex_count, weld=weld)
        return (
            cl_array.to_device(queue, offsets).data,
            cl_array.to_device(queue, triangles if triangles.size else np.zeros(1, np.int32)).data,
        )
    offsets = np.zeros(vertex_count + 1, np.int32)
    np.cumsum(counts_host, out=offsets[1:])
    offsets_device = cl_array.to_device(queue, offsets)
    slots = cl_array.empty(queue, max(1, corner_count), np.int32)
    if corner_count:
        # enqueue_fill_buffer, as zeros() does: Array.fill builds pyopencl's own elementwise
        # kernel, outside the runtime (no proof; Intel's compiler output escaped as a warning)
        # pyopencl types Array.data as maybe SVM or None (runtime._Kernel), and NumPy's scalars
        # have the buffer protocol, which their stubs do not say
        cl.enqueue_fill_buffer(queue, counts.data, np.int32(0), 0, counts.nbytes)  # pyright: ignore[reportArgumentType]
        _kernel(queue, "fill_corners", options)(
            queue,
            (corner_count,),
            None,
            index_buffer,
            weld_buffer,
            np.uint32(corner_count),
            offsets_device.data,
            counts.data,
            slots.data,
        )
        _kernel(queue, "sort_corners", kernel_options(queue.device))(
            queue, (vertex_count,), None, offsets_device.data, np.uint32(vertex_count), slots.data
        )
    return offsets_device.data, slots.data


def _lengyel_opencl(queue, positions, normals, uv, indices, weld) -> TangentFrames:
    """Both passes: per-triangle T and B, then one gather per vertex over its (welded) group.

    The adjacency is ``vertex_triangle_adjacency(weld=)``, built on the device
    (``_device_adjacency``): the representative of each welded
    group lists the group's triangles and, built with ``-DWELDED``, the gather kernel walks the
    list of ``weld[v]`` for every vertex v (then orthogonalizes against v's own normal, as the
    reference does). Inputs are used in place on a CPU device (``_input_buffer``).
    """
    import pyopencl.array as cl_array

    _, real = runtime.real_type(queue, positions.dtype)
    vertex_count, triangle_count = len(positions), len(indices)
    keep = []  # host arrays behind USE_HOST_PTR buffers, alive until the kernels finish

    def buffer(array, dtype):
        host, device = _input_buffer(queue, array, dtype)
        keep.append(host)
        return device

    index_buffer, weld_buffer = buffer(indices, np.int32), buffer(weld if weld is not None else np.zeros(1), np.int32)
    offsets, triangles = _device_adjacency(queue, index_buffer, weld_buffer, len(indices), vertex_count, weld)

    tangent = cl_array.zeros(queue, max(1, 3 * triangle_count), real)
    bitangent = cl_array.zeros(queue, max(1, 3 * triangle_count), real)
    orientation = cl_array.zeros(queue, max(1, triangle_count), np.int8)
    if triangle_count:
        _kernel(queue, "triangle_tangents", kernel_options(queue.device, positions.dtype))(
            queue,
            (triangle_count,),
            None,
            buffer(positions, real),
            buffer(uv, real),
            index_buffer,
            np.uint32(triangle_count),
            tangent.data,
            bitangent.data,
            orientation.data,
        )
    tangents = cl_array.empty(queue, 4 * vertex_count, real)
    status = cl_array.empty(queue, vertex_count, np.uint8)
    _kernel(queue, "gather_tangents", kernel_options(queue.device, positions.dtype, welded=weld is not None))(
        queue,
        (vertex_count,),
        None,
        buffer(normals, real),
        weld_buffer,
        offsets,
        triangles,
        tangent.data,
        bitangent.data,
        orientation.data,
        np.uint32(vertex_count),
        tangents.data,
        status.data,
    )
    result = TangentFrames(tangents.get().reshape(vertex_count, 4).astype(positions.dtype, copy=False), status.get())
    queue.finish()
    keep.clear()
    return result


def fixed_up_tangents(normals, *, up=(0.0, 1.0, 0.0), method="gram-schmidt", backend=None, queue=None) -> TangentFrames:
    """The lecture notes' fixed "tangent = up" rule, with failure detection where N ∥ up.

    Parameters
    ----------
    normals : (V, 3) array_like
        Vertex normals (normalized here; zero-length ones are an error).
    up : (3,) array_like
        The chosen "up" (normalized here); the notes use (0, 1, 0).
    method : {"gram-schmidt", "cross"}
        The notes' two forms (``FIXED_UP_METHODS``); they give the same T.
    backend : {"auto", "opencl", "numpy"}, optional
        As for every compute function.
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    TangentFrames
        ``tangents`` (V, 4), w = +1 (right-handed T, B = N × T, N), in the dtype of ``normals``;
        ``status`` is ``UP_PARALLEL`` where ``|up × N| <= PARALLEL_TOLERANCE``: those vertices get
        the Duff et al. 2017 frame instead.

    Notes
    -----
    The rule ignores uv: it is a frame, not the texture's frame. On a textured surface its X and
    Y are rotated against the normal map's (90° on the torus with up = +z), and so is the Duff
    fallback; use it for shading without a normal map, or to see why Lengyel's method exists.
    """
    if not isinstance(method, str) or method not in FIXED_UP_METHODS:
        raise UsageError(f"method must be one of {', '.join(FIXED_UP_METHODS)}, not {method!r}")
    normals = check_vertex_array("normals", normals, 3)
    dtype = _compute_dtype(normals)
    normals = _unit_normals(normals, dtype)
    try:
        up_vector = np.asarray(up, np.float64).reshape(3)
    except (TypeError, ValueError):
        raise UsageError(f"up must be a 3-vector (x, y, z), not {up!r}") from None
    up_unit, up_valid = unitize(up_vector)
    if not up_valid or not np.isfinite(up_vector).all():
        raise UsageError(f"up must be a finite non-zero 3-vector, not {up!r}")
    up_unit = up_unit.astype(dtype)

    def numpy():
        return TangentFrames(*reference.fixed_up_tangents(normals, up=up_unit, method=method))

    return runtime.dispatch(
        backend,
        queue,
        numpy=numpy,
        opencl=lambda queue: _fixed_up_opencl(queue, normals, up_unit, method, dtype) if len(normals) else numpy(),
    )


def _fixed_up_opencl(queue, normals, up_unit, method, dtype) -> TangentFrames:
    import pyopencl.array as cl_array

    _, real = runtime.real_type(queue, dtype)
    count = len(normals)
    tangents = cl_array.empty(queue, 4 * count, real)
    status = cl_array.empty(queue, count, np.uint8)
    _kernel(queue, "fixed_up_tangents", kernel_options(queue.device, dtype, cross=method == "cross"))(
        queue,
        (count,),
        None,
        _to_device(queue, normals, real).data,
        *(real.type(component) for component in up_unit),
        np.uint32(count),
        tangents.data,
        status.data,
    )
    return TangentFrames(tangents.get().reshape(count, 4).astype(dtype, copy=False), status.get())


def orthonormal_basis(normals):
    """Duff et al. 2017's branchless orthonormal basis around each unit normal.

    Parameters
    ----------
    normals : (..., 3) array_like
        Unit vectors (normalized here; zero-length ones are an error).

    Returns
    -------
    b1, b2 : (..., 3) ndarray, float32 for float32 input (float64 otherwise)
        ``(b1, b2, n)`` is right-handed orthonormal: ``cross(n, b1) = b2``.
    """
    normals = np.asarray(normals)
    dtype = _compute_dtype(normals)
    flat = _unit_normals(normals.reshape(-1, 3), dtype)
    b1, b2 = frame_rules.orthonormal_basis(flat)
    return b1.reshape(normals.shape), b2.reshape(normals.shape)


def _within_cross_product_range(positions):
    """Positions scaled by a power of two (exact; area-weighted normals do not change with the
    scale) so that no coordinate exceeds 2^(max exponent / 5): edge cross products, their sums
    over a vertex's triangles and the squared length stay finite (at 1e20 in float32 the cross
    product overflowed and the normals were NaN, marked valid). Smaller meshes are untouched."""
    if not positions.size:
        return positions
    info = np.finfo(positions.dtype)
    limit = info.maxexp // 5  # float32: 2^25, float64: 2^204
    largest = float(np.abs(positions).max())
    _, exponent = math.frexp(largest)
    if exponent <= limit:
        return positions
    return np.ldexp(positions, limit - exponent).astype(positions.dtype)


def position_weld(positions) -> np.ndarray:
    """For each vertex, the first vertex at the same position (bit for bit, −0 as +0), itself if
    none: the ``weld`` of ``vertex_normals`` that joins the copies a uv seam or a hard edge made.
    The positions are classed as MikkTSpace's welding classes its vertices
    (``mikktspace_topology.row_classes``: one sort of a hash, then exact).

    Parameters
    ----------
    positions : (V, 3) array_like

    Returns
    -------
    weld : (V,) int64
    """
    positions = np.asarray(positions)
    count = len(positions)
    if count == 0:
        return np.zeros(0, np.int64)
    unsigned = np.uint64 if positions.dtype.itemsize == 8 else np.uint32
    words = np.ascontiguousarray(positions + positions.dtype.type(0)).view(unsigned).astype(np.uint64)
    classes, class_count = row_classes(words)
    first = np.full(class_count, count, np.int64)
    np.minimum.at(first, classes, np.arange(count, dtype=np.int64))
    return first[classes]


def smooth_normals(positions, indices, *, backend=None, queue=None) -> np.ndarray:
    """The normals a mesh without them gets for baking and rendering: area-weighted vertex
    normals with the vertices at one position welded (``position_weld``), so the copies at a uv
    seam share one normal and a bake does not crack along the seam.

    Parameters
    ----------
    positions : (V, 3) array_like
    indices : (F, 3) integer array_like
    backend : {"auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    normals : (V, 3) ndarray, as ``vertex_normals``'s
    """
    weld = position_weld(check_vertex_array("positions", positions, 3))
    return vertex_normals(positions, indices, weld=weld, backend=backend, queue=queue)[0]


#: What a mesh without normals gets, by the rule of its file format (``MeshFile.missing_normals``).
MISSING_NORMAL_RULES = {
    # OBJ, PLY and meshes made in memory: no format rule; smooth, welded across uv seams.
    "smooth": "area-weighted vertex normals, the vertices at one position welded (smooth_normals)",
    # glTF 2.0 (meshes): "When normals are not specified, client implementations MUST calculate
    # flat normals".
    "flat": "flat normals: every triangle gets its own three vertices and its face normal (glTF 2.0)",
}


def flat_normals_mesh(mesh: Mesh, *, backend=None, queue=None) -> Mesh:
    """``mesh`` with flat normals: every triangle's corners become vertices of their own (uv and
    tangents copied) and get the triangle's unit normal ((0, 0, 1) where it has no area), as
    glTF requires of a primitive without NORMAL.

    Returns
    -------
    Mesh
        3·F vertices, vertex ``3f + k`` being corner k of triangle f.
    """
    corners = np.asarray(mesh.indices).reshape(-1)
    positions = np.asarray(mesh.positions)[corners]
    tangents = None if mesh.tangents is None else np.asarray(mesh.tangents)[corners]
    uv = None if mesh.uv is None else np.asarray(mesh.uv)[corners]
    indices = np.arange(len(corners), dtype=np.int32).reshape(-1, 3)
    normals, _ = vertex_normals(positions, indices, backend=backend, queue=queue)
    return Mesh(positions=positions, indices=indices, normals=normals, tangents=tangents, uv=uv)


def with_missing_normals(mesh: Mesh, rule: str = "smooth", *, backend=None, queue=None) -> Mesh:
    """``mesh`` as it is if it has normals, else with the normals ``rule`` gives
    (``MISSING_NORMAL_RULES``: "smooth", welded, for OBJ/PLY; "flat", split per triangle, for glTF)."""
    if rule not in MISSING_NORMAL_RULES:
        raise UsageError(f"the rule for missing normals must be one of {', '.join(MISSING_NORMAL_RULES)}, not {rule!r}")
    if mesh.normals is not None:
        return mesh
    if rule == "flat":
        return flat_normals_mesh(mesh, backend=backend, queue=queue)
    return mesh.replace(normals=smooth_normals(mesh.positions, mesh.indices, backend=backend, queue=queue))


def vertex_normals(positions, indices, *, weld=None, backend=None, queue=None):
    """Area-weighted vertex normals (face normals summed around each vertex, then normalized).

    Parameters
    ----------
    positions : (V, 3) array_like
    indices : (F, 3) integer array_like
    weld : (V,) integer array_like, optional
        For each vertex, the vertex it duplicates (itself if none; e.g. ``TorusMesh.weld``).
        Duplicates pool their triangles and get bit-identical normals, so a seam does not crack.
    backend : {"auto", "opencl", "numpy"}, optional
        As for every compute function.
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    normals : (V, 3) ndarray, the dtype of ``positions``; (0, 0, 1) where there is no area
    valid : (V,) bool, False where there was no area (unused or degenerate-only vertices)
    """
    positions = check_vertex_array("positions", positions, 3)
    dtype = _compute_dtype(positions)
    positions = _within_cross_product_range(positions.astype(dtype, copy=False))
    vertex_count = len(positions)
    indices = check_indices(indices, vertex_count)
    weld = _check_weld(weld, vertex_count)

    def numpy():
        return reference.vertex_normals(positions, indices, weld=weld)

    return runtime.dispatch(
        backend,
        queue,
        numpy=numpy,
        opencl=lambda queue: (
            _vertex_normals_opencl(queue, positions, indices, weld, dtype) if vertex_count else numpy()
        ),
    )


def _vertex_normals_opencl(queue, positions, indices, weld, dtype):
    import pyopencl.array as cl_array

    vertex_count = len(positions)
    options = kernel_options(queue.device, dtype)
    _, real = runtime.real_type(queue, dtype)
    triangle_count = len(indices)
    offsets, triangles = vertex_triangle_adjacency(indices, vertex_count, weld=weld)
    face = cl_array.zeros(queue, max(1, 3 * triangle_count), real)
    if triangle_count:
        _kernel(queue, "face_normals", options)(
            queue,
            (triangle_count,),
            None,
            _to_device(queue, positions, real).data,
            _to_device(queue, indices, np.int32).data,
            np.uint32(triangle_count),
            face.data,
        )
    normals = cl_array.empty(queue, 3 * vertex_count, real)
    valid = cl_array.empty(queue, vertex_count, np.uint8)
    _kernel(queue, "gather_normals", options)(
        queue,
        (vertex_count,),
        None,
        _to_device(queue, offsets, np.int32).data,
        _to_device(queue, triangles if triangles.size else np.zeros(1), np.int32).data,
        face.data,
        np.uint32(vertex_count),
        normals.data,
        valid.data,
    )
    normals = normals.get().reshape(vertex_count, 3).astype(dtype, copy=False)
    valid = valid.get().astype(bool)
    if weld is not None:
        normals, valid = normals[weld], valid[weld]
    return normals, valid


def orthogonalize_tangents(tangents, normals):
    """Gram–Schmidt tangents against new normals, keeping w: ``T' = normalize(T − (T·N) N)``.

    A tangent left without length (T ∥ N) becomes the Duff et al. basis vector of N.

    Parameters
    ----------
    tangents : (V, 4) array_like
    normals : (V, 3) array_like, unit

    Returns
    -------
    tangents : (V, 4) ndarray, the dtype of ``tangents``
    replaced : (V,) bool, where the fallback was used
    """
    tangents = np.asarray(tangents)
    normals = np.asarray(normals, tangents.dtype)
    xyz = tangents[:, :3]
    candidate = xyz - np.sum(xyz * normals, axis=-1, keepdims=True) * normals
    unit, valid = unitize(candidate, threshold=PARALLEL_TOLERANCE)
    fallback, _ = frame_rules.orthonormal_basis(normals)
    result = tangents.copy()
    result[:, :3] = np.where(valid[:, None], unit, fallback)
    return result, ~valid


def _finite(name, values):
    """``values`` as a real array, or ``InvalidDataError`` naming the NaN or infinite entries."""
    array = np.asarray(values)
    if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
        raise InvalidDataError(f"{name} must be real numbers, not {array.dtype}")
    if np.issubdtype(array.dtype, np.floating):
        finite = np.isfinite(array)
        if not finite.all():
            raise InvalidDataError(
                f"{name} contain {array.size - np.count_nonzero(finite)} NaN or "
                "infinite values; fix or drop those vertices first"
            )
    return array


def _frame_arrays(tangents, normals):
    tangents = _finite("tangents", tangents)
    normals = _finite("normals", normals)
    if tangents.shape[-1:] != (4,) or normals.shape[-1:] != (3,):
        raise UsageError(
            f"tangents must be (..., 4) with w and normals (..., 3), not {tangents.shape} and {normals.shape}"
        )
    t = tangents[..., :3]
    b = tangents[..., 3:4] * np.cross(normals, t)
    return t, b, normals


def world_to_tangent(vectors, tangents, normals):
    """World vectors into tangent space: ``(x·T, x·B, x·N)`` with ``B = w·cross(N, T)``.

    Parameters
    ----------
    vectors : (..., 3) array_like
    tangents : (..., 4) array_like
    normals : (..., 3) array_like

    Returns
    -------
    (..., 3) ndarray (broadcast shape), in the inputs' floating dtype

    Notes
    -----
    The matrix has rows T, B, N (the notes' "eye to surface local" matrix lists B, T, N: a typo).
    For the notes' floor, N = (0, 1, 0), T = (1, 0, 0), w = +1 (B = (0, 0, −1)), a light L maps to
    (L_x, −L_z, L_y).
    """
    t, b, n = _frame_arrays(tangents, normals)
    x = _finite("vectors", vectors)
    return np.stack([np.sum(x * t, -1), np.sum(x * b, -1), np.sum(x * n, -1)], axis=-1)


def tangent_to_world(vectors, tangents, normals):
    """Tangent-space vectors into world space: ``x T + y B + z N``, the inverse of ``world_to_tangent``.

    Parameters
    ----------
    vectors : (..., 3) array_like
    tangents : (..., 4) array_like
    normals : (..., 3) array_like

    Returns
    -------
    (..., 3) ndarray (broadcast shape)
    """
    t, b, n = _frame_arrays(tangents, normals)
    x = _finite("vectors", vectors)
    return x[..., 0:1] * t + x[..., 1:2] * b + x[..., 2:3] * n


class FrameErrors(NamedTuple):
    """Angles in degrees between computed and reference frames, per vertex."""

    tangent: np.ndarray
    bitangent: np.ndarray


def frame_errors(tangents, expected_tangents, normals) -> FrameErrors:
    """Angle errors of T and of B = w·cross(N, T) against a reference frame on the same normals.

    A wrong handedness w shows as a bitangent error of 180°.

    Parameters
    ----------
    tangents, expected_tangents : (V, 4) array_like
    normals : (V, 3) array_like

    Returns
    -------
    FrameErrors
        ``tangent`` and ``bitangent``, (V,) float64 degrees (atan2 form).
    """
    t, b, _ = _frame_arrays(tangents, normals)
    t_ref, b_ref, _ = _frame_arrays(expected_tangents, normals)
    return FrameErrors(angle_degrees(t, t_ref), angle_degrees(b, b_ref))
