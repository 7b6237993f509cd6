"""Tangent-space shading of surface points: Lambert diffuse plus Blinn specular, lit in world
space through the per-pixel frame (exact for any frame) or, as the lecture notes do, with L and V
rotated into tangent space; l and h normalized by ``normalize()`` or by a normalization cube map.

The rules are docs/conventions.md's "Shading (tangent space)", written out in
``normaltools.reference.shading`` and ``kernels/shading.cl``. Lights: a point light (no distance
attenuation, as in the notes) or a directional one; colour = ambient·albedo + (1 − shadow)·light·
(kd·diffuse·albedo + ks·specular·specular colour). Nothing here returns NaN: zero-length vectors
normalize to zero, and the specular power is only taken of a positive n·h where n·l > 0.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from . import runtime
from .choices import LIGHTING_SPACES, NORMALIZATIONS
from .errors import InvalidDataError, UsageError
from .reference import shading as reference
from .vectors import normal_field

__all__ = [
    "LIGHTING",
    "NORMALIZE",
    "Light",
    "Material",
    "Surface",
    "Shaded",
    "interpolate_surface",
    "shade",
    "light_vectors",
    "interpolate_options",
    "shade_options",
    "MAX_MIP_LEVELS",
    "program_variants",
    "shading_options",
    "shade_kernel_inputs",
]

#: Where the lighting is computed, and how l and h are normalized (names in ``choices``).
LIGHTING = LIGHTING_SPACES
NORMALIZE = NORMALIZATIONS


def _triple(name, value):
    try:
        array = np.asarray(value, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise UsageError(f"{name} must be three numbers, not {value!r}") from None
    if not np.isfinite(array).all():
        raise UsageError(f"{name} must be finite, not {value!r}")
    return tuple(float(v) for v in array)


@dataclasses.dataclass(frozen=True)
class Light:
    """A white point light by default; ``directional`` makes ``position`` the direction *towards*
    the light (any length)."""

    position: tuple = (10.0, -10.0, 15.0)
    directional: bool = False
    color: tuple = (1.0, 1.0, 1.0)

    def __post_init__(self):
        object.__setattr__(self, "position", _triple("light position", self.position))
        object.__setattr__(self, "color", _triple("light colour", self.color))
        if self.directional and not any(self.position):
            raise UsageError("a directional light needs a nonzero direction")


@dataclasses.dataclass(frozen=True)
class Material:
    """Ambient, diffuse and specular weights, Blinn exponent and colours (the notes' defaults)."""

    ambient: float = 0.1
    diffuse: float = 0.8
    specular: float = 0.5
    shininess: float = 32.0
    albedo: tuple = (1.0, 1.0, 1.0)
    specular_color: tuple = (1.0, 1.0, 1.0)

    def __post_init__(self):
        for name in ("ambient", "diffuse", "specular", "shininess"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0:
                raise UsageError(f"material {name} must be finite and >= 0, not {value}")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "albedo", _triple("albedo", self.albedo))
        object.__setattr__(self, "specular_color", _triple("specular colour", self.specular_color))


class Surface(NamedTuple):
    """Surface attributes per pixel (P pixels), float32; zeros where ``hit`` is False."""

    #: (P, 3) world position.
    position: np.ndarray
    #: (P, 3) interpolated vertex normal vN (not renormalized).
    normal: np.ndarray
    #: (P, 4) interpolated tangent vT (not renormalized) and the vertex sign w.
    tangent: np.ndarray
    #: (P, 2) texture coordinates (v up).
    uv: np.ndarray
    #: (P,) bool.
    hit: np.ndarray


class Shaded(NamedTuple):
    """What `shade` returns for each shaded point."""

    #: (P, 3) float32 linear colour (the background where nothing was hit).
    color: np.ndarray
    #: (P, 3) float32 world shading normal (zero where nothing was hit).
    normal: np.ndarray


def interpolate_surface(mesh, hits, *, backend=None, queue=None) -> Surface:
    """Attributes of a mesh at ray hits.

    Parameters
    ----------
    mesh : Mesh
        With normals, tangents and uv.
    hits : normaltools.raycast.Hits
        Where rays hit ``mesh`` (``raycast.cast``).
    backend : {"auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    Surface
        Position, frame and uv at each hit, and which rays hit.
    """
    if mesh.normals is None or mesh.tangents is None or mesh.uv is None:
        raise UsageError("shading needs a mesh with normals, tangents and uv")
    triangle = np.ascontiguousarray(np.asarray(hits.triangle, np.int32).reshape(-1))
    barycentric = np.ascontiguousarray(np.asarray(hits.barycentric, np.float32).reshape(-1, 2))
    arrays = [
        np.ascontiguousarray(np.asarray(a, np.float32)) for a in (mesh.positions, mesh.normals, mesh.tangents, mesh.uv)
    ]
    indices = np.ascontiguousarray(np.asarray(mesh.indices, np.int32))

    def numpy():
        return reference.interpolate_surface(*arrays, indices=indices, triangle=triangle, barycentric=barycentric)

    parts = runtime.dispatch(
        backend,
        queue,
        numpy=numpy,
        opencl=lambda queue: (
            _interpolate_opencl(queue, arrays, indices, triangle, barycentric) if len(triangle) else numpy()
        ),
    )
    return Surface(*parts, hit=triangle >= 0)


def light_vectors(surface: Surface, *, eye, light: Light, lighting="world"):
    """Unnormalized (L, V) per pixel, towards the light and the eye, in world or tangent space."""
    eye = np.asarray(_triple("eye", eye), np.float32)
    position = surface.position
    big_l = (
        np.broadcast_to(np.asarray(light.position, np.float32), position.shape)
        if light.directional
        else np.asarray(light.position, np.float32) - position
    )
    big_v = eye - position
    if lighting == "tangent":
        vn, vt, w = surface.normal, surface.tangent[:, :3], surface.tangent[:, 3:4]
        b = w * np.cross(vn, vt)

        def rotate(x):
            return np.stack([np.sum(x * vt, -1), np.sum(x * b, -1), np.sum(x * vn, -1)], -1)

        big_l, big_v = rotate(big_l), rotate(big_v)
    return big_l.astype(np.float32), big_v.astype(np.float32)


def _check_normal_map(normal_map):
    if normal_map is None:
        return None
    return normal_field(normal_map, floats_only=False)


def _check_surface(surface):
    position = np.ascontiguousarray(np.asarray(surface.position, np.float32).reshape(-1, 3))
    count = len(position)
    parts = [position]
    for name, columns in (("normal", 3), ("tangent", 4), ("uv", 2)):
        array = np.ascontiguousarray(np.asarray(getattr(surface, name), np.float32).reshape(-1, columns))
        if len(array) != count:
            raise UsageError(f"surface {name} has {len(array)} rows, position {count}")
        parts.append(array)
    hit = np.asarray(surface.hit, bool).reshape(-1)
    if len(hit) != count:
        raise UsageError(f"surface hit has {len(hit)} rows, position {count}")
    for array in parts:
        if not np.isfinite(array).all() and not np.isfinite(array[hit]).all():
            raise InvalidDataError("surface attributes must be finite where hit")
    return Surface(*parts, hit=hit)


def shade(
    surface: Surface,
    *,
    eye,
    light: Light = Light(),
    material: Material = Material(),
    normal_map=None,
    lighting="world",
    normalize="math",
    cubemap=None,
    cubemap_filter="bilinear",
    shadow=None,
    background=(0.0, 0.0, 0.0),
    lod=None,
    backend=None,
    queue=None,
) -> Shaded:
    """Shade surface points.

    Parameters
    ----------
    surface : Surface
        From ``interpolate_surface`` or an analytic surface.
    eye : (3,) array_like
        The viewer (V points from the surface to it).
    light : Light
    material : Material
    normal_map : (H, W, 3) array_like or list of them, optional
        Decoded tangent-space normals (``decode_normals``), row 0 at the top (v = 1); sampled
        bilinearly with repeat wrapping and renormalized. A list is a mip chain (level 0 first,
        ``mips.normal_mip_chain``'s unnormalized averages) sampled trilinearly at ``lod``.
        None: the surface's own normal.
    lighting : {"world", "tangent"}
        See ``LIGHTING``.
    normalize : {"math", "cubemap"}
        See ``NORMALIZE``; ``cubemap`` needs ``cubemap`` (a ``normalization_cubemap``), sampled
        with ``cubemap_filter`` by ``cubemap_lookup``: l = lookup(L), h = lookup(l + lookup(V)).
    shadow : (P,) bool array_like, optional
        True where the light is blocked (diffuse and specular off).
    background : (3,) colour of pixels with no hit.
    lod : (P,) array_like, optional
        Mip level per pixel, log₂ of the texel footprint in level-0 texels (with a chain only).
    backend : {"auto", "opencl", "numpy"}, optional
        As everywhere.
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    Shaded
    """
    if lighting not in LIGHTING:
        raise UsageError(f"lighting must be one of {', '.join(LIGHTING)}, not {lighting!r}")
    if normalize not in NORMALIZE:
        raise UsageError(f"normalize must be one of {', '.join(NORMALIZE)}, not {normalize!r}")
    if not isinstance(light, Light) or not isinstance(material, Material):
        raise UsageError("light must be a Light and material a Material")
    surface = _check_surface(surface)
    chain = None
    if isinstance(normal_map, (list, tuple)):
        chain = [_check_normal_map(level) for level in normal_map]
        if not chain:
            raise UsageError("an empty mip chain")
        normal_map = chain[0]
        if len(chain) > 1:
            if lod is None:
                raise UsageError("a mip chain needs lod= (the mip level per pixel)")
            lod = np.ascontiguousarray(np.asarray(lod, np.float32).reshape(-1))
            if len(lod) != len(surface.position) or not np.isfinite(lod).all():
                raise UsageError("lod must hold one finite level per pixel")
        else:
            chain = None
    normal_map = _check_normal_map(normal_map)
    eye = _triple("eye", eye)
    background = _triple("background", background)
    count = len(surface.position)
    shadow = np.zeros(count, bool) if shadow is None else np.asarray(shadow, bool).reshape(-1)
    if len(shadow) != count:
        raise UsageError(f"shadow has {len(shadow)} entries for {count} pixels")
    if normalize == "cubemap" and cubemap is None:
        raise UsageError("normalize='cubemap' needs cubemap= (a normalization_cubemap)")

    def compute(backend, queue):
        given_lh = None
        if normalize == "cubemap":
            from .cubemap import cubemap_lookup

            big_l, big_v = light_vectors(surface, eye=eye, light=light, lighting=lighting)
            compute = {"filter": cubemap_filter, "backend": backend, "queue": queue}
            l_unit = cubemap_lookup(cubemap, big_l, **compute)
            h = cubemap_lookup(cubemap, l_unit + cubemap_lookup(cubemap, big_v, **compute), **compute)
            given_lh = (l_unit, h)
        options = shading_options(eye=eye, light=light, material=material, background=background)
        if count == 0:
            return Shaded(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32))
        if backend == "numpy":
            color, normal = reference.shade(
                *surface,
                **options,
                normal_map=normal_map,
                lighting=lighting,
                shadow=shadow,
                given_lh=given_lh,
                mip_chain=chain,
                lod=lod,
            )
        else:
            color, normal = _shade_opencl(queue, surface, options, chain or normal_map, lighting, shadow, given_lh, lod)
        return Shaded(color, normal)

    return runtime.dispatch(
        backend, queue, opencl=lambda queue: compute("opencl", queue), numpy=lambda: compute("numpy", None)
    )


