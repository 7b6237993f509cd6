"""Curvature from a normal map: ``κ = ½·div(n.x, n.y)``, the mean curvature of the height surface
(docs/conventions.md), convex positive, in 1/texels; and the grey cavity / edge-wear mask made from it.

Each scale σ (texels) smooths n.x and n.y with a Gaussian before differentiating (central
differences); several scales are averaged. ``kernels/curvature.cl`` does the work, the reference
(``reference/curvature.py``) is the ground truth.
"""

from __future__ import annotations

import numpy as np

from . import runtime
from .borders import border_index
from .choices import CURVATURE_BORDERS  # noqa: F401 (re-exported): where the Gaussian and the differences read past the edge
from .errors import UsageError
from .fields import check_y, finite_number
from .vectors import normal_field

__all__ = [
    "CURVATURE_BORDERS",
    "check_curvature_options",
    "gaussian_taps",
    "normal_curvature",
    "curvature_mask",
    "program_variants",
]


def check_curvature_options(*, scales=(1.0,), y="opengl", border="wrap"):
    """Validate curvature options without data (``normal_curvature`` runs the same checks).

    Parameters
    ----------
    scales : sequence of float
        Gaussian scales in texels.
    y : {"opengl", "directx"}
    border : str
        One of ``CURVATURE_BORDERS``.

    Returns
    -------
    tuple of float
        The scales.
    """
    check_y(y)
    if border not in CURVATURE_BORDERS:
        raise UsageError(f"border must be one of {', '.join(CURVATURE_BORDERS)}, not {border!r}")
    try:
        scales = tuple(scales)
    except TypeError:
        scales = (scales,)
    if not scales:
        raise UsageError("give at least one scale")
    scales = tuple(finite_number(s, name="scale") for s in scales)
    if any(s < 0 or s > 1024 for s in scales):
        raise UsageError(f"scales are Gaussian σ in texels, from 0 to 1024; got {scales}")
    return scales


def gaussian_taps(sigma: float) -> np.ndarray:
    """Normalized taps exp(−t²/2σ²), |t| ≤ radius = round(4σ) (scipy.ndimage's truncation)."""
    radius = int(4.0 * sigma + 0.5)
    t = np.arange(-radius, radius + 1, dtype=np.float64)
    taps = np.exp(-0.5 * (t / sigma) ** 2)
    return (taps / taps.sum()).astype(np.float32)


def normal_curvature(
    normals, *, scales=(1.0,), y: str = "opengl", border: str = "wrap", backend: str | None = None, queue=None
) -> np.ndarray:
    """Mean curvature of the height surface a normal map describes.

    Parameters
    ----------
    normals : (H, W, 3) array_like
        Tangent-space normals (normalized here; zero-length ones count as flat).
    scales : sequence of float
        Gaussian σ in texels applied to n.xy before differentiating (0: none); the curvature of
        each scale is computed and the results averaged.
    y : {"opengl", "directx"}
    border : {"wrap", "reflect"}
        What the smoothing and the differences read past the edge.
    backend : {"auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    curvature : (H, W) float32
        In 1/texels: 1/R on a sphere cap of radius R texels, positive where convex.
    """
    scales = check_curvature_options(scales=scales, y=y, border=border)
    normals = normal_field(normals)

    def numpy():
        from .reference import curvature as reference

        return reference.normal_curvature(normals, scales=scales, y=y, border=border)

    return runtime.dispatch(
        backend,
        queue,
        numpy=numpy,
        opencl=lambda queue: _opencl_curvature(queue, normals, scales=scales, y=y, border=border),
    )


def curvature_mask(curvature, *, gain: float = 1.0) -> np.ndarray:
    """The grey mask ``0.5 + 0.5·clip(gain·κ, −1, 1)``: convex light, concave dark, flat 0.5.

    Parameters
    ----------
    curvature : (H, W) array_like
        Curvature κ, as ``normal_curvature`` returns it.
    gain : float
        Scale of κ before clipping.

    Returns
    -------
    mask : (H, W) float32 in [0, 1]
    """
    gain = finite_number(gain, name="gain")
    curvature = np.asarray(curvature, dtype=np.float32)
    return (0.5 + 0.5 * np.clip(np.float32(gain) * curvature, -1, 1)).astype(np.float32)


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """The one program variant this module builds."""
    return [("curvature", ())]


def _opencl_curvature(queue, normals, *, scales, y, border):
    import pyopencl as cl

    rows, cols = normals.shape[:2]
    count = rows * cols
    program = {
        name: runtime.get_kernel(queue.context, "curvature", name)
        for name in ("unit_xy", "gaussian_rows", "gaussian_columns", "divergence")
    }
    mf = cl.mem_flags
    context = queue.context
    source = cl.Buffer(context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=normals)
    xy = cl.Buffer(context, mf.READ_WRITE, count * 8)
    work = cl.Buffer(context, mf.READ_WRITE, count * 8)
    smooth = cl.Buffer(context, mf.READ_WRITE, count * 8)
    total = np.zeros((rows, cols), np.float32)
    total_buffer = cl.Buffer(context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=total)
    program["unit_xy"](queue, (count,), None, source, np.int32(count), xy)

    def table(n, radius):
        index = border_index(np.arange(-radius, n + radius), n, border).astype(np.int32)
        return cl.Buffer(context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=index)

    shape = (cols, rows)
    size = (np.int32(cols), np.int32(rows))
    y_sign = np.float32(1 if y == "opengl" else -1)
    for sigma in scales:
        planes = xy
        if sigma > 0:
            taps = gaussian_taps(sigma)
            radius = (len(taps) - 1) // 2
            weights = cl.Buffer(context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=taps)
            program["gaussian_rows"](
                queue, shape, None, xy, *size, weights, np.int32(radius), table(cols, radius), work
            )
            program["gaussian_columns"](
                queue, shape, None, work, *size, weights, np.int32(radius), table(rows, radius), smooth
            )
            planes = smooth
        program["divergence"](
            queue,
            shape,
            None,
            planes,
            *size,
            table(cols, 1),
            table(rows, 1),
            y_sign,
            np.float32(1 / len(scales)),
            total_buffer,
        )
    cl.enqueue_copy(queue, total, total_buffer)
    return total
