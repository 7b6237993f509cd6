"""Baking the texture set of a high/low pair: every map of ``choices.BAKE_MAPS`` from one cast of
the bake rays (docs/bake.md "The texture set").

The bake rays are the normal map's (``normaltools.bake``: the raster, the low surface, the ray
from ``front`` above to ``rear`` below, the nearest hit on HIGH); they are cast once, and each
map is a function of the hit, computed where it is asked for:

- normal, world-normal: the high vertex normals interpolated at the hit (``kernels/bake.cl``),
  in the low frame or in object space;
- height: the signed hit distance above the low surface (``bake_normals``' ``height``);
- position: the hit point (HIGH's positions interpolated with the hit's barycentrics)
  normalized per axis to HIGH's axis-aligned bounding box, ``(p − lower) / (upper − lower)``
  (0.5 on an axis of no extent);
- curvature, cavity: HIGH's vertex mean curvature (``surface_curvature.vertex_mean_curvature``)
  interpolated at the hit, and ``cavity_from_curvature`` of it;
- id: the hit triangle's group (``Mesh.groups``), coloured by ``group_colours``;
- ao, bent, thickness: rays from the hit point about the high normal there
  (``normaltools.occlusion``), the bent normal then expressed in the low frame by the bake's own
  object → tangent conversion (``bake.convert_frame``, the ``to_tangent`` of ``bake_texels``).

Each map has a value for texels whose bake ray missed HIGH (``MISS_VALUES``) and for texels
beyond the padding, and is supersampled and padded as the normal map is: unit-vector maps
(normal, world-normal, bent) average their covered samples and renormalize; the other maps
average the samples that hit (the miss value where none did; position: the low surface point
then); id takes the most frequent group of the texel's hits (the lowest on ties), so an id map
holds palette colours only.
"""

from __future__ import annotations

import colorsys
import logging
import time
from typing import NamedTuple

import numpy as np

from . import runtime
from .bake import (
    BakeResult,
    bake_rays,
    cast_bake_rays,
    check_bake_options,
    convert_frame,
    miss_hint,
    normals_at_hits,
    reduce_samples,
)
from .choices import BAKE_MAPS
from .dilation import dilate
from .errors import UsageError
from .frames import Mesh
from .vectors import LENGTH_FLOOR, unit_or

log = logging.getLogger("normaltools")

__all__ = ["BakedMaps", "bake_maps", "group_colours", "KELLY_COLOURS", "MISS_VALUES", "OCCLUSION_MAPS"]

#: The maps that cast rays of their own from the hit points (``normaltools.occlusion``).
OCCLUSION_MAPS = ("ao", "bent", "thickness")

#: What a covered texel whose bake ray missed HIGH holds, per map, and why (docs/bake.md). The
#: same value fills texels beyond the padding.
MISS_VALUES = {
    "normal": "(0, 0, 1) in tangent space (flat), the low normal in object space: no detail",
    "height": "0: on the low surface",
    "ao": "1: nothing occludes what is not there",
    "bent": "as the normal map: flat in tangent space, the low normal in object space",
    "thickness": "1: as a ray that finds no surface within the distance",
    "curvature": "0: flat",
    "cavity": "0.5: flat",
    "position": "the low surface point, normalized to HIGH's box and clipped to [0, 1]",
    "world-normal": "the low surface's unit normal",
    "id": "black (0, 0, 0), which no group's colour is",
}