def _buffer(queue, array):
    import pyopencl as cl

    flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
    return cl.Buffer(queue.context, flags, hostbuf=np.ascontiguousarray(array))


def _round_up(count, multiple=64):
    return (count + multiple - 1) // multiple * multiple


def _interpolate_opencl(queue, arrays, indices, triangle, barycentric):
    import pyopencl as cl

    count = len(triangle)
    outputs = [np.empty((count, columns), np.float32) for columns in (3, 3, 4, 2)]
    inputs = [_buffer(queue, a) for a in (*arrays, indices, triangle, barycentric)]
    device = [cl.Buffer(queue.context, cl.mem_flags.WRITE_ONLY, a.nbytes) for a in outputs]
    kernel = runtime.get_kernel(queue.context, "shading", "interpolate", interpolate_options())
    kernel.set_args(*inputs, np.int32(count), *device)
    cl.enqueue_nd_range_kernel(queue, kernel, (_round_up(count),), None)
    for host, buffer in zip(outputs, device):
        cl.enqueue_copy(queue, host, buffer)
    queue.finish()
    return outputs


def _shade_opencl(queue, surface, options, normal_map, lighting, shadow, given_lh, lod):
    import pyopencl as cl

    count = len(surface.position)
    defines, params, texture, table, levels = shade_kernel_inputs(options, normal_map, lighting, given_lh is not None)
    lh = (
        np.stack([np.asarray(given_lh[0], np.float32), np.asarray(given_lh[1], np.float32)], axis=1)
        if given_lh is not None
        else np.zeros(1, np.float32)
    )
    lods = lod if len(levels) > 1 else np.zeros(1, np.float32)
    inputs = [
        _buffer(queue, a)
        for a in (
            surface.position,
            surface.normal,
            surface.tangent,
            surface.uv,
            surface.hit.astype(np.uint8),
            shadow.astype(np.uint8),
            texture,
            table,
            lods,
        )
    ]
    extra = [_buffer(queue, params), _buffer(queue, lh)]
    color = np.empty((count, 3), np.float32)
    normal = np.empty((count, 3), np.float32)
    device = [cl.Buffer(queue.context, cl.mem_flags.WRITE_ONLY, a.nbytes) for a in (color, normal)]
    kernel = runtime.get_kernel(queue.context, "shading", "shade", shade_options(defines))
    kernel.set_args(*inputs, extra[0], extra[1], np.int32(count), *device)
    cl.enqueue_nd_range_kernel(queue, kernel, (_round_up(count),), None)
    cl.enqueue_copy(queue, color, device[0])
    cl.enqueue_copy(queue, normal, device[1])
    queue.finish()
    return color, normal


