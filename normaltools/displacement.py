"""Displacement of a tessellated torus by a height map, and its bump-mapped twin.

``P' = P + k·h(u, v)·N``: the vertices really move, and the normals are recomputed two ways — the
exact closed form (with the curvature terms, see ``normaltools.reference.displacement``) and
area-weighted face averaging welded across the seams by topology. Tangents follow +u on the
displaced surface (∂P'/∂u), Gram–Schmidt re-orthogonalized to the exact normals. Seam duplicates are computed once, so they are bit-identical (no cracks).
Folding (1 + k h κ <= 0) is detected and reported.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import NamedTuple

import numpy as np

from . import runtime
from .errors import InvalidDataError, UsageError
from .fields import finite_number
from .frames import Mesh, vertex_normals
from .height import unit_heights
from .height_prefilter import prefilter_height
from .reference import displacement as reference
from .torus import TorusMesh

__all__ = [
    "FOLDED",
    "DEGENERATE_NORMAL",
    "DisplacedTorus",
    "height_values",
    "vertex_spacing",
    "displace_torus",
    "kernel_options",
    "program_variants",
    "bump_strength",
    "BumpDisplacementPair",
    "bump_and_displacement",
]

log = logging.getLogger("normaltools")

#: Bits of ``DisplacedTorus.flags``.
FOLDED = 1
DEGENERATE_NORMAL = 2


class DisplacedTorus(NamedTuple):
    """A displaced torus and what was measured on the way."""

    #: The displaced mesh: moved positions, exact normals, re-orthogonalized tangents, same uv.
    mesh: TorusMesh
    #: (V, 3) area-weighted face-normal averages, welded across the seams.
    averaged_normals: np.ndarray
    #: (V,) the distance k·h each vertex moved along N.
    displacement: np.ndarray
    #: (V,) uint8: ``FOLDED`` where 1 + k h κ <= 0, ``DEGENERATE_NORMAL`` where N' had no length.
    flags: np.ndarray

    @property
    def folded(self) -> np.ndarray:
        """(V,) bool: vertices where the surface turns inside out."""
        return (self.flags & FOLDED) != 0

    @property
    def folded_count(self) -> int:
        return int(np.count_nonzero(self.folded))


def height_values(height) -> np.ndarray:
    """A height map as a 2-D float array, by the project's one dtype policy (``unit_heights``).

    Parameters
    ----------
    height : (H, W) or (H, W, 1) array_like
        Bool (0, 1), unsigned integers from 0 to their maximum (uint8 / 255, uint16 / 65535),
        signed integers from their minimum to their maximum, or floats as they are.

    Returns
    -------
    (H, W) ndarray, float32 (float64 stays float64)
    """
    height = np.asarray(height)
    if height.ndim == 3 and height.shape[2] == 1:
        height = height[:, :, 0]
    if height.ndim != 2 or height.size == 0:
        raise UsageError(
            f"height must be an (H, W) map, not shape {height.shape}; for a colour image pick a "
            "channel first (normaltools.height_from_image)"
        )
    height = unit_heights(height, keep_float64=True)
    if not np.isfinite(height).all():
        raise InvalidDataError("height contains NaN or infinite values")
    return height


def vertex_spacing(mesh: TorusMesh, height_shape) -> tuple[float, float]:
    """Texels per vertex step of ``mesh`` on a map of ``height_shape``: (down the rows, across).

    One step across is 1/n_s of s, i.e. |a|/n_s of u, i.e. W |a| / n_s texels; down, H |b| / n_t.
    """
    rows, columns = height_shape[:2]
    n_s, n_t = mesh.segments
    a, b = mesh.uv_scale
    return rows * abs(b) / n_t, columns * abs(a) / n_s


def displace_torus(mesh: Mesh, height, *, scale, prefilter: bool = True, backend=None, queue=None) -> DisplacedTorus:
    """Move each vertex along its normal by ``scale·h(u, v)`` and recompute normals and tangents.

    Parameters
    ----------
    mesh : TorusMesh
        From ``tessellate_torus``.
    height : (H, W) array_like
        Height map in texture space (integers and bool mapped to [0, 1] as ``height_values``
        does, floats as they are), repeating; reconstructed as a periodic uniform cubic B-spline
        with the texels as control points at the texel centres. It smooths rather than
        interpolates: at a texel centre its value is ``[1 4 1]/6`` of the texels each way.
    scale : float
        k, the displacement of height 1 in the mesh's length unit (negative pushes inward).
    prefilter : bool
        Blur the map first to what the vertex spacing can carry (periodic Gaussian, σ = Δ/2 for a
        spacing of Δ > 1 texels per vertex step), so that geometry does not alias.
    backend : {None, "auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    DisplacedTorus
        ``mesh`` (positions, exact unit normals, tangents along ∂P'/∂u re-orthogonalized to
        them with w kept, uv and indices unchanged), ``averaged_normals``, ``displacement`` and ``flags``; float arrays
        in the mesh's dtype.

    Notes
    -----
    Exact normal: ``N' ∝ N − g_s/(1 + H κ_s) T − g_t/(1 + H κ_t) B`` with H = k h, g = H_s/|P_s|,
    H_t/|P_t|, κ_s = cos 2πt/(M + N cos 2πt), κ_t = 1/N. It is evaluated as the product form
    ``(1 + Hκ_s)(1 + Hκ_t) N − …``, the same direction where the surface does not fold and the
    true normal of the folded surface where it does (|k h| < min(N, M − N) never folds).
    For the texture to be continuous across the seams, a and b of ``uv_scale`` should be whole
    numbers; otherwise the height jumps at s = 0 or t = 0 (the mesh itself still stays closed).
    """
    if not isinstance(mesh, TorusMesh):
        raise UsageError("displace_torus needs the TorusMesh that tessellate_torus returns")
    scale = finite_number(scale, name="scale")
    dtype = np.dtype(mesh.positions.dtype)
    values = height_values(height).astype(dtype, copy=False)
    reach = mesh.major + mesh.minor + abs(scale) * float(np.abs(values).max(initial=0))
    if 8 * math.pi * reach > float(np.finfo(dtype).max):  # positions and partials must stay finite
        raise UsageError(
            f"a displacement of {scale:g}·h moves vertices beyond what {dtype.name} holds "
            f"(up to {reach:.3g} from the centre); use a smaller scale"
        )
    if any(float(x) != round(float(x)) for x in mesh.uv_scale):
        log.warning("uv_scale %s is not whole: the height map will not join at the torus seams", mesh.uv_scale)
    if prefilter:
        values = prefilter_height(values, vertex_spacing(mesh, values.shape))

    weld = mesh.weld
    primary = np.flatnonzero(weld == np.arange(len(weld)))  # one vertex per distinct grid point
    slot = np.empty(len(weld), np.int64)
    slot[primary] = np.arange(len(primary))
    slot = slot[weld]  # every vertex → its primary's row in the computed arrays
    parameters = np.ascontiguousarray(mesh.parameters[primary], dtype=dtype)

    def displace(backend, queue):
        if backend == "numpy":
            positions, normals, tangents, moved, folded, degenerate = reference.displace_torus_points(
                parameters, values, major=mesh.major, minor=mesh.minor, scale=scale, uv_scale=mesh.uv_scale
            )
            flags = (folded * FOLDED | degenerate * DEGENERATE_NORMAL).astype(np.uint8)
        else:
            positions, normals, tangents, moved, flags = _displace_opencl(queue, parameters, values, mesh, scale)

        full_tangents = np.empty((len(weld), 4), dtype)
        full_tangents[:, :3] = tangents[slot]
        assert mesh.tangents is not None  # tessellate_torus makes them
        full_tangents[:, 3] = mesh.tangents[:, 3]
        displaced = dataclasses.replace(mesh, positions=positions[slot], normals=normals[slot], tangents=full_tangents)
        averaged, _ = vertex_normals(displaced.positions, mesh.indices, weld=weld, backend=backend, queue=queue)
        return DisplacedTorus(displaced, averaged, moved[slot], flags[slot])

    result = runtime.dispatch(
        backend, queue, opencl=lambda queue: displace("opencl", queue), numpy=lambda: displace("numpy", None)
    )
    if result.folded_count:
        log.warning(
            "displacement folds the surface at %d vertices (1 + k h κ <= 0): keep |scale·h| below min(N, M − N) = %g",
            result.folded_count,
            min(mesh.minor, mesh.major - mesh.minor),
        )
    return result


def kernel_options(device, dtype) -> tuple[str, ...]:
    """The build options of ``kernels/displacement.cl`` on ``device`` for ``dtype``."""
    return runtime.build_options(runtime.device_real_type(device, dtype)[0])


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant this module can build: float32 and float64 meshes."""
    return [
        ("displacement", options)
        for options in dict.fromkeys(kernel_options(device, dtype) for dtype in (np.float32, np.float64))
    ]


def _displace_opencl(queue, parameters, values, mesh, scale):
    import pyopencl.array as cl_array

    _, real = runtime.real_type(queue, parameters.dtype)
    count = len(parameters)
    rows, columns = values.shape
    a, b = mesh.uv_scale
    outputs = [cl_array.empty(queue, 3 * count, real) for _ in range(3)]
    moved = cl_array.empty(queue, count, real)
    flags = cl_array.empty(queue, count, np.uint8)
    kernel = runtime.get_kernel(
        queue.context, "displacement", "displace_torus", kernel_options(queue.device, parameters.dtype)
    )
    kernel(
        queue,
        (count,),
        None,
        cl_array.to_device(queue, np.ascontiguousarray(parameters, real).ravel()).data,
        cl_array.to_device(queue, np.ascontiguousarray(values, real).ravel()).data,
        np.int32(rows),
        np.int32(columns),
        *(real.type(x) for x in (mesh.major, mesh.minor, scale, a, b)),
        np.uint32(count),
        *(array.data for array in outputs),
        moved.data,
        flags.data,
    )
    dtype = parameters.dtype
    positions, normals, tangents = (array.get().reshape(count, 3).astype(dtype, copy=False) for array in outputs)
    return positions, normals, tangents, moved.get().astype(dtype, copy=False), flags.get()


def bump_strength(mesh: TorusMesh, height_shape, scale) -> float:
    """The ``height_to_normal`` strength whose normal map imitates a displacement of ``scale``.

    Strength is the height of the range [0, 1] in texels, so it is k divided by the world size of
    a texel. On the torus that size differs along u (2π(M + N cos 2πt)/(|a| W), taken on the tube's
    centre line, 2πM/(|a| W)) and along v (2πN/(|b| H)); their geometric mean is used. The match
    is exact where texels are square in the world, i.e. |a| W / M = |b| H / N, on the centre line.
    """
    rows, columns = height_shape[:2]
    a, b = mesh.uv_scale
    texel_u = 2 * math.pi * mesh.major / (abs(a) * columns)
    texel_v = 2 * math.pi * mesh.minor / (abs(b) * rows)
    return float(scale) / math.sqrt(texel_u * texel_v)


class BumpDisplacementPair(NamedTuple):
    """The same height map shown two ways, with the same uv, for side-by-side rendering."""

    #: The undisplaced torus (analytic normals and tangents), to carry ``normal_map``.
    bump_mesh: TorusMesh
    #: (H, W, 3) float32 tangent-space unit normals of the height map (OpenGL convention).
    normal_map: np.ndarray
    #: The displaced torus.
    displaced: DisplacedTorus


def bump_and_displacement(
    mesh: TorusMesh, height, *, scale, filter="sobel3", prefilter=True, backend=None, queue=None
) -> BumpDisplacementPair:
    """Bump mapping vs displacement: one height map as a normal map and as moved geometry.

    Parameters
    ----------
    mesh : TorusMesh
    height : (H, W) array_like
    scale : float
        Displacement k; the normal map gets ``bump_strength(mesh, height.shape, scale)``.
    filter : str
        Derivative filter of ``height_to_normal``.
    prefilter : bool
        As for ``displace_torus``.
    backend : {"auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    BumpDisplacementPair
    """
    from .height import height_to_normal

    values = height_values(height)
    strength = bump_strength(mesh, values.shape, scale)
    normal_map = height_to_normal(
        values, strength=strength, filter=filter, border="wrap", y="opengl", backend=backend, queue=queue
    )
    displaced = displace_torus(mesh, values, scale=scale, prefilter=prefilter, backend=backend, queue=queue)
    return BumpDisplacementPair(mesh, normal_map, displaced)
