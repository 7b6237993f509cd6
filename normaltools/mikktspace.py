"""MikkTSpace tangents (Mikkelsen 2008), the tangent basis every current baker and engine uses,
per face corner, in OpenCL and NumPy; and the vertex split that lets a mesh carry them.

What runs where: the welding of corners by exact equality, the degenerate-triangle test, the
edge neighbours and the groups around each vertex are exact integer work done on the host with
sort-based, vectorized NumPy (``normaltools.mikktspace_topology``: ``indexed_topology``,
``neighbours``, ``groups``). The floating-point arithmetic — per-triangle tangent directions and
orientation, per-corner projection and angle weight, per-group normalization — runs in
``kernels/mikktspace.cl`` on the OpenCL backend (gathering each corner from the per-vertex arrays)
and in the NumPy reference otherwise; the group sums are added on the host (``np.add.at`` in
float32, in corner order, as the original adds).
"""

from __future__ import annotations

import numpy as np

from . import mikktspace_topology, runtime
from .errors import InvalidDataError, UsageError
from .frames import Mesh, TangentFrames, check_indices, check_vertex_array
from .reference import mikktspace as reference

__all__ = [
    "mikktspace_tangents",
    "split_vertices",
    "mikktspace_mesh",
    "program_variants",
]


def mikktspace_tangents(positions, normals, uv, indices, *, backend=None, queue=None) -> TangentFrames:
    """MikkTSpace tangents for every face corner of an indexed triangle mesh.

    Parameters
    ----------
    positions : (V, 3) array_like
    normals : (V, 3) array_like
        Vertex normals, used as given (MikkTSpace does not normalize them).
    uv : (V, 2) array_like
        Texture coordinates, v up.
    indices : (F, 3) integer array_like
    backend : {None, "auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    TangentFrames
        ``tangents`` (F·3, 4) float32, row ``3·f + i`` for corner i of triangle f: unit T and
        ``w = ±1`` (``B = w · cross(N, T)``); ``status`` (F·3,) uint8 ``FrameStatus`` flags:
        ``NO_CONTRIBUTION`` where no group reached the corner (the original's default
        ``(1, 0, 0)``, ``w = −1``), ``TANGENT_PARALLEL`` where the group's sum cancelled (the zero
        tangent, as the original), ``MIRRORED_UV`` on corners of a welded vertex that received
        both signs (such vertices are split by ``split_vertices``).

    Notes
    -----
    The algorithm, step by step, is in ``normaltools.reference.mikktspace``; docs/conventions.md "Tangent
    basis: MikkTSpace" has the summary. Agreement with the original C (tests/test_mikktspace.py):
    identical w and splits, tangents within 0.005° on well-shaped meshes.
    """
    positions = check_vertex_array("positions", positions, 3)
    vertex_count = len(positions)
    normals = check_vertex_array("normals", normals, 3)
    uv = check_vertex_array("uv", uv, 2)
    if len(normals) != vertex_count or len(uv) != vertex_count:
        raise UsageError(
            f"positions, normals and uv need one row per vertex ({vertex_count}), "
            f"not {len(normals)} normals and {len(uv)} uv"
        )
    indices = check_indices(indices, vertex_count)
    with np.errstate(over="ignore"):
        too_large = (np.abs(positions) > 1e18).any() or (np.abs(uv) > 1e18).any()
    if too_large:
        raise InvalidDataError("positions or uv beyond ±1e18 overflow MikkTSpace's float32 products")

    def numpy():
        if len(indices) == 0:
            return TangentFrames(np.zeros((0, 4), np.float32), np.zeros(0, np.uint8))
        return TangentFrames(*reference.mikktspace_tangents(positions, normals, uv, indices))

    return runtime.dispatch(
        backend,
        queue,
        numpy=numpy,
        opencl=lambda queue: _mikktspace_opencl(queue, positions, normals, uv, indices) if len(indices) else numpy(),
    )


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """The one program variant this module builds."""
    return [("mikktspace", ())]


def _kernel(queue, name):
    return runtime.get_kernel(queue.context, "mikktspace", name, ())


