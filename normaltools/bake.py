"""Baking a detailed mesh's normals into a normal map of a simpler one (high → low), and converting
an existing map between object and tangent space for a mesh.

The chain (docs/conventions.md "Ray casting" bake rays, "Shading (tangent space)"):

1. the low mesh gets its tangent basis (MikkTSpace by default, its vertices split where corners
   differ; or Lengyel's) — the same basis the renderer must use to read the map back;
2. the low mesh is rasterized in uv space with conservative coverage (``kernels/raster.cl`` on
   devices with double precision and 64-bit atomics, else ``reference.bake``'s vectorized NumPy),
   one sample per texel (or ``supersample²``);
3. at each sample the low surface's point P, interpolated normal vN and tangent vT (the shading's
   own interpolation, ``shading.interpolate_surface``) give the ray from ``P + front·n̂`` along
   ``−n̂`` to ``P − rear·n̂`` (n̂ = vN normalized), or from the cage point through P to ``rear``
   beyond it; the one ray caster (``normaltools.raycast``) finds the first hit on the high mesh;
4. the high normal interpolated at the hit is expressed in the low mesh's per-pixel frame by the
   exact inverse of the shading rule (``kernels/bake.cl``, or the NumPy reference), or kept in
   object space;
5. padding: uncovered texels within ``padding`` texels (Chebyshev) of a covered one take its
   value (host NumPy, SciPy's chessboard distance transform: ``normaltools.dilation``).
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from . import runtime
from .choices import BAKE_SPACES, BAKE_TANGENTS  # the bases and spaces a bake offers (re-exported)
from .dilation import dilate
from .errors import InvalidDataError, UsageError
from .frames import Mesh, smooth_normals
from .reference import bake as reference
from .vectors import LENGTH_FLOOR, LENGTH_FLOOR_FLOAT64, normal_field, unit_or

if TYPE_CHECKING:
    from .raycast import BVH
    from .shading import Surface

log = logging.getLogger("normaltools")

__all__ = [
    "miss_hint",
    "BakeResult",
    "BAKE_TANGENTS",
    "BAKE_SPACES",
    "bake_normals",
    "mesh_with_tangents",
    "rasterize_uv",
    "uv_overlaps",
    "object_to_tangent_map",
    "tangent_to_object_map",
    "DEFAULT_DISTANCE",
    "BATCH",
    "change_frame_options",
    "program_variants",
    "MAX_COORDINATE",
    "MIN_EXTENT",
    "check_bake_mesh",
    "check_bake_options",
    "BakeRays",
    "bake_rays",
    "cast_bake_rays",
    "normals_at_hits",
    "reduce_samples",
    "convert_frame",
]

#: Default front and rear distances, as a fraction of the low mesh's bounding-box diagonal.
DEFAULT_DISTANCE = 0.02
#: Samples cast per batch (the progress callback is called after each).
BATCH = 1 << 20


class BakeResult(NamedTuple):
    """What a bake returns; (size, size) maps, row 0 at the top, v up."""

    #: (size, size, 3) float32 unit normals (tangent or object space).
    normals: np.ndarray
    #: (size, size) bool: texels inside the low mesh's uv islands.
    covered: np.ndarray
    #: (size, size) bool: covered texels whose rays hit nothing (flat normal in tangent space,
    #: the low normal in object space).
    missed: np.ndarray
    #: (size, size) float32: the signed hit distance above the low surface along n̂ (front − t;
    #: from a cage, |C − P| − t); 0 where missed or uncovered (and padded like the normals).
    height: np.ndarray

    @property
    def missed_count(self) -> int:
        return int(np.count_nonzero(self.missed))


#: Largest |position| or |uv| of a bake's meshes: MikkTSpace's and the ray cast's float32 products
#: overflow beyond it.
MAX_COORDINATE = 1e18
#: Smallest extent of a bake's low and high meshes (the render's bound, render.scenes.MIN_EXTENT):
#: float32 products of smaller coordinates underflow (a mesh scaled by 1e-37 missed every ray).
MIN_EXTENT = 1e-12


def check_bake_mesh(mesh, role: str) -> None:
    """``InvalidDataError`` (or ``UsageError`` for what is no mesh) for a mesh that cannot take
    ``role`` ("low", "high" or "cage") in a bake: positions and (F, 3) triangles within them,
    finite attributes, coordinates and uv within ±``MAX_COORDINATE``, uv on the low mesh, a
    triangle with an area on the low and high meshes, and one with an area in uv on the low mesh. The command line names the file."""
    _check_mesh(role, mesh, need_uv=role == "low")


def _check_mesh(name, mesh, *, need_uv):
    if not isinstance(mesh, Mesh):
        raise UsageError(f"{name} must be a Mesh, not {type(mesh).__name__}")
    positions = np.asarray(mesh.positions)
    indices = np.asarray(mesh.indices)
    if positions.ndim != 2 or positions.shape[1] != 3 or len(positions) == 0:
        raise InvalidDataError(f"the {name} mesh needs (V, 3) positions")
    if indices.ndim != 2 or indices.shape[1] != 3 or len(indices) == 0 or not np.issubdtype(indices.dtype, np.integer):
        raise InvalidDataError(f"the {name} mesh needs (F, 3) integer indices and at least one triangle")
    if indices.min() < 0 or indices.max() >= len(positions):
        raise InvalidDataError(f"the {name} mesh's indices refer to vertices that do not exist")
    if not np.isfinite(positions).all():
        raise InvalidDataError(f"the {name} mesh's positions contain NaN or infinite values")
    if need_uv and mesh.uv is None:
        raise InvalidDataError(f"the {name} mesh has no uv: it cannot be baked into a texture")
    for attribute in ("normals", "uv"):
        values = getattr(mesh, attribute)
        if values is not None and not np.isfinite(np.asarray(values, np.float64)).all():
            raise InvalidDataError(f"the {name} mesh's {attribute} contain NaN or infinite values")
    for attribute in ("positions", "uv"):
        values = getattr(mesh, attribute)
        if values is not None and np.abs(np.asarray(values, np.float64)).max(initial=0) > MAX_COORDINATE:
            raise InvalidDataError(
                f"the {name} mesh's {attribute} reach beyond ±{MAX_COORDINATE:g}, which "
                "overflows the bake's float32 arithmetic; scale the mesh down"
            )
    if name in ("low", "high"):
        corners = positions.astype(np.float64)[indices]
        areas = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
        if not np.any(areas > 0):
            purpose = "to bake from" if name == "low" else "for the rays to hit"
            raise InvalidDataError(
                f"every one of the {name} mesh's {len(indices):,} triangles has zero area: "
                f"there is no surface {purpose}"
            )
    if name in ("low", "high"):
        used = positions.astype(np.float64)[np.unique(indices)]
        extent = float(np.max(used.max(axis=0) - used.min(axis=0)))
        if extent < MIN_EXTENT:
            raise InvalidDataError(
                f"the {name} mesh is {extent:.3g} across, smaller than the {MIN_EXTENT:g} the "
                "bake's float32 ray cast resolves; scale the meshes up"
            )
    if need_uv:
        uv = np.asarray(mesh.uv, np.float64)[indices]
        uv_areas = np.abs(
            (uv[:, 1, 0] - uv[:, 0, 0]) * (uv[:, 2, 1] - uv[:, 0, 1])
            - (uv[:, 2, 0] - uv[:, 0, 0]) * (uv[:, 1, 1] - uv[:, 0, 1])
        )
        if not np.any(uv_areas > 0):
            raise InvalidDataError(
                f"every one of the {name} mesh's {len(indices):,} triangles has zero area in "
                "uv: no texel is covered, there is nothing to bake"
            )


def mesh_with_tangents(mesh: Mesh, tangents="mikktspace", *, backend=None, queue=None) -> tuple[Mesh, np.ndarray]:
    """``mesh`` with the tangent basis a bake uses, and the map from its vertices to the input's.

    MikkTSpace splits vertices whose corners get different tangents; Lengyel's keeps them.
    Missing normals are computed (area-weighted, welded by position: ``smooth_normals``).
    """
    if tangents not in BAKE_TANGENTS:
        raise UsageError(f"tangents must be one of {', '.join(BAKE_TANGENTS)}, not {tangents!r}")
    if mesh.normals is None:
        mesh = mesh.replace(normals=smooth_normals(mesh.positions, mesh.indices, backend=backend, queue=queue))
    if mesh.uv is None:
        raise InvalidDataError("tangents need uv")
    if tangents == "mikktspace":
        from .mikktspace import mikktspace_mesh

        split, new_to_old, _ = mikktspace_mesh(mesh, backend=backend, queue=queue)
        return split, new_to_old
    with_frames, _ = mesh.with_lengyel_tangents(backend=backend, queue=queue)
    return with_frames, np.arange(mesh.vertex_count)


def rasterize_uv(uv, indices, width, height, *, backend=None, queue=None):
    """Which triangle each texel samples, with conservative coverage, and where.

    The rules are ``reference.bake.rasterize_uv``'s; on OpenCL devices with double precision and
    64-bit atomics ``kernels/raster.cl`` runs them (same decisions), else NumPy.

    Returns ``(triangle (H, W) int32, −1 where uncovered; barycentric (H, W, 2) float64)``.
    """

    def opencl(queue):
        extensions = queue.device.extensions
        if "cl_khr_fp64" not in extensions or "cl_khr_int64_extended_atomics" not in extensions:
            return reference.rasterize_uv(uv, indices, width, height)
        return _rasterize_opencl(queue, uv, indices, width, height)

    return runtime.dispatch(
        backend, queue, opencl=opencl, numpy=lambda: reference.rasterize_uv(uv, indices, width, height)
    )


def uv_overlaps(uv, indices, size, *, chunk=1 << 22) -> int:
    """How many texels of a ``size × size`` map lie in two or more triangles of the uv layout.

    A texel counts when its centre is inside two or more triangles with area in uv, by a
    top-left fill rule: a centre on an edge two triangles share belongs to one of them only,
    so a layout without overlaps counts 0 however its edges run through texel centres. Such a
    texel samples one triangle in a bake (``rasterize_uv``: the lowest index holding the centre)
    and the others' surface is lost there — mirrored halves that share the map on purpose
    overlap wholly. Host NumPy, in blocks of ``chunk`` candidate texels.

    Parameters
    ----------
    uv : (V, 2) array_like
        v up (texel (row, col) has its centre at u = (col + ½)/size, v = 1 − (row + ½)/size).
    indices : (F, 3) array_like of int
    size : int

    Returns
    -------
    int
    """
    uv = np.asarray(uv, np.float64)
    indices = np.asarray(indices, np.int64).reshape(-1, 3)
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
        raise UsageError(f"size must be a whole number of texels >= 1, not {size!r}")
    if indices.size and (indices.min() < 0 or indices.max() >= len(uv)):
        raise InvalidDataError("indices refer to vertices that do not exist")
    pixel = np.stack([uv[:, 0] * size, (1.0 - uv[:, 1]) * size], axis=-1)[indices]  # (F, 3, 2)
    a, b, c = pixel[:, 0], pixel[:, 1], pixel[:, 2]
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    keep = np.isfinite(area) & (area != 0)
    pixel, area = pixel[keep], area[keep]
    low = np.clip(np.ceil(pixel.min(axis=1) - 0.5), 0, size).astype(np.int64)  # first centre ≥ min
    high = np.clip(np.floor(pixel.max(axis=1) - 0.5), -1, size - 1).astype(np.int64)
    columns = np.maximum(high[:, 0] - low[:, 0] + 1, 0)
    rows = np.maximum(high[:, 1] - low[:, 1] + 1, 0)
    counts = columns * rows
    hits = np.zeros(size * size, np.int64)
    ends = np.cumsum(counts)
    begin = 0
    while begin < len(counts):
        stop = int(np.searchsorted(ends, (ends[begin - 1] if begin else 0) + chunk, side="right"))
        stop = max(stop, begin + 1)
        part = slice(begin, stop)
        triangle = np.repeat(np.arange(begin, stop), counts[part])
        offset = np.arange(len(triangle)) - np.repeat(np.cumsum(counts[part]) - counts[part], counts[part])
        row = low[triangle, 1] + offset // np.maximum(columns[triangle], 1)
        col = low[triangle, 0] + offset % np.maximum(columns[triangle], 1)
        point = np.stack([col + 0.5, row + 0.5], axis=-1)
        inside = np.ones(len(triangle), bool)
        orientation = np.sign(area[triangle])
        for k in range(3):
            start, end = pixel[triangle, k], pixel[triangle, (k + 1) % 3]
            # The edge function from the endpoints in a fixed order, so that the two triangles
            # that share an edge get exactly opposite values (no centre in both, none in neither).
            swap = (start[:, 0] > end[:, 0]) | ((start[:, 0] == end[:, 0]) & (start[:, 1] > end[:, 1]))
            first = np.where(swap[:, None], end, start)
            second = np.where(swap[:, None], start, end)
            d = second - first
            value = d[:, 0] * (point[:, 1] - first[:, 1]) - d[:, 1] * (point[:, 0] - first[:, 0])
            value = np.where(swap, -value, value) * orientation
            direction = np.where(swap[:, None], -d, d) * orientation[:, None]
            # Top-left rule: a centre on the edge belongs to the side the edge's direction picks.
            owned = (direction[:, 1] > 0) | ((direction[:, 1] == 0) & (direction[:, 0] < 0))
            inside &= (value > 0) | ((value == 0) & owned)
        hits += np.bincount((row * size + col)[inside], minlength=size * size)
        begin = stop
    return int(np.count_nonzero(hits > 1))


def _rasterize_opencl(queue, uv, indices, width, height):
    import pyopencl.array as cl_array

    tri = np.asarray(uv, np.float64)[np.asarray(indices)]
    pixel = np.stack([tri[..., 0] * width, (1.0 - tri[..., 1]) * height], axis=-1)
    count = len(pixel)
    d_pixel = cl_array.to_device(queue, np.ascontiguousarray(pixel).ravel())
    best = cl_array.to_device(queue, np.full(width * height, np.iinfo(np.uint64).max, np.uint64))
    owner = cl_array.to_device(queue, np.full(width * height, np.iinfo(np.int32).max, np.int32))
    kernel = lambda name: runtime.get_kernel(queue.context, "raster", name, ())  # noqa: E731
    if count:
        kernel("raster_distance")(
            queue, (count,), None, d_pixel.data, np.int32(count), np.int32(width), np.int32(height), best.data
        )
        kernel("raster_owner")(
            queue,
            (count,),
            None,
            d_pixel.data,
            np.int32(count),
            np.int32(width),
            np.int32(height),
            best.data,
            owner.data,
        )
    triangle = cl_array.empty(queue, width * height, np.int32)
    barycentric = cl_array.empty(queue, 2 * width * height, np.float64)
    kernel("raster_sample")(
        queue,
        (width, height),
        None,
        d_pixel.data,
        np.int32(width),
        np.int32(height),
        owner.data,
        triangle.data,
        barycentric.data,
    )
    return triangle.get().reshape(height, width), barycentric.get().reshape(height, width, 2)


def _samples(mesh, size, supersample, backend, queue):
    """Rasterize at ``size·supersample`` and interpolate the low surface (shading's rule)."""
    from .raycast import Hits

    fine = size * supersample
    triangle, barycentric = rasterize_uv(mesh.uv, mesh.indices, fine, fine, backend=backend, queue=queue)
    flat_triangle = triangle.reshape(-1)
    hits = Hits(np.zeros(flat_triangle.shape, np.float32), flat_triangle, barycentric.reshape(-1, 2).astype(np.float32))
    return triangle, barycentric, hits


def _per_texel(queue, low_normal, low_tangent, hits, high, object_space):
    """Step 4 on the device: (R, 3) float32 normals and (R,) uint8 flags."""
    import pyopencl.array as cl_array

    count = len(low_normal)
    if count == 0:
        return np.zeros((0, 3), np.float32), np.zeros(0, np.uint8)

    def put(a, dtype: type = np.float32):
        return cl_array.to_device(queue, np.ascontiguousarray(a, dtype=dtype).ravel())

    out = cl_array.empty(queue, 3 * count, np.float32)
    flags = cl_array.empty(queue, count, np.uint8)
    kernel = runtime.get_kernel(queue.context, "bake", "bake_texels", ())
    kernel(
        queue,
        (count,),
        None,
        put(low_normal).data,
        put(low_tangent).data,
        put(hits.triangle, np.int32).data,
        put(hits.barycentric).data,
        put(high.normals).data,
        put(high.indices, np.int32).data,
        np.uint32(count),
        np.int32(1 if object_space else 0),
        out.data,
        flags.data,
    )
    return out.get().reshape(-1, 3), flags.get()


def _per_texel_reference(low_normal, low_tangent, hits, high, object_space):
    count = len(low_normal)
    hit = hits.triangle >= 0
    vn = np.asarray(low_normal, np.float64)
    unit_vn = unit_or(vn, floor=LENGTH_FLOOR_FLOAT64)
    nh, bad = reference.high_normals_at(high.normals, high.indices, hits.triangle, hits.barycentric)
    nh[bad] = unit_vn[bad]
    flags = np.where(hit, 0, 1).astype(np.uint8)
    flags[hit & bad] |= 2
    if object_space:
        result = np.where(hit[:, None], nh, unit_vn).astype(np.float32)
    else:
        converted, singular = reference.object_to_tangent(nh, low_normal, low_tangent[:, :3], low_tangent[:, 3])
        result = np.where(hit[:, None], converted, np.array([0, 0, 1], np.float32))
        flags[hit & singular] |= 2
    return result.reshape(count, 3).astype(np.float32), flags


def bake_normals(
    low: Mesh,
    high: Mesh,
    size,
    *,
    tangents="mikktspace",
    front=None,
    rear=None,
    cage=None,
    space="tangent",
    supersample=1,
    padding=4,
    progress=None,
    backend=None,
    queue=None,
) -> BakeResult:
    """Bake ``high``'s normals into a ``size × size`` normal map of ``low``.

    Parameters
    ----------
    low : Mesh
        The mesh the map is for: positions, indices, uv (v up); normals (computed, area-weighted,
        when missing). Its tangents are recomputed with ``tangents``.
    high : Mesh
        The detailed surface: positions, indices, normals (computed when missing); no uv needed.
    size : int
        Map width and height in texels.
    tangents : {"mikktspace", "lengyel"}
        The basis of the map; render it with the same one.
    front, rear : float, optional
        The ray runs from ``P + front·n̂`` to ``P − rear·n̂``; default 2 % of the low mesh's
        bounding-box diagonal each. With ``cage``, ``rear`` is the distance beyond P.
    cage : Mesh, optional
        The low mesh pushed outward (same vertices and triangles as ``low``): rays start at the
        cage point and run through P.
    space : {"tangent", "object"}
        Express the normal in the low mesh's per-pixel frame, or leave it in object space.
    supersample : int
        ``supersample²`` samples per texel, averaged and renormalized.
    padding : int
        Texels of dilation around the islands (Chebyshev distance); 0 for none.
    progress : callable, optional
        ``progress(done, total)`` after each batch of rays.
    backend : {"auto", "opencl", "numpy"}, optional
        Where rays are cast and the per-texel frame change runs.
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    BakeResult
    """
    front, rear = check_bake_options(
        low, high, size, front=front, rear=rear, cage=cage, space=space, supersample=supersample, padding=padding
    )

    def bake(kind, queue):
        rays = bake_rays(
            low,
            high,
            size,
            tangents=tangents,
            front=front,
            rear=rear,
            cage=cage,
            supersample=supersample,
            backend=kind,
            queue=queue,
        )
        count = len(rays.selected)
        values = np.zeros((count, 3), np.float32)
        flags = np.zeros(count, np.uint8)
        distance = np.zeros(count, np.float32)
        for part, hits in cast_bake_rays(rays, backend=kind, queue=queue):
            values[part], flags[part] = normals_at_hits(rays, part, hits, space == "object", kind, queue)
            distance[part] = np.where(hits.triangle >= 0, rays.start[part] - hits.t, 0)
            if progress is not None:
                progress(part.stop, count)
        fine = size * supersample
        fine_normals = np.zeros((fine * fine, 3), np.float32)
        fine_normals[rays.selected] = values
        fine_missed = np.zeros(fine * fine, bool)
        fine_missed[rays.selected] = (flags & 1) != 0
        fine_height = np.zeros(fine * fine, np.float32)
        fine_height[rays.selected] = distance
        fine_covered = (rays.triangle >= 0).reshape(-1)
        covered, normals, missed, height = reduce_samples(
            fine_covered, fine_normals, fine_missed, fine_height, size, supersample
        )
        flat = np.array([0, 0, 1], np.float32)
        normals, _ = dilate(normals, covered, padding, flat)
        height, _ = dilate(height, covered, padding, np.float32(0))
        return BakeResult(normals.astype(np.float32), covered, missed, height.astype(np.float32))

    result = runtime.dispatch(
        backend, queue, opencl=lambda queue: bake("opencl", queue), numpy=lambda: bake("numpy", None)
    )
    if result.missed_count:
        log.warning("%s", miss_hint(result, front=None if cage is not None else front, rear=rear))
    return result


def check_bake_options(low, high, size, *, front, rear, cage, space, supersample, padding) -> tuple[float, float]:
    """Every check of a bake's meshes and options (``bake_normals``, ``bake_maps``), before any
    work; returns ``(front, rear)`` with their defaults (``DEFAULT_DISTANCE``) filled in."""
    _check_mesh("low", low, need_uv=True)
    _check_mesh("high", high, need_uv=False)
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or not 1 <= size <= 16384:
        raise UsageError(f"size must be a whole number of texels in 1..16384, not {size!r}")
    if isinstance(supersample, bool) or not isinstance(supersample, (int, np.integer)) or not 1 <= supersample <= 8:
        raise UsageError(f"supersample must be a whole number in 1..8, not {supersample!r}")
    if isinstance(padding, bool) or not isinstance(padding, (int, np.integer)) or padding < 0:
        raise UsageError(f"padding must be a whole number >= 0, not {padding!r}")
    if space not in BAKE_SPACES:
        raise UsageError(f"space must be one of {', '.join(BAKE_SPACES)}, not {space!r}")
    if cage is not None:
        _check_mesh("cage", cage, need_uv=False)
        if np.asarray(cage.positions).shape != np.asarray(low.positions).shape or not np.array_equal(
            np.asarray(cage.indices), np.asarray(low.indices)
        ):
            raise InvalidDataError("the cage must have the low mesh's vertices and triangles")
        if front is not None:
            raise UsageError("give either a cage or front (rear applies to both)")
    positions = np.asarray(low.positions, np.float64)
    diagonal = float(np.linalg.norm(positions.max(axis=0) - positions.min(axis=0)))
    default = DEFAULT_DISTANCE * diagonal
    front = default if front is None else front
    rear = default if rear is None else rear
    for name, value in (("front", front), ("rear", rear)):
        if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value >= 0):
            raise UsageError(f"{name} must be a finite distance >= 0, not {value!r}")
    if front + rear <= 0:
        raise UsageError("front + rear must be positive: the rays would have no length")
    return front, rear