class BakedMaps(NamedTuple):
    """What ``bake_maps`` returns: one field per map of ``choices.BAKE_MAPS`` (None where not
    asked), (size, size) arrays, row 0 at the top, v up, float32."""

    #: (size, size, 3) unit normals, tangent or object space (``bake_normals``' ``normals``).
    normal: np.ndarray | None
    #: (size, size) in [0, 1]: the fraction of cosine-weighted hemisphere rays that escape.
    ao: np.ndarray | None
    #: (size, size, 3) unit bent normals, in the normal map's space.
    bent: np.ndarray | None
    #: (size, size) in [0, 1]: ``cavity_from_curvature(curvature, cavity_scale)``.
    cavity: np.ndarray | None
    #: (size, size) signed mean curvature in 1/length (a sphere of radius R: +1/R).
    curvature: np.ndarray | None
    #: (size, size) in [0, 1]: the inward rays' mean distance (misses counted as ``ao_distance``)
    #: divided by ``ao_distance``.
    thickness: np.ndarray | None
    #: (size, size, 3) in [0, 1]: the hit point normalized per axis to ``position_box``.
    position: np.ndarray | None
    #: (size, size, 3) unit object-space normals of HIGH.
    world_normal: np.ndarray | None
    #: (size, size) signed hit distance above the low surface (``bake_normals``' ``height``).
    height: np.ndarray | None
    #: (size, size, 3) in [0, 1]: each texel's group colour (``group_colours``), black at misses.
    id: np.ndarray | None
    #: (size, size) int32: the group itself, −1 at misses and beyond the padding (with ``id``).
    id_groups: np.ndarray | None
    #: (size, size) bool: texels inside the low mesh's uv islands.
    covered: np.ndarray
    #: (size, size) bool: covered texels whose bake rays all missed HIGH.
    missed: np.ndarray
    #: The low mesh with the tangents (and split vertices) the tangent-space maps are in.
    mesh: Mesh
    #: ((3,), (3,)) float64: HIGH's axis-aligned bounding box (``position``'s 0 and 1); None
    #: when position was not asked.
    position_box: tuple[np.ndarray, np.ndarray] | None
    #: The AO and thickness rays' distance, count and seed (None when neither was asked).
    ao_distance: float | None
    ao_rays: int
    ao_seed: int
    #: The length at which ``cavity`` saturates (None when not asked).
    cavity_scale: float | None
    #: The group names of ``id`` (``Mesh.group_names``; None where HIGH names none).
    group_names: tuple[str, ...] | None
    #: Seconds per map (its own work after the shared ray cast) and "rays" for the cast.
    seconds: dict

    @property
    def missed_count(self) -> int:
        return int(np.count_nonzero(self.missed))

    def get(self, name: str):
        """The map named as in ``BAKE_MAPS`` ("world-normal" → ``world_normal``)."""
        return getattr(self, name.replace("-", "_"))


#: The first groups' colours: Kelly's colours of maximum contrast (Kelly 1965, "Twenty-two colors
#: of maximum contrast"), less black and olive green (too near the miss colour), white last.
KELLY_COLOURS = (
    "F3C300 875692 F38400 A1CAF1 BE0032 C2B280 848482 008856 E68FAC 0067A5 "
    "F99379 604E97 F6A600 B3446C DCD300 882D17 8DB600 654522 E25822 F2F3F4"
).split()


def group_colours(count: int) -> np.ndarray:
    """(count, 3) float32 colours in [0, 1] for groups 0 … count − 1: ``KELLY_COLOURS`` for the
    first 20 (any two of the first 12 at least 0.157 apart in RGB, 40 8-bit codes), then hues
    stepped by the golden ratio at two levels of value; none black (the miss colour), and a
    group's colour does not depend on the count."""
    rows: list = [[int(code[i : i + 2], 16) / 255 for i in (0, 2, 4)] for code in KELLY_COLOURS[:count]]
    golden = (np.sqrt(5.0) - 1.0) / 2.0
    for group in range(len(rows), count):
        rows.append(colorsys.hsv_to_rgb((group * golden) % 1.0, 0.7, (0.95, 0.7)[group % 2]))
    return np.array(rows, np.float32).reshape(count, 3)


def _parse_maps(maps) -> tuple[str, ...]:
    if isinstance(maps, str):
        maps = (maps,)
    maps = tuple(maps)
    unknown = [name for name in maps if name not in BAKE_MAPS]
    if unknown or not maps:
        raise UsageError(
            f"maps must name some of {', '.join(BAKE_MAPS)}, not {', '.join(map(repr, unknown)) or 'none'}"
        )
    return tuple(dict.fromkeys(maps))