def interpolate_options() -> tuple[str, ...]:
    """The build options of ``kernels/shading.cl``'s attribute interpolation: none."""
    return ()


def shade_options(defines: dict) -> tuple[str, ...]:
    """The build options of ``kernels/shading.cl``'s ``shade`` for the defines of
    ``shade_kernel_inputs``."""
    return runtime.build_options(defines)


#: The most mip levels a normal map of ``shade`` can have: the levels of one whose texels, all
#: levels together, the kernel's int offsets still index (a 32768² map has 16 levels).
MAX_MIP_LEVELS = 16


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant of ``kernels/shading.cl`` the library builds: interpolation's, and
    ``shade``'s for no map or a chain of 1 to ``MAX_MIP_LEVELS`` levels × world or tangent
    lighting × point or directional light × given l and h (cube-map normalization) or not."""
    variants = [interpolate_options()]
    texel = np.zeros((1, 1, 3), np.float32)
    for levels in range(MAX_MIP_LEVELS + 1):
        normal_map = [texel] * levels if levels else None
        for lighting in LIGHTING:
            for directional in (False, True):
                options = shading_options(
                    eye=(0, 0, 1), light=Light(directional=directional), material=Material(), background=(0, 0, 0)
                )
                for given_lh in (False, True):
                    defines = shade_kernel_inputs(options, normal_map, lighting, given_lh)[0]
                    variants.append(shade_options(defines))
    return [("shading", options) for options in dict.fromkeys(variants)]


def shading_options(*, eye, light: Light, material: Material, background):
    """The ``shade`` kernel's scalar options (checked), as ``shade`` passes them."""
    return dict(
        eye=_triple("eye", eye),
        light=light.position,
        directional=light.directional,
        light_color=light.color,
        albedo=material.albedo,
        specular_color=material.specular_color,
        ambient=material.ambient,
        diffuse=material.diffuse,
        specular=material.specular,
        shininess=material.shininess,
        background=_triple("background", background),
    )