class BakeRays(NamedTuple):
    """What every map of one bake shares: the low mesh in its frames, the raster, the low surface
    at each covered sample and the bake ray from it (``bake_rays``; cast by ``cast_bake_rays``)."""

    #: The low mesh with the tangents the maps are in (MikkTSpace-split) and its normals.
    low: Mesh
    #: The high mesh with float32 normals (computed when missing) and int32 indices.
    high: Mesh
    #: ``low``'s vertex → the input low mesh's vertex.
    new_to_old: np.ndarray
    #: (fine, fine) int32: the low triangle each sample lies in, −1 uncovered (fine = size · supersample).
    triangle: np.ndarray
    #: (R,) indices into the flattened raster of the covered samples, the rays' order.
    selected: np.ndarray
    #: The low surface (``shading.Surface``: position, normal, tangent) at each covered sample.
    surface: Surface
    #: (R, 3) float32 ray origins and unit directions; (R,) float32 start (the distance from the
    #: origin to the low surface) and tmax.
    origins: np.ndarray
    directions: np.ndarray
    start: np.ndarray
    tmax: np.ndarray
    #: The high mesh's BVH (``raycast.build``).
    bvh: BVH


def bake_rays(low, high, size, *, tangents, front, rear, cage, supersample, backend, queue) -> BakeRays:
    """Steps 1–3 of the bake, up to the rays (not cast): checked options in, ``BakeRays`` out.
    ``backend`` is "opencl" or "numpy" (``runtime.dispatch`` chose it)."""
    from .raycast import build
    from .shading import interpolate_surface

    compute = {"backend": backend, "queue": queue}
    detailed = high
    low_frames, new_to_old = mesh_with_tangents(low, tangents, **compute)
    if detailed.normals is None:
        detailed = detailed.replace(normals=smooth_normals(detailed.positions, detailed.indices, **compute))
    detailed = detailed.replace(
        normals=np.asarray(detailed.normals, np.float32), indices=np.asarray(detailed.indices, np.int32)
    )
    triangle, _, samples = _samples(low_frames, size, supersample, backend, queue)
    selected = np.flatnonzero(samples.triangle >= 0)
    surface = interpolate_surface(
        low_frames,
        samples._replace(
            t=samples.t[selected], triangle=samples.triangle[selected], barycentric=samples.barycentric[selected]
        ),
        **compute,
    )
    normal = np.asarray(surface.normal, np.float32)
    unit = unit_or(normal, floor=LENGTH_FLOOR)
    point = np.asarray(surface.position, np.float32)
    if cage is None:
        origins = point + np.float32(front) * unit
        directions = -unit
        start = np.full(len(point), front, np.float32)
    else:
        cage_mesh = low_frames.replace(positions=np.asarray(cage.positions, np.float32)[new_to_old])
        cage_point = np.asarray(
            interpolate_surface(
                cage_mesh.replace(normals=low_frames.normals),
                samples._replace(
                    triangle=samples.triangle[selected],
                    barycentric=samples.barycentric[selected],
                    t=samples.t[selected],
                ),
                **compute,
            ).position,
            np.float32,
        )
        inward = point - cage_point
        start = np.linalg.norm(inward, axis=1).astype(np.float32)
        directions = unit_or(inward, -unit, min_length=0.0, floor=LENGTH_FLOOR)
        origins = cage_point
    tmax = start + np.float32(rear)
    bvh = build(detailed.positions, detailed.indices, **compute)
    return BakeRays(
        low_frames, detailed, new_to_old, triangle, selected, surface, origins, directions, start, tmax, bvh
    )