def _check_number(name, value, *, integer, minimum, allow_none=False):
    if value is None and allow_none:
        return
    kinds = (int, np.integer) if integer else (int, float, np.integer, np.floating)
    if isinstance(value, bool) or not isinstance(value, kinds) or not np.isfinite(value) or value < minimum:
        wanted = "a whole number" if integer else "a finite number"
        raise UsageError(f"{name} must be {wanted} >= {minimum:g}, not {value!r}")


def _check_groups(high: Mesh):
    if high.groups is None:
        return
    groups = np.asarray(high.groups)
    if groups.shape != (high.triangle_count,) or not np.issubdtype(groups.dtype, np.integer):
        raise UsageError(
            f"the high mesh's groups must be ({high.triangle_count},) integers, not {groups.dtype} {groups.shape}"
        )
    if groups.size and groups.min() < 0:
        raise UsageError("the high mesh's groups must be 0 or more")


def bake_maps(
    low: Mesh,
    high: Mesh,
    size,
    *,
    maps=("normal",),
    ao_rays=64,
    ao_distance=None,
    ao_seed=0,
    cavity_scale=None,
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
) -> BakedMaps:
    """Bake the maps named in ``maps`` of ``high`` onto ``low``, from one cast of the bake rays.

    Parameters
    ----------
    low, high, size, tangents, front, rear, cage, space, supersample, padding, backend, queue
        As ``bake.bake_normals``; ``space`` is the space of ``normal`` and ``bent``.
    maps : sequence of str
        Names of ``choices.BAKE_MAPS`` (module docstring; docs/bake.md).
    ao_rays : int
        Rays per hit point of ``ao``, ``bent`` and ``thickness`` (1 or more).
    ao_distance : float, optional
        How far those rays look; default ``occlusion.default_distance`` of HIGH's positions.
    ao_seed : int
        The seed of their directions: the same seed, the same maps.
    cavity_scale : float, optional
        The length at which ``cavity`` saturates; default ``default_cavity_scale`` of HIGH.
    progress : callable, optional
        ``progress(done, total)`` as the work goes: the bake rays, then the occlusion rays.

    Returns
    -------
    BakedMaps
    """
    maps = _parse_maps(maps)
    front, rear = check_bake_options(
        low, high, size, front=front, rear=rear, cage=cage, space=space, supersample=supersample, padding=padding
    )
    _check_number("ao_rays", ao_rays, integer=True, minimum=1)
    _check_number("ao_seed", ao_seed, integer=True, minimum=0)
    _check_number("ao_distance", ao_distance, integer=False, minimum=0, allow_none=True)
    if ao_distance is not None and not ao_distance > 0:
        raise UsageError(f"ao_distance must be positive, not {ao_distance!r}")
    _check_number("cavity_scale", cavity_scale, integer=False, minimum=0, allow_none=True)
    if cavity_scale is not None and not cavity_scale > 0:
        raise UsageError(f"cavity_scale must be positive, not {cavity_scale!r}")
    _check_groups(high)
    options = {
        "maps": maps,
        "size": size,
        "tangents": tangents,
        "front": front,
        "rear": rear,
        "cage": cage,
        "space": space,
        "supersample": supersample,
        "padding": padding,
        "ao_rays": int(ao_rays),
        "ao_distance": ao_distance,
        "ao_seed": int(ao_seed),
        "cavity_scale": cavity_scale,
        "progress": progress,
    }
    result = runtime.dispatch(
        backend,
        queue,
        opencl=lambda queue: _bake(low, high, options, "opencl", queue),
        numpy=lambda: _bake(low, high, options, "numpy", None),
    )
    result, height = result
    if result.missed_count:
        summary = BakeResult(np.zeros((*height.shape, 3), np.float32), result.covered, result.missed, height)
        log.warning("%s", miss_hint(summary, front=None if cage is not None else front, rear=rear))
    return result


def _interpolate(values, indices, hits_triangle, barycentric):
    """``values`` (V, ...) of HIGH interpolated at hits with weights (1 − b1 − b2, b1, b2), float64."""
    corners = np.asarray(indices)[np.maximum(hits_triangle, 0)]
    b = np.asarray(barycentric, np.float64)
    v = np.asarray(values, np.float64)[corners]
    shape = (-1,) + (1,) * (v.ndim - 2)
    b1, b2 = b[:, 0].reshape(shape), b[:, 1].reshape(shape)
    return (1 - b1 - b2) * v[:, 0] + b1 * v[:, 1] + b2 * v[:, 2]