def _mikktspace_opencl(queue, positions, normals, uv, indices) -> TangentFrames:
    import pyopencl.array as cl_array

    topo = mikktspace_topology.indexed_topology(positions, normals, uv, indices)
    face_count = len(indices)
    corner_count = 3 * face_count
    d_positions = cl_array.to_device(queue, topo.positions.ravel())
    d_corners = cl_array.to_device(queue, topo.indices)
    d_os = cl_array.empty(queue, 3 * face_count, np.float32)
    d_flags = cl_array.empty(queue, face_count, np.uint8)
    _kernel(queue, "triangle_terms")(
        queue,
        (face_count,),
        None,
        d_positions.data,
        cl_array.to_device(queue, topo.uv.ravel()).data,
        d_corners.data,
        np.uint32(face_count),
        d_os.data,
        d_flags.data,
    )
    flags = d_flags.get()
    good = ~topo.degenerate
    preserving = (flags & 1).astype(bool)
    contributes = (flags & 2).astype(bool) & good
    d_flags = cl_array.to_device(queue, np.where(contributes, flags, flags & 1).astype(np.uint8))
    d_weighted = cl_array.empty(queue, 3 * corner_count, np.float32)
    _kernel(queue, "corner_terms")(
        queue,
        (corner_count,),
        None,
        d_positions.data,
        cl_array.to_device(queue, topo.normals.ravel()).data,
        d_corners.data,
        d_os.data,
        d_flags.data,
        np.uint32(corner_count),
        d_weighted.data,
    )
    neighbour = mikktspace_topology.neighbours(topo.vertex, good)
    group, orientation = mikktspace_topology.groups(topo.vertex, neighbour, preserving, contributes, good)
    weighted = d_weighted.get().reshape(-1, 3)

    def finish(sums):
        count = len(sums)
        if count == 0:
            return np.zeros((0, 3), np.float32), np.zeros(0, bool)
        d_unit = cl_array.empty(queue, 3 * count, np.float32)
        d_nonzero = cl_array.empty(queue, count, np.uint8)
        _kernel(queue, "finish_groups")(
            queue,
            (count,),
            None,
            cl_array.to_device(queue, np.ascontiguousarray(sums).ravel()).data,
            np.uint32(count),
            d_unit.data,
            d_nonzero.data,
        )
        return d_unit.get().reshape(-1, 3), d_nonzero.get().astype(bool)

    return TangentFrames(*mikktspace_topology.assemble(topo, group, orientation, weighted, contributes, finish))


def split_vertices(mesh: Mesh, corner_tangents) -> tuple[Mesh, np.ndarray]:
    """Split a mesh's vertices exactly where its corners received different tangents.

    Parameters
    ----------
    mesh : Mesh
        With ``indices`` (F, 3).
    corner_tangents : (F·3, 4) array_like
        Per-corner tangents, e.g. ``mikktspace_tangents(...).tangents``.

    Returns
    -------
    (Mesh, ndarray)
        The mesh with one vertex per distinct (old vertex, tangent bits) pair and its ``tangents``
        set, and the (V',) int64 map from each new vertex to the old vertex it copies. Vertices
        whose corners all agree are kept once, in their original order.
    """
    indices = np.asarray(mesh.indices)
    corner_tangents = np.asarray(corner_tangents, dtype=np.float32)
    if corner_tangents.shape != (indices.size, 4):
        raise UsageError(f"corner tangents must be ({indices.size}, 4), not {corner_tangents.shape}")
    old = indices.reshape(-1).astype(np.int64)
    bits = (corner_tangents + np.float32(0.0)).view(np.uint32)
    key = np.concatenate([old[:, None].astype(np.uint64), bits.astype(np.uint64)], axis=1)
    unique, inverse = np.unique(key, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    new_to_old = unique[:, 0].astype(np.int64)
    # vertices no corner uses are kept (unsplit, with no tangent: zero, w = +1)
    unused = np.setdiff1d(np.arange(mesh.vertex_count), new_to_old)
    tangents = corner_tangents[np.unique(inverse, return_index=True)[1]]
    if unused.size:
        new_to_old = np.concatenate([new_to_old, unused])
        tangents = np.concatenate([tangents, np.tile(np.array([0, 0, 0, 1], np.float32), (unused.size, 1))])
    order = np.argsort(new_to_old, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    new_to_old = new_to_old[order]
    tangents = tangents[order]
    new_indices = rank[inverse].reshape(indices.shape).astype(np.int32)

    def pick(values):
        return None if values is None else np.asarray(values)[new_to_old]

    split = Mesh(
        positions=np.asarray(mesh.positions)[new_to_old],
        indices=new_indices,
        normals=pick(mesh.normals),
        tangents=tangents,
        uv=pick(mesh.uv),
    )
    return split, new_to_old


def mikktspace_mesh(mesh: Mesh, *, backend=None, queue=None) -> tuple[Mesh, np.ndarray, TangentFrames]:
    """MikkTSpace tangents for ``mesh`` and the split mesh carrying them per vertex.

    Parameters
    ----------
    mesh : Mesh
        With normals and uv.
    backend : {"auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    split : Mesh
        ``mesh`` with vertices split where corners' tangents differ, tangents per vertex.
    new_to_old : (V',) int ndarray
        The vertex of ``mesh`` each vertex of ``split`` comes from.
    frames : TangentFrames
        Per-corner tangents (``mikktspace_tangents``).
    """
    if mesh.normals is None or mesh.uv is None:
        raise UsageError("MikkTSpace tangents need vertex normals and uv")
    frames = mikktspace_tangents(mesh.positions, mesh.normals, mesh.uv, mesh.indices, backend=backend, queue=queue)
    split, new_to_old = split_vertices(mesh, frames.tangents)
    return split, new_to_old, frames