def cast_bake_rays(rays: BakeRays, *, backend, queue):
    """The nearest hits of the bake rays, ``BATCH`` at a time: yields ``(part, Hits)``, ``part``
    a slice of the covered samples (one batch when there are none)."""
    from .raycast import cast

    count = len(rays.selected)
    for begin in range(0, max(count, 1), BATCH):
        part = slice(begin, min(count, begin + BATCH))
        hits = cast(
            rays.bvh, rays.origins[part], rays.directions[part], tmax=rays.tmax[part], backend=backend, queue=queue
        )
        yield part, hits


def normals_at_hits(rays: BakeRays, part, hits, object_space, backend, queue):
    """Step 4 for a batch: (R, 3) float32 normals (the low frame's, or object space) and (R,)
    uint8 flags (1 missed, 2 singular), ``kernels/bake.cl`` or the NumPy reference."""
    surface = rays.surface
    if backend == "numpy":
        return _per_texel_reference(surface.normal[part], surface.tangent[part], hits, rays.high, object_space)
    return _per_texel(queue, surface.normal[part], surface.tangent[part], hits, rays.high, object_space)


def miss_hint(result: BakeResult, *, front, rear) -> str:
    """One line on a bake's misses: how many, the distances their rays covered, the range of
    the hits' heights (``result.height``) and which distance to raise when the hits reach it
    (3/4 of the way or more: the high surface likely goes on past it). ``front`` None: the rays
    started on a cage."""
    missed, covered = result.missed_count, int(np.count_nonzero(result.covered))
    start = "the cage" if front is None else f"{front:.4g} above"
    line = (
        f"{missed:,} of {covered:,} covered texels missed the high mesh (rays from {start} to {rear:.4g} "
        "below the low surface)"
    )
    heights = result.height[result.covered & ~result.missed]
    if heights.size == 0:
        wider = f"--rear {4 * rear:.4g}" + ("" if front is None else f" --front {4 * front:.4g}")
        return f"{line}; no ray hit: is the high mesh where the low one is? try {wider}"
    low, high = float(heights.min()), float(heights.max())
    line += f"; the hits lie {low:+.4g} … {high:+.4g} from it"
    raise_ = []
    if front is not None and high >= 0.75 * front:
        raise_.append(f"--front {2 * max(front, high):.4g}")
    if -low >= 0.75 * rear:
        raise_.append(f"--rear {2 * max(rear, -low):.4g}")
    if front is None and not raise_ and high >= 0:
        return f"{line}: the misses may lie outside the cage; give a larger cage or a larger --rear"
    if raise_:
        return f"{line}, up to the limit: try {' '.join(raise_)}"
    return f"{line}, well inside both distances: the misses look like holes in the high mesh"