def _high_box(high: Mesh):
    used = np.asarray(high.positions, np.float64)[np.unique(np.asarray(high.indices))]
    return used.min(axis=0), used.max(axis=0)


def _normalized(points, box):
    lower, upper = box
    extent = upper - lower
    with np.errstate(invalid="ignore", divide="ignore"):
        scaled = np.where(extent > 0, (points - lower) / np.where(extent > 0, extent, 1.0), 0.5)
    return np.clip(scaled, 0.0, 1.0)


def _mean_of_hits(values, covered, hit, size, s):
    """Average ``s × s`` blocks of (fine², C) ``values`` over the samples that hit, or over the
    covered samples (their miss values) where none did; float32 (size, size, C)."""
    channels = values.shape[1]
    shape = (size, s, size, s)
    v = values.reshape(*shape, channels).astype(np.float64)
    h = hit.reshape(shape)
    c = covered.reshape(shape)
    hits = h.sum(axis=(1, 3))
    cover = c.sum(axis=(1, 3))
    by_hits = (v * h[..., None]).sum(axis=(1, 3)) / np.maximum(hits, 1)[..., None]
    by_cover = (v * c[..., None]).sum(axis=(1, 3)) / np.maximum(cover, 1)[..., None]
    return np.where((hits > 0)[..., None], by_hits, by_cover).astype(np.float32)


def _majority(groups, size, s):
    """The most frequent group of each ``s × s`` block of (fine²,) ``groups`` (−1: none), the
    lowest on ties; −1 where the block holds none."""
    blocks = groups.reshape(size, s, size, s).transpose(0, 2, 1, 3).reshape(size, size, s * s).astype(np.int64)
    none = np.iinfo(np.int64).max
    ordered = np.sort(np.where(blocks < 0, none, blocks), axis=2)
    index = np.arange(s * s)
    starts = np.ones(ordered.shape, bool)
    starts[..., 1:] = ordered[..., 1:] != ordered[..., :-1]
    run_start = np.maximum.accumulate(np.where(starts, index, 0), axis=2)
    run_length = np.where(ordered == none, 0, index - run_start + 1)
    best = np.argmax(run_length, axis=2)  # the first longest run: the lowest group among equals
    chosen = np.take_along_axis(ordered, best[..., None], axis=2)[..., 0]
    return np.where(chosen == none, -1, chosen).astype(np.int32)


