"""The renderer: a scene (one surface, a camera, a light, a material, a normal map) → a linear
RGB image; primary rays through the shared ray caster (or the analytic torus), attributes at the
hits, optional shadow rays, shading, N×N supersampling with a box filter. Pictures are encoded
to sRGB only when written as PNG (``encode_srgb``); the image itself stays linear.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import NamedTuple

import numpy as np

from .. import raycast, runtime
from ..errors import UsageError
from ..frames import Mesh
from ..raycast import Camera
from ..shading import LIGHTING, Light, Material, Surface, shade
from ..vectors import LENGTH_FLOOR, unit_or
from .analytic import cast_torus, torus_parameters

__all__ = [
    "SHADOW_OFFSET",
    "AnalyticTorus",
    "Scene",
    "Render",
    "analytic_surface",
    "TEXTURE_FILTERS",
    "mip_lod",
    "render",
    "encode_srgb",
    "side_by_side",
]

#: Shadow rays start this far off the surface, relative to the scene's size.
SHADOW_OFFSET = 1e-4


@dataclasses.dataclass(frozen=True, eq=False)
class AnalyticTorus:
    """The exact torus of radii M > N in the z = 0 plane, uv = (a·s, b·t), with the analytic frame."""

    major: float
    minor: float
    uv_scale: tuple = (1.0, 1.0)


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """What ``render`` draws.

    Attributes
    ----------
    name : str
    camera : Camera
    surface : Mesh (with normals, tangents and uv) or AnalyticTorus
    normal_map : (H, W, 3) float32 ndarray or None
        Decoded tangent-space normals (OpenGL reading, v up).
    light : Light
    material : Material
    background : (3,) linear colour where no surface is hit
    """

    name: str
    camera: Camera
    surface: Mesh | AnalyticTorus
    normal_map: np.ndarray | None = None
    light: Light = Light()
    material: Material = Material()
    background: tuple = (0.0, 0.0, 0.0)
    _cache: dict = dataclasses.field(default_factory=dict, repr=False)

    def replace(self, **changes):
        """A copy with some fields changed; it keeps the BVH, mip chain and device buffers that still apply."""
        cache = {
            key: value
            for key, value in self._cache.items()
            if not (key == "bvh" and "surface" in changes)
            and not (key == "mips" and "normal_map" in changes)
            and not (key == "frame" and ("surface" in changes or "normal_map" in changes))
        }
        return dataclasses.replace(self, _cache=cache, **changes)

    @property
    def triangle_count(self) -> int:
        return self.surface.triangle_count if isinstance(self.surface, Mesh) else 0

    def bvh(self, *, backend=None, queue=None):
        """The BVH of a mesh surface (``raycast.build``'s default), built once per scene."""
        if "bvh" not in self._cache:
            assert isinstance(self.surface, Mesh), "an analytic torus has no BVH"
            self._cache["bvh"] = raycast.build(
                self.surface.positions, self.surface.indices, backend=backend, queue=queue
            )
        return self._cache["bvh"]


class Render(NamedTuple):
    """What `render` returns: the picture and, per pixel, what the rays found."""

    #: (H, W, 3) float32 linear colour.
    image: np.ndarray
    #: (H, W) float32 fraction of each pixel's samples that hit the surface.
    coverage: np.ndarray
    #: Seconds per stage: "bvh", "primary", "surface", "shadows", "shading".
    seconds: dict


def _scale(scene):
    surface = scene.surface
    if isinstance(surface, AnalyticTorus):
        return surface.major + surface.minor
    extent = np.ptp(np.asarray(surface.positions, np.float64), axis=0)
    return max(float(np.linalg.norm(extent)), 1e-30)


def analytic_surface(torus: AnalyticTorus, origins, directions, t, *, backend=None, queue=None):
    """``Surface`` of the exact torus at ray parameters t (−1 = miss), with the analytic frame
    (``torus_surface`` on ``backend``, in float64 where the device has it)."""
    from ..torus import torus_surface

    hit = t >= 0
    points = origins.astype(np.float64) + np.where(hit, t, 0)[:, None] * directions.astype(np.float64)
    s, tt = torus_parameters(points, major=torus.major)
    geometry = torus_surface(s, tt, major=torus.major, minor=torus.minor, backend=backend, queue=queue)
    a, b = torus.uv_scale
    tangent = np.empty((len(t), 4), np.float32)
    tangent[:, :3] = math.copysign(1.0, a) * geometry.tangent
    tangent[:, 3] = math.copysign(1.0, a * b)
    uv = np.stack([a * s, b * tt], axis=-1)
    mask = hit[:, None]
    return Surface(
        np.where(mask, points, 0).astype(np.float32),
        np.where(mask, geometry.normal, 0).astype(np.float32),
        np.where(mask, tangent, 0).astype(np.float32),
        np.where(mask, uv, 0).astype(np.float32),
        hit,
    )


def _shadows(scene, surface, directions, occluded, scale):
    """True where the light is blocked, for the hit pixels (secondary rays offset along ±N)."""
    light = scene.light
    hit = surface.hit
    normal = surface.normal[hit].astype(np.float64)
    normal = unit_or(normal, floor=LENGTH_FLOOR)
    facing = np.sign(np.sum(normal * -directions[hit], axis=1))
    facing[facing == 0] = 1
    origins = surface.position[hit] + (SHADOW_OFFSET * scale) * facing[:, None] * normal
    if light.directional:
        towards = np.broadcast_to(np.asarray(light.position), origins.shape)
        tmax = np.inf
    else:
        towards = np.asarray(light.position) - origins
        tmax = 1.0
    blocked = np.zeros(len(hit), bool)
    live = np.any(towards != 0, axis=1)
    index = np.flatnonzero(hit)[live]
    blocked[index] = occluded(
        origins[live].astype(np.float32), np.asarray(towards)[live].astype(np.float32), SHADOW_OFFSET * 0.01, tmax
    )
    return blocked


#: How the normal map is filtered.
TEXTURE_FILTERS = {
    "trilinear": "bilinear within the two mip levels around the texel footprint, blended (default)",
    "bilinear": "bilinear on level 0 only (aliases where a texel is smaller than a pixel)",
}


def mip_lod(uv, hit, texture_shape):
    """log₂ of each sample's texel footprint: the longer of the uv steps to the next sample across
    and down, in level-0 texels (the smaller of the forward and backward difference, so a uv seam
    or a silhouette on one side does not count; 0 with no hit neighbour).

    Parameters
    ----------
    uv : (h, w, 2) the uv of a grid of samples; hit : (h, w) bool; texture_shape : (H, W, ...).
    """
    scale = np.array([texture_shape[1], texture_shape[0]], np.float32)
    texels = uv.astype(np.float32) * scale
    steps = []
    for axis in (0, 1):
        difference = np.diff(texels, axis=axis)
        length2 = np.einsum("...i,...i->...", difference, difference)
        head = [slice(None)] * 2
        tail = [slice(None)] * 2
        head[axis], tail[axis] = slice(0, -1), slice(1, None)
        length2 = np.where(hit[tuple(head)] & hit[tuple(tail)], length2, np.inf)
        forward = np.full(hit.shape, np.inf, np.float32)
        backward = np.full(hit.shape, np.inf, np.float32)
        forward[tuple(head)] = length2
        backward[tuple(tail)] = length2
        step = np.minimum(forward, backward)
        steps.append(np.where(np.isfinite(step), step, 0))
    footprint2 = np.maximum(steps[0], steps[1])
    # log2 of the footprint = ½ log2 of its square
    return (0.5 * np.log2(np.maximum(footprint2, np.float32(1e-30)))).clip(-64, 64).astype(np.float32)


def render(
    scene: Scene,
    *,
    supersample=1,
    lighting="world",
    normalize="math",
    cubemap=None,
    cubemap_filter="bilinear",
    shadows=False,
    texture_filter="trilinear",
    resident=True,
    backend=None,
    queue=None,
) -> Render:
    """Render a scene to a linear image.

    Parameters
    ----------
    scene : Scene
    supersample : int
        N: N×N samples per pixel on a regular grid, averaged (box filter).
    lighting : str
        As for ``shading.shade``; ``normalize="cubemap"`` without a cube map builds a 64² unorm8
        ``normalization_cubemap``.
    normalize : str
    cubemap : (6, N, N, 3) ndarray, optional
    cubemap_filter : str
    shadows : bool
        Cast shadow rays towards the light.
    texture_filter : {"trilinear", "bilinear"}
        See ``TEXTURE_FILTERS``; the mip chain is ``mips.normal_mip_chain`` (box, wrap), built once
        per scene, and the footprint is measured between neighbouring samples (``mip_lod``).
    resident : bool
        On OpenCL, a mesh scene without shadows and with ``normalize="math"`` is rendered as one
        device-resident frame (``render.frame``: rays made in the cast kernel, no host round trips
        between the stages, buffers reused by the next frame, one read of the image); False takes
        the step-by-step path (host arrays between the stages) that every other case takes. The
        two give the same image.
    backend : {"auto", "opencl", "numpy"}, optional
        Ray casting and shading; the analytic torus is always cast in NumPy (float64), its frame
        at the hits evaluated on ``backend``.
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    Render
    """
    if texture_filter not in TEXTURE_FILTERS:
        raise UsageError(f"texture_filter must be one of {', '.join(TEXTURE_FILTERS)}, not {texture_filter!r}")
    if lighting not in LIGHTING:
        raise UsageError(f"lighting must be one of {', '.join(LIGHTING)}, not {lighting!r}")
    n = int(supersample)
    if n != supersample or n < 1:
        raise UsageError(f"supersample must be a whole number >= 1, not {supersample}")
    surface = scene.surface
    steps = dict(
        supersample=supersample,
        lighting=lighting,
        normalize=normalize,
        cubemap=cubemap,
        cubemap_filter=cubemap_filter,
        shadows=shadows,
        texture_filter=texture_filter,
    )
    cached = set(scene._cache)

    def opencl(queue):
        if (
            resident
            and isinstance(surface, Mesh)
            and not shadows
            and normalize == "math"
            and surface.normals is not None
            and surface.tangents is not None
            and surface.uv is not None
        ):
            from .frame import render_frame

            image, coverage, seconds = render_frame(
                scene, supersample=n, lighting=lighting, texture_filter=texture_filter, queue=queue
            )
            return Render(image, coverage, seconds)
        return _render_steps(scene, **steps, backend="opencl", queue=queue)

    def numpy():
        for key in set(scene._cache) - cached:  # what an OpenCL attempt that failed made
            del scene._cache[key]
        return _render_steps(scene, **steps, backend="numpy", queue=None)

    return runtime.dispatch(backend, queue, opencl=opencl, numpy=numpy)


def _render_steps(
    scene, *, supersample, lighting, normalize, cubemap, cubemap_filter, shadows, texture_filter, backend, queue
) -> Render:
    """``render`` step by step on ``backend``: host arrays between the stages."""
    camera = scene.camera
    seconds = {}
    clock = time.perf_counter()
    origins, directions = camera.rays(supersample)
    height, width, samples = origins.shape[:3]
    origins = origins.reshape(-1, 3)
    directions = directions.reshape(-1, 3)
    scale = _scale(scene)
    compute = {"backend": backend, "queue": queue}
    if isinstance(scene.surface, AnalyticTorus):
        torus = scene.surface
        seconds["bvh"] = 0.0
        t = cast_torus(origins, directions, major=torus.major, minor=torus.minor)
        seconds["primary"] = time.perf_counter() - clock
        clock = time.perf_counter()
        surface = analytic_surface(torus, origins, directions, t, **compute)

        def occluded(o, d, tmin, tmax) -> np.ndarray:
            return cast_torus(o, d, major=torus.major, minor=torus.minor, tmin=tmin, tmax=tmax) >= 0
    elif isinstance(scene.surface, Mesh):
        from ..shading import interpolate_surface

        bvh = scene.bvh(**compute)
        seconds["bvh"] = time.perf_counter() - clock
        clock = time.perf_counter()
        hits = raycast.cast(bvh, origins, directions, **compute)
        seconds["primary"] = time.perf_counter() - clock
        clock = time.perf_counter()
        surface = interpolate_surface(scene.surface, hits, **compute)

        def occluded(o, d, tmin, tmax) -> np.ndarray:
            return raycast.occluded(bvh, o, d, tmin=tmin, tmax=tmax, **compute)
    else:
        raise UsageError(f"a scene's surface is a Mesh or an AnalyticTorus, not {type(scene.surface).__name__}")
    seconds["surface"] = time.perf_counter() - clock
    clock = time.perf_counter()
    shadow = _shadows(scene, surface, directions, occluded, scale) if shadows else None
    seconds["shadows"] = time.perf_counter() - clock
    clock = time.perf_counter()
    if normalize == "cubemap" and cubemap is None:
        from ..cubemap import normalization_cubemap

        cubemap = normalization_cubemap(64, **compute)
    if texture_filter not in TEXTURE_FILTERS:
        raise UsageError(f"texture_filter must be one of {', '.join(TEXTURE_FILTERS)}, not {texture_filter!r}")
    normal_map, lod = scene.normal_map, None
    if normal_map is not None and texture_filter == "trilinear":
        if "mips" not in scene._cache:
            from ..mips import normal_mip_chain

            scene._cache["mips"] = normal_mip_chain(
                np.asarray(normal_map, np.float32), border="wrap", filter="box", **compute
            )
        normal_map = scene._cache["mips"]
        n = int(round(math.sqrt(samples)))

        def grid(a):  # (H·W·n², C) samples → the (H·n, W·n, C) grid they were cast on
            return a.reshape(height, width, n, n, -1).transpose(0, 2, 1, 3, 4).reshape(height * n, width * n, -1)

        lod = mip_lod(grid(surface.uv), grid(surface.hit[:, None])[..., 0], scene.normal_map.shape)
        lod = lod.reshape(height, n, width, n).transpose(0, 2, 1, 3).reshape(-1)
    shaded = shade(
        surface,
        eye=camera.eye,
        light=scene.light,
        material=scene.material,
        normal_map=normal_map,
        lod=lod,
        lighting=lighting,
        normalize=normalize,
        cubemap=cubemap,
        cubemap_filter=cubemap_filter,
        shadow=shadow,
        background=scene.background,
        **compute,
    )
    image = shaded.color.reshape(height, width, samples, 3).mean(axis=2, dtype=np.float32)
    coverage = surface.hit.reshape(height, width, samples).mean(axis=2, dtype=np.float32)
    seconds["shading"] = time.perf_counter() - clock
    return Render(image.astype(np.float32), coverage, seconds)


def encode_srgb(linear) -> np.ndarray:
    """Linear RGB to 8-bit sRGB (IEC 61966-2-1 transfer), rounded to nearest.

    Parameters
    ----------
    linear : (..., 3) array_like
        Linear colour, clipped to [0, 1].

    Returns
    -------
    (..., 3) uint8 ndarray
    """
    x = np.clip(np.nan_to_num(np.asarray(linear, np.float64), nan=0.0), 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.rint(srgb * 255).astype(np.uint8)


def side_by_side(images, *, gap=0, fill=0.0) -> np.ndarray:
    """Images of one height placed left to right.

    Parameters
    ----------
    images : sequence of (H, W_i, C) ndarray
    gap : int
        Pixels between neighbours.
    fill : float
        The gap's value.

    Returns
    -------
    (H, sum(W_i) + gap·(n − 1), C) ndarray
    """
    parts = []
    for index, image in enumerate(images):
        if index and gap:
            parts.append(np.full((image.shape[0], gap, image.shape[2]), fill, image.dtype))
        parts.append(image)
    return np.concatenate(parts, axis=1)