def reduce_samples(covered, normals, missed, height, size, s):
    """Average ``s × s`` blocks: covered where any sample is; normals renormalized."""
    shape = (size, s, size, s)
    c = covered.reshape(shape)
    count = c.sum(axis=(1, 3))
    covered_out = count > 0
    n = (normals.reshape(*shape, 3) * c[..., None]).sum(axis=(1, 3))
    n = unit_or(n, np.array([0, 0, 1], np.float32), min_length=0.0, floor=LENGTH_FLOOR)
    hit = c & ~missed.reshape(shape)
    hits = hit.sum(axis=(1, 3))
    missed_out = covered_out & (hits == 0)
    h = (height.reshape(shape) * hit).sum(axis=(1, 3)) / np.maximum(hits, 1)
    n[~covered_out] = (0, 0, 1)
    return covered_out, n.astype(np.float32), missed_out, h.astype(np.float32)


def _checked_map(normal_map, mesh):
    normal_map = normal_field(normal_map, floats_only=False)
    _check_mesh("mesh", mesh, need_uv=True)
    return normal_map


def _change_frame(normal_map, mesh, tangents, to_object, backend, queue):
    normal_map = _checked_map(normal_map, mesh)
    return runtime.dispatch(
        backend,
        queue,
        numpy=lambda: _changed_frame(normal_map, mesh, tangents, to_object, "numpy", None),
        opencl=lambda queue: _changed_frame(normal_map, mesh, tangents, to_object, "opencl", queue),
    )