def _bake(low, high, options, kind, queue) -> tuple[BakedMaps, np.ndarray]:
    """The bake on one backend: the maps, and the height map (for ``miss_hint``)."""
    maps = options["maps"]
    size, s, padding = options["size"], options["supersample"], options["padding"]
    object_space = options["space"] == "object"
    progress = options["progress"]
    compute = {"backend": kind, "queue": queue}
    seconds = {}
    clock = time.perf_counter()
    rays = bake_rays(
        low,
        high,
        size,
        tangents=options["tangents"],
        front=options["front"],
        rear=options["rear"],
        cage=options["cage"],
        supersample=s,
        **compute,
    )
    detailed = rays.high
    count = len(rays.selected)
    wants = set(maps)
    occlusion_passes = int(bool(wants & {"ao", "bent"})) + int("thickness" in wants)
    total = count * (1 + occlusion_passes)
    box = _high_box(detailed) if "position" in wants else None
    need_point = bool(wants & {"position", *OCCLUSION_MAPS})
    need_world = bool(wants & {"world-normal", *OCCLUSION_MAPS})
    curvature_at_vertices = None
    if wants & {"curvature", "cavity"}:
        from .surface_curvature import vertex_mean_curvature

        curvature_at_vertices = vertex_mean_curvature(detailed.positions, detailed.indices, detailed.normals)

    # Per-sample values of every asked-for map, in the covered samples' order.
    triangle = np.full(count, -1, np.int32)
    samples = {}
    if "normal" in wants:
        samples["normal"] = np.zeros((count, 3), np.float32)
    flags = np.zeros(count, np.uint8)
    samples["height"] = np.zeros(count, np.float32)  # always: miss_hint reads it
    if need_world:
        samples["world-normal"] = np.zeros((count, 3), np.float32)
    if need_point:
        samples["point"] = np.zeros((count, 3), np.float64)
    if curvature_at_vertices is not None:
        samples["curvature"] = np.zeros(count, np.float64)
    for part, hits in cast_bake_rays(rays, **compute):
        hit = hits.triangle >= 0
        triangle[part] = hits.triangle
        if "normal" in wants:
            samples["normal"][part], flags[part] = normals_at_hits(rays, part, hits, object_space, kind, queue)
        samples["height"][part] = np.where(hit, rays.start[part] - hits.t, 0)
        if need_world:
            samples["world-normal"][part], world_flags = normals_at_hits(rays, part, hits, True, kind, queue)
            if "normal" not in wants:
                flags[part] = world_flags
        if need_point:
            samples["point"][part] = np.where(
                hit[:, None],
                _interpolate(detailed.positions, detailed.indices, hits.triangle, hits.barycentric),
                rays.surface.position[part],
            )
        if curvature_at_vertices is not None:
            samples["curvature"][part] = np.where(
                hit, _interpolate(curvature_at_vertices, detailed.indices, hits.triangle, hits.barycentric), 0.0
            )
        if progress is not None:
            progress(part.stop, total)
        if "normal" not in wants and not need_world:
            flags[part] = np.where(hit, 0, 1)
    seconds["rays"] = time.perf_counter() - clock
    hit = triangle >= 0

    fine = size * s
    fine_covered = (rays.triangle >= 0).reshape(-1)
    fine_hit = np.zeros(fine * fine, bool)
    fine_hit[rays.selected] = hit

    def spread(values, fill=0.0):
        """Covered samples' values onto the fine raster."""
        out = np.full((fine * fine, *values.shape[1:]), fill, values.dtype)
        out[rays.selected] = values
        return out

    fine_missed = spread((flags & 1) != 0, False)
    covered = fine_covered.reshape(size, s, size, s).any(axis=(1, 3))
    missed = covered & ~fine_hit.reshape(size, s, size, s).any(axis=(1, 3))
    flat = np.array([0, 0, 1], np.float32)
    fields = ("normal", *OCCLUSION_MAPS, "cavity", "curvature", "position", "world_normal", "height", "id", "id_groups")
    result: dict[str, np.ndarray | None] = dict.fromkeys(fields)

    def unit_map(values):
        """A unit-vector map as the normal map: covered samples averaged and renormalized, padded."""
        _, reduced, _, _ = reduce_samples(
            fine_covered, spread(values), fine_missed, np.zeros(fine * fine, np.float32), size, s
        )
        padded, _ = dilate(reduced, covered, padding, flat)
        return padded.astype(np.float32)

    def scalar_map(values, miss):
        """A map averaged over the samples that hit (``miss`` where none did), padded."""
        values = np.asarray(values, np.float64)
        column = values.reshape(len(values), -1)
        reduced = _mean_of_hits(spread(column, miss), fine_covered, fine_hit, size, s)
        reduced = reduced.reshape(size, size, *values.shape[1:])
        padded, _ = dilate(reduced, covered, padding, np.float32(miss))
        return padded.astype(np.float32)

    def timed(name, make):
        start = time.perf_counter()
        result[name.replace("-", "_")] = make()
        seconds[name] = time.perf_counter() - start

    if "normal" in wants:
        # exactly bake_normals' reduction and padding (bit-identical normal and height maps)
        timed("normal", lambda: unit_map(samples["normal"]))

    def height_map():
        _, _, _, reduced = reduce_samples(
            fine_covered, spread(np.zeros((count, 3), np.float32)), fine_missed, spread(samples["height"]), size, s
        )
        padded, _ = dilate(reduced, covered, padding, np.float32(0))
        return padded.astype(np.float32)

    timed("height", height_map)
    height = np.asarray(result["height"])
    if "height" not in wants:
        result["height"] = None
        del seconds["height"]
    if "world-normal" in wants:
        timed("world-normal", lambda: unit_map(samples["world-normal"]))
    if "position" in wants:
        timed("position", lambda: scalar_map(_normalized(samples["point"], box), 0.0))
    if curvature_at_vertices is not None:
        if "curvature" in wants:
            timed("curvature", lambda: scalar_map(samples["curvature"], 0.0))
        scale = options["cavity_scale"]
        if "cavity" in wants:
            from .surface_curvature import cavity_from_curvature, default_cavity_scale

            scale = default_cavity_scale(detailed.positions) if scale is None else float(scale)
            cavity_scale = scale
            timed("cavity", lambda: scalar_map(cavity_from_curvature(samples["curvature"], cavity_scale), 0.5))
        options = {**options, "cavity_scale": scale if "cavity" in wants else None}
    if "id" in wants:

        def id_maps():
            groups = np.zeros(detailed.triangle_count, np.int32) if high.groups is None else np.asarray(high.groups)
            per_sample = np.where(hit, groups[np.maximum(triangle, 0)], -1).astype(np.int32)
            reduced = _majority(spread(per_sample, -1), size, s)
            padded, _ = dilate(reduced, covered, padding, np.int32(-1))
            palette = group_colours(int(groups.max(initial=0)) + 1)
            colours = np.where((padded >= 0)[..., None], palette[np.maximum(padded, 0)], 0.0).astype(np.float32)
            result["id_groups"] = padded.astype(np.int32)
            return colours

        timed("id", id_maps)
    distance = options["ao_distance"]
    if wants & set(OCCLUSION_MAPS):
        from . import occlusion

        if distance is None:
            distance = float(occlusion.default_distance(detailed.positions))
        points = samples["point"][hit].astype(np.float32)
        normals = unit_or(samples["world-normal"][hit], floor=LENGTH_FLOOR)
        occlusion_options = {"rays": options["ao_rays"], "distance": distance, "seed": options["ao_seed"], **compute}
        done = count

        def forward(passed, _total):
            if progress is not None:
                progress(done + passed * count // max(_total, 1), total)

        if wants & {"ao", "bent"}:
            start = time.perf_counter()
            occluded = occlusion.ambient_occlusion(rays.bvh, points, normals, progress=forward, **occlusion_options)
            ao = np.ones(count, np.float32)
            ao[hit] = occluded.ao
            took = time.perf_counter() - start
            if "ao" in wants:
                timed("ao", lambda: scalar_map(ao, 1.0))
                seconds["ao"] += took
            if "bent" in wants:

                def bent_map():
                    bent = samples["world-normal"].copy()  # misses: the object-space bake's low normal
                    # every ray occluded: n_h exactly, the bake's own (not renormalized by occlusion)
                    enclosed = (occluded.ao == 0)[:, None]
                    bent[hit] = np.where(enclosed, bent[hit], occluded.bent)
                    if not object_space:
                        surface = rays.surface
                        bent = convert_frame(bent, surface.normal, surface.tangent, False, kind, queue)
                        bent[~hit] = flat
                    return unit_map(bent)

                timed("bent", bent_map)
                seconds["bent"] += took if "ao" not in wants else 0.0
            done += count
        if "thickness" in wants:
            start = time.perf_counter()
            depth = occlusion.thickness(rays.bvh, points, normals, progress=forward, **occlusion_options)
            thick = np.ones(count, np.float32)
            thick[hit] = np.clip(np.asarray(depth, np.float64) / distance, 0.0, 1.0)
            took = time.perf_counter() - start
            timed("thickness", lambda: scalar_map(thick, 1.0))
            seconds["thickness"] += took
    if progress is not None:
        progress(total, total)
    maps_out = BakedMaps(
        **result,
        covered=np.asarray(covered),
        missed=np.asarray(missed),
        mesh=rays.low,
        position_box=box,
        ao_distance=distance if wants & set(OCCLUSION_MAPS) else None,
        ao_rays=options["ao_rays"],
        ao_seed=options["ao_seed"],
        cavity_scale=options["cavity_scale"] if "cavity" in wants else None,
        group_names=high.group_names,
        seconds=seconds,
    )
    return maps_out, height