def shade_kernel_inputs(options, normal_map, lighting, given_lh=False):
    """``(defines, params, texture, level_table, levels)`` of the ``shade`` kernel (shading.cl's layout)
    for a normal map, a list of mip levels or None; the device-resident frame reuses them."""
    levels = normal_map if isinstance(normal_map, list) else [normal_map] if normal_map is not None else []
    defines = {
        "NORMAL_MAP": int(bool(levels)),
        "MIP_LEVELS": max(1, len(levels)),
        "LIGHTING_TANGENT": int(lighting == "tangent"),
        "DIRECTIONAL": int(options["directional"]),
        "GIVEN_LH": int(bool(given_lh)),
    }
    params = np.array(
        [
            *options["eye"],
            *options["light"],
            *options["light_color"],
            *options["albedo"],
            *options["specular_color"],
            options["ambient"],
            options["diffuse"],
            options["specular"],
            options["shininess"],
            *options["background"],
        ],
        np.float32,
    )
    given = levels
    levels = levels or [np.zeros((1, 1, 3), np.float32)]
    texture = np.concatenate([level.reshape(-1, 3) for level in levels])
    offsets = np.cumsum([0] + [level.shape[0] * level.shape[1] for level in levels[:-1]])
    table = np.array([[o, level.shape[1], level.shape[0]] for o, level in zip(offsets, levels)], np.int32)
    return defines, params, texture, table, given