def _changed_frame(normal_map, mesh, tangents, to_object, kind, queue):
    from .raycast import Hits
    from .shading import interpolate_surface

    framed, _ = mesh_with_tangents(mesh, tangents, backend=kind, queue=queue)
    height, width = normal_map.shape[:2]
    triangle, barycentric = rasterize_uv(framed.uv, framed.indices, width, height, backend=kind, queue=queue)
    selected = np.flatnonzero(triangle.reshape(-1) >= 0)
    hits = Hits(
        np.zeros(len(selected), np.float32),
        triangle.reshape(-1)[selected],
        barycentric.reshape(-1, 2)[selected].astype(np.float32),
    )
    surface = interpolate_surface(framed, hits, backend=kind, queue=queue)
    covered = triangle >= 0
    values = normal_map.reshape(-1, 3)[selected]
    converted = convert_frame(values, surface.normal, surface.tangent, to_object, kind, queue)
    result = normal_map.copy().reshape(-1, 3)
    result[selected] = converted
    return result.reshape(normal_map.shape), covered


def convert_frame(values, normal, tangent, to_object, kind, queue) -> np.ndarray:
    """(R, 3) vectors between object space and the low frame given by the interpolated ``normal``
    (R, 3) and ``tangent`` (R, 4): ``kernels/bake.cl`` ``change_frame`` (the same ``to_tangent``
    as the bake's own kernel) or the NumPy reference. Returns (R, 3) float32."""
    if kind == "numpy":
        convert = reference.tangent_to_object if to_object else reference.object_to_tangent
        converted, _ = convert(values, normal, tangent[:, :3], tangent[:, 3])
    else:
        import pyopencl.array as cl_array

        count = len(values)
        put = lambda a: cl_array.to_device(queue, np.ascontiguousarray(a, dtype=np.float32).ravel())  # noqa: E731
        out = cl_array.empty(queue, max(1, 3 * count), np.float32)
        flags = cl_array.empty(queue, max(1, count), np.uint8)
        options = change_frame_options(to_object)
        if count:
            runtime.get_kernel(queue.context, "bake", "change_frame", options)(
                queue,
                (count,),
                None,
                put(values).data,
                put(normal).data,
                put(tangent).data,
                np.uint32(count),
                out.data,
                flags.data,
            )
        converted = out.get()[: 3 * count].reshape(-1, 3)
    return np.asarray(converted, np.float32)


