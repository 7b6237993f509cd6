"""The device-resident frame: a mesh scene rendered on one OpenCL queue without host round trips.

The camera's rays are generated in the cast kernel (``raycast.enqueue_cast_camera``, bit for bit
``Camera.rays``); the hits stay on the device and feed attribute interpolation (``shading.cl``
``interpolate``), the hit mask and the per-sample mip level (``render.cl`` ``sample_lod``, the rule
of ``renderer.mip_lod``), shading (``shading.cl`` ``shade``) and the box filter (``render.cl``
``resolve``); one read brings back the image and its coverage. The mesh's attributes, the mip
chain and every per-sample buffer are made once per scene and frame size and reused by the next
frame (a light orbit, a benchmark). The same kernels as the step-by-step path, so the frame equals
it; ``renderer.render`` takes this path for mesh scenes on OpenCL without shadows or cube-map
normalization.
"""

from __future__ import annotations

import time

import numpy as np

from .. import runtime
from ..raycast.cast import CAMERA_TILE, LISTED_SUPERSAMPLES, enqueue_cast_camera
from ..shading import interpolate_options, shade_kernel_inputs, shade_options, shading_options

__all__ = [
    "kernel_options",
    "program_variants",
    "render_frame",
]


def kernel_options(supersample: int) -> tuple[str, ...]:
    """The build options of ``kernels/render.cl`` for N×N samples per pixel."""
    return runtime.build_options({"SUPERSAMPLE": supersample})


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant of ``kernels/render.cl`` the library builds: one per N of
    ``raycast.cast.LISTED_SUPERSAMPLES`` (the frame's other kernels are the ray caster's and
    shading's)."""
    return [("render", kernel_options(n)) for n in LISTED_SUPERSAMPLES]


def _round_up(count, multiple):
    return (count + multiple - 1) // multiple * multiple


class _Buffers:
    """Device buffers of one scene on one context: the mesh's attributes (made once), the mip
    chain, and the per-sample buffers of a frame size (remade when the size changes)."""

    def __init__(self, queue, mesh):
        import pyopencl as cl

        self.context = queue.context
        flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
        arrays: list[np.ndarray] = [
            np.ascontiguousarray(np.asarray(a, np.float32))
            for a in (mesh.positions, mesh.normals, mesh.tangents, mesh.uv)
        ]
        arrays.append(np.ascontiguousarray(np.asarray(mesh.indices, np.int32)))
        self.mesh = [cl.Buffer(self.context, flags, hostbuf=a) for a in arrays]
        self.count = None
        self.textures = {}

    def texture(self, key, texture, table):
        if key not in self.textures:
            import pyopencl as cl

            flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
            self.textures[key] = (
                cl.Buffer(self.context, flags, hostbuf=np.ascontiguousarray(texture)),
                cl.Buffer(self.context, flags, hostbuf=np.ascontiguousarray(table)),
            )
        return self.textures[key]

    def samples(self, count, pixels):
        if self.count != (count, pixels):
            import pyopencl as cl

            rw = cl.mem_flags.READ_WRITE
            sizes = {
                "t": 4,
                "triangle": 4,
                "barycentric": 8,
                "position": 12,
                "normal": 12,
                "tangent": 16,
                "uv": 8,
                "hit": 1,
                "lod": 4,
                "color": 12,
                "shading_normal": 12,
            }
            self.per_sample = {name: cl.Buffer(self.context, rw, size * count) for name, size in sizes.items()}
            self.shadow = cl.Buffer(
                self.context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=np.zeros(count, np.uint8)
            )
            self.pixels = cl.Buffer(self.context, cl.mem_flags.WRITE_ONLY, 16 * pixels)
            self.count = (count, pixels)
        return self.per_sample


def render_frame(scene, *, supersample, lighting, texture_filter, queue):
    """``(image, coverage, seconds)`` of a mesh scene, the whole frame on ``queue`` (see the module).

    ``seconds`` has the stages of ``renderer.Render`` ("primary" is the cast; "surface" and
    "shading" the rest, waited for once at the end; "shadows" 0).
    """
    import pyopencl as cl

    camera, mesh = scene.camera, scene.surface
    n = int(supersample)
    width, height, samples = camera.width, camera.height, n * n
    count, pixels = width * height * samples, width * height
    seconds = {}
    clock = time.perf_counter()
    bvh = scene.bvh(queue=queue)
    seconds["bvh"] = time.perf_counter() - clock
    clock = time.perf_counter()
    cache = scene._cache.setdefault("frame", {})
    buffers = cache.get(queue.context)
    if buffers is None:
        buffers = cache[queue.context] = _Buffers(queue, mesh)
    b = buffers.samples(count, pixels)
    keep = enqueue_cast_camera(queue, bvh, camera, n, b["t"], b["triangle"], b["barycentric"])
    queue.finish()  # only to time the cast: nothing is read back
    seconds["primary"] = time.perf_counter() - clock
    clock = time.perf_counter()

    interpolate = runtime.get_kernel(queue.context, "shading", "interpolate", interpolate_options())
    interpolate.set_args(
        *buffers.mesh,
        b["triangle"],
        b["barycentric"],
        np.int32(count),
        b["position"],
        b["normal"],
        b["tangent"],
        b["uv"],
    )
    cl.enqueue_nd_range_kernel(queue, interpolate, (_round_up(count, 64),), None)

    normal_map = scene.normal_map
    if normal_map is not None and texture_filter == "trilinear":
        if "mips" not in scene._cache:
            from ..mips import normal_mip_chain

            scene._cache["mips"] = normal_mip_chain(
                np.asarray(normal_map, np.float32), border="wrap", filter="box", queue=queue
            )
        levels = [np.ascontiguousarray(level, np.float32) for level in scene._cache["mips"]]
        key = "mips"
    elif normal_map is not None:
        levels = [np.ascontiguousarray(normal_map, np.float32)]
        key = "map"
    else:
        levels, key = None, "none"
    options = shading_options(eye=camera.eye, light=scene.light, material=scene.material, background=scene.background)
    defines, params, texture, table, given = shade_kernel_inputs(options, levels, lighting)
    with_lod = len(given) > 1
    texture_buffer, table_buffer = buffers.texture(key, texture, table)
    tile = CAMERA_TILE
    per_axis = kernel_options(n)
    lod = runtime.get_kernel(queue.context, "render", "sample_lod", per_axis)
    lod.set_args(
        b["triangle"],
        b["uv"],
        np.int32(width),
        np.int32(height),
        np.float32(normal_map.shape[1] if normal_map is not None else 1),
        np.float32(normal_map.shape[0] if normal_map is not None else 1),
        np.int32(with_lod),
        b["hit"],
        b["lod"],
    )
    cl.enqueue_nd_range_kernel(queue, lod, (_round_up(width * n, tile[0]), _round_up(height * n, tile[1])), tile)

    flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
    params_buffer = cl.Buffer(queue.context, flags, hostbuf=params)
    no_lh = cl.Buffer(queue.context, flags, hostbuf=np.zeros(1, np.float32))
    shade = runtime.get_kernel(queue.context, "shading", "shade", shade_options(defines))
    shade.set_args(
        b["position"],
        b["normal"],
        b["tangent"],
        b["uv"],
        b["hit"],
        buffers.shadow,
        texture_buffer,
        table_buffer,
        b["lod"],
        params_buffer,
        no_lh,
        np.int32(count),
        b["color"],
        b["shading_normal"],
    )
    cl.enqueue_nd_range_kernel(queue, shade, (_round_up(count, 64),), None)

    resolve = runtime.get_kernel(queue.context, "render", "resolve", per_axis)
    resolve.set_args(b["color"], b["hit"], np.int32(pixels), np.int32(samples), buffers.pixels)
    cl.enqueue_nd_range_kernel(queue, resolve, (_round_up(pixels, 64),), None)
    result = np.empty((height, width, 4), np.float32)
    cl.enqueue_copy(queue, result, buffers.pixels)
    queue.finish()
    del keep, params_buffer, no_lh
    seconds["surface"] = 0.0
    seconds["shadows"] = 0.0
    seconds["shading"] = time.perf_counter() - clock
    return np.ascontiguousarray(result[..., :3]), np.ascontiguousarray(result[..., 3]), seconds