def change_frame_options(to_object: bool) -> tuple[str, ...]:
    """The build options of ``kernels/bake.cl`` for the frame change of a map, either way (the
    bake's own kernel takes none)."""
    return runtime.build_options({"TO_OBJECT": None} if to_object else {})


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant this module can build: the rasterizer's and the bake's."""
    return [
        ("raster", ()),
        *[
            ("bake", options)
            for options in dict.fromkeys(change_frame_options(to_object) for to_object in (False, True))
        ],
    ]


def object_to_tangent_map(normal_map, mesh: Mesh, *, tangents="mikktspace", backend=None, queue=None):
    """An object-space normal map of ``mesh`` expressed in its per-pixel tangent frames.

    Returns ``(map (H, W, 3) float32, covered (H, W) bool)``; uncovered texels are unchanged.
    The exact inverse of ``tangent_to_object_map`` (a round trip returns the map within float32
    rounding, well inside 8-bit quantization).
    """
    return _change_frame(normal_map, mesh, tangents, False, backend, queue)


def tangent_to_object_map(normal_map, mesh: Mesh, *, tangents="mikktspace", backend=None, queue=None):
    """A tangent-space normal map of ``mesh`` turned into object space by the shading rule.

    Returns ``(map (H, W, 3) float32, covered (H, W) bool)``; uncovered texels are unchanged.
    """
    return _change_frame(normal_map, mesh, tangents, True, backend, queue)
