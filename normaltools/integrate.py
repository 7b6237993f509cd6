"""Normal map → height field: least-squares integration of the slope field.

docs/conventions.md ("Normal → height"): slopes ``p = −n.x/(s·n.z)``, ``q = +n.y/(s·n.z)``
(OpenGL), then Frankot–Chellappa ``H = (conj(Dc)·P + conj(Dr)·Q) / (|Dc|² + |Dr|²)`` with Dc, Dr
the frequency responses of the derivative that made the map. For a tiling map (``border="wrap"``) the transform
is the DFT; for a map that does not tile (``border="reflect"``, the height extended evenly across
each edge) it is the DCT-II of h (p and q in mixed DST-II/DCT-II bases), the Poisson solution with
Neumann borders. Passing the ``filter`` that made the map divides by that filter's own response,
so ``height → normal → height`` returns the height up to its mean wherever the response is
non-zero; frequencies where it vanishes (a gain below 10⁻³ of the ideal derivative's,
``|Dc|² + |Dr|² < 1e-6·(ωc² + ωr²)``) are set to 0 and counted.

The slopes and the per-frequency division are OpenCL kernels (``kernels/integrate.cl``, which
evaluates each filter's response in closed form from the taps of its ``height_filters`` row); the transforms are ``scipy.fft``
with worker threads. The reference (``reference/integrate.py``) uses ``numpy.fft``, the (2H, 2W) even extension
for ``reflect``, and measures each response as the DFT of the filter applied to an impulse: the
two share no code beyond the formulas.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import runtime
from .choices import FILTERS, INTEGRATION_BORDERS  # noqa: F401 (re-exported)
from .errors import InvalidDataError, UsageError
from .fields import check_y, finite_number
from .height_filters import HEIGHT_FILTERS
from .runtime import aligned_empty, fetch_outputs, zero_copy_device
from .vectors import normal_field

__all__ = [
    "DEFAULT_STRENGTH",
    "MIN_Z",
    "MIN_GAIN_SQUARED",
    "IntegrationReport",
    "check_integration_options",
    "normal_to_height",
    "division_options",
    "slope_options",
    "program_variants",
    "HEIGHT_CODE_MAX",
    "QuantizedHeight",
    "quantize_height",
]

log = logging.getLogger("normaltools")

#: Default strength: the same as height → normal's, so a round trip needs no option.
DEFAULT_STRENGTH = 8.0
#: A texel with n.z at most this fraction of its length has no finite slope (p = q = 0).
MIN_Z = 1e-3
#: Frequencies whose |Dc|² + |Dr|² is below this fraction of ωc² + ωr² are not determined: a
#: filter gain under 10⁻³ would amplify float32 normals' ≈ 1e-7 noise past 1e-4.
MIN_GAIN_SQUARED = 1e-6


@dataclass(frozen=True)
class IntegrationReport:
    """What ``normal_to_height(..., return_report=True)`` says besides the height.

    Attributes
    ----------
    residual : float
        ``‖D·h − (p, q)‖ / ‖(p, q)‖``: 0 for a map made from a height field with this filter,
        up to about 1 for slopes no height field has (0 when the slopes are all zero).
    undetermined_frequencies : int
        Frequencies (other than the mean) where the derivative's response vanishes; their height
        is set to 0.
    invalid_texels : int
        Texels with n.z ≤ 0.001·|n| (z ≤ 0 or zero length), given slope 0.
    """

    residual: float
    undetermined_frequencies: int
    invalid_texels: int


#: The largest code of a quantized height (16-bit storage).
HEIGHT_CODE_MAX = 65535


class QuantizedHeight(NamedTuple):
    """A height field stored as 16-bit codes: ``h = offset + scale · code / 65535``
    (``quantize_height``; ``dequantized`` inverts it within half a code)."""

    codes: np.ndarray  #: (H, W) uint16; the minimum height is 0, the maximum 65535
    offset: float  #: the height of code 0
    scale: float  #: the height of code 65535 minus the offset (0 for a flat field)

    def dequantized(self) -> np.ndarray:
        """The heights the codes stand for, (H, W) float64."""
        return self.offset + self.scale * (self.codes.astype(np.float64) / HEIGHT_CODE_MAX)

    def attributes(self) -> dict:
        """The metadata that lets a reader restore the heights: a TIFF ImageDescription (PNG
        text) in words, and the offset and scale as numbers."""
        return {
            "ImageDescription": f"normaltools height: h = {self.offset!r} + {self.scale!r} * code / {HEIGHT_CODE_MAX}",
            "normaltools:height_offset": self.offset,
            "normaltools:height_scale": self.scale,
        }


def quantize_height(height) -> QuantizedHeight:
    """Heights → 16-bit codes spanning their range: the minimum is code 0, the maximum 65535,
    rounded to nearest (``np.rint``: ties to even). A flat field is all 0 with scale 0.

    Parameters
    ----------
    height : (H, W) array_like
        Finite heights (``normal_to_height``'s result).

    Returns
    -------
    QuantizedHeight
        Codes, offset and scale; ``dequantized()`` is within ``scale / 131070`` of ``height``.
    """
    height = np.asarray(height)
    if height.ndim != 2 or height.size == 0:
        raise InvalidDataError(f"a height field is a non-empty (H, W) array, not shape {height.shape}")
    low, high = float(height.min()), float(height.max())
    if not (np.isfinite(low) and np.isfinite(high)):
        raise InvalidDataError("the heights are not all finite; they cannot be quantized")
    scale = high - low
    codes = (
        np.rint((height - low) / scale * HEIGHT_CODE_MAX).astype(np.uint16)
        if scale > 0
        else np.zeros(height.shape, np.uint16)
    )
    return QuantizedHeight(codes, low, scale)


def check_integration_options(*, strength=DEFAULT_STRENGTH, y="opengl", border="wrap", filter=None):
    """Validate integration options without data (``normal_to_height`` runs the same checks).

    Parameters
    ----------
    strength : float
        Finite, non-zero height of the range [0, 1] in texels.
    y : {"opengl", "directx"}
    border : str
        One of ``INTEGRATION_BORDERS``.
    filter : str, optional
        The height filter whose response to undo (one of ``FILTERS``).

    Returns
    -------
    float
        The strength.
    """
    strength = finite_number(strength, name="strength")
    if strength == 0:
        raise UsageError("strength must not be 0 (it divides the slopes)")
    if abs(strength) < np.finfo(np.float32).tiny:  # the slopes are float32: 1/s would be infinite
        raise UsageError(
            f"strength {strength:g} is too small: it divides the slopes, which are float32; "
            f"give at least {np.finfo(np.float32).tiny:.3g} in magnitude"
        )
    check_y(y)
    if border not in INTEGRATION_BORDERS:
        raise UsageError(f"border must be one of {', '.join(INTEGRATION_BORDERS)}, not {border!r}")
    if filter is not None and filter not in FILTERS:
        raise UsageError(f"filter must be None or one of {', '.join(FILTERS)}, not {filter!r}")
    if filter == "forward" and border == "reflect":
        raise UsageError(
            "the forward difference is not symmetric, so the even (reflect) extension "
            "cannot invert it; use border='wrap' or another filter"
        )
    return strength


def normal_to_height(
    normals,
    *,
    strength: float = DEFAULT_STRENGTH,
    y: str = "opengl",
    border: str = "wrap",
    filter: str | None = None,
    return_report: bool = False,
    backend: str | None = None,
    queue=None,
):
    """Integrate a normal map back to the height field it describes.

    Parameters
    ----------
    normals : (H, W, 3) array_like
        Tangent-space normals (decoded; any length: only the direction is used).
    strength : float
        The height of one unit of the result in texels, as ``height_to_normal``'s strength.
    y : {"opengl", "directx"}
    border : {"wrap", "reflect"}
        "wrap" for tiling maps (DFT), "reflect" for maps that do not tile (even extension, DCT).
    filter : str, optional
        The ``FILTERS`` name of the derivative that made the map: its response is inverted.
        None (default): the ideal derivative (same as "spectral"). "forward" needs "wrap".
    return_report : bool
        Also return an ``IntegrationReport`` (residual, undetermined frequencies, invalid texels).
    backend : {"auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    height : (H, W) float32
        Mean 0.
    report : IntegrationReport, only with ``return_report``

    Notes
    -----
    Texels with n.z ≤ 0.001·|n| (z ≤ 0, zero length) get slope 0 and are counted; the result is
    always finite.
    """
    strength = check_integration_options(strength=strength, y=y, border=border, filter=filter)
    normals = normal_field(normals)

    def numpy():
        from .reference import integrate as reference

        return reference.normal_to_height(normals, strength=strength, y=y, border=border, filter=filter)

    def opencl(queue):
        p, q, invalid = _opencl_slopes(queue, normals, strength=strength, y=y)
        solve = _periodic if border == "wrap" else _cosine
        return (*solve(queue, p, q, filter), invalid)

    height, residual, undetermined, invalid = runtime.dispatch(backend, queue, opencl=opencl, numpy=numpy)
    if undetermined:
        log.info("%d frequencies are not determined by this derivative; their height is 0", undetermined)
    with np.errstate(over="ignore", invalid="ignore"):
        finite = np.isfinite(height).all() and float(np.max(np.abs(height), initial=0)) <= np.finfo(np.float32).max
    if not finite:  # slopes over a tiny strength: no NaN or infinity leaves the library
        raise InvalidDataError(
            f"the heights overflow float32 (strength {strength:g} makes the slopes too steep); give a larger strength"
        )
    height = height.astype(np.float32)
    if not return_report:
        return height
    return height, IntegrationReport(residual, undetermined, invalid)


def _workers():
    return max(1, os.cpu_count() or 1)


def division_options(device, filter) -> tuple[str, ...]:
    """The build options of ``kernels/integrate.cl``'s division (and its axis responses) on
    ``device`` for ``filter`` (None: the ideal derivative, "spectral")."""
    defines, _ = runtime.device_real_type(device, np.float64)
    defines.update(HEIGHT_FILTERS[filter or "spectral"].kernel_defines())
    defines["MIN_GAIN_SQUARED"] = repr(MIN_GAIN_SQUARED)
    return runtime.build_options(defines)


def slope_options(device) -> tuple[str, ...]:
    """The build options of ``kernels/integrate.cl``'s slopes on ``device`` (without the
    divisions, which need a filter)."""
    defines, _ = runtime.device_real_type(device, np.float64)
    defines["SLOPES_ONLY"] = None
    return runtime.build_options(defines)


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant this module can build: the slopes' and each filter's division."""
    return [("integrate", slope_options(device))] + [
        ("integrate", division_options(device, filter)) for filter in (None, *FILTERS)
    ]


def _run_division(queue, name, P, Q, filter, width):
    """``kernels/integrate.cl``'s ``name`` (periodic_division or cosine_division) on the spectra
    P and Q: returns (the solved spectrum, which replaces P; Σ misfit; Σ total; undetermined)."""
    import pyopencl as cl

    _, real = runtime.real_type(queue, np.float64)
    options = division_options(queue.device, filter)
    kernel = runtime.get_kernel(queue.context, "integrate", name, options)
    if P.dtype.kind == "c":
        element = np.complex128 if real == np.float64 else np.complex64
    else:
        element = real
    P = np.ascontiguousarray(P, dtype=element)
    Q = np.ascontiguousarray(Q, dtype=element)
    rows = P.shape[0]
    mf = cl.mem_flags
    # On a CPU device P and Q are the buffers (USE_HOST_PTR; the solution overwrites P in place);
    # elsewhere one copy each way.
    in_place = zero_copy_device(queue)
    P, p_buffer = runtime.host_buffer(queue, P, access="read_write", in_place=in_place)  # P: the solution
    Q, q_buffer = runtime.host_buffer(queue, Q, access="read", in_place=in_place)
    sums = [np.empty(rows, real), np.empty(rows, real), np.empty(rows, np.int32)]  # misfit, total, count
    sum_buffers = [cl.Buffer(queue.context, mf.WRITE_ONLY, array.nbytes) for array in sums]
    # the column responses once: ω = 2πk/W on the half spectrum, πk/W in the cosine basis
    count, nyquist_n, step = (
        (width // 2 + 1, width, 2 * np.pi / width) if name == "periodic_division" else (width, 2 * width, np.pi / width)
    )
    columns = cl.Buffer(queue.context, mf.READ_WRITE, count * 4 * real.itemsize)
    table_kernel = runtime.get_kernel(queue.context, "integrate", "axis_responses", options)
    table_kernel(queue, (count,), None, np.int32(count), np.int32(nyquist_n), real.type(step), columns)
    kernel(queue, (rows,), None, p_buffer, q_buffer, np.int32(width), np.int32(rows), columns, *sum_buffers)
    fetch_outputs(queue, [P], [p_buffer], in_place=in_place)
    fetch_outputs(queue, sums, sum_buffers, in_place=False)  # one value a row: device buffers, copied
    misfit, total, counts = sums
    return P, float(misfit.sum(dtype=np.float64)), float(total.sum(dtype=np.float64)), int(counts.sum())


def _periodic(queue, p, q, filter):
    """Frankot–Chellappa on the real DFT grid: scipy.fft.rfft2, the division on the device."""
    import scipy.fft

    rows, cols = p.shape
    P = scipy.fft.rfft2(p, workers=_workers())
    Q = scipy.fft.rfft2(q, workers=_workers())
    H, misfit, total, undetermined = _run_division(queue, "periodic_division", P, Q, filter, cols)
    # np.asarray (no copy) because the checker reads scipy.fft's uarray dispatchers as returning
    # their dispatch tuple
    height = np.asarray(scipy.fft.irfft2(H.astype(np.complex128, copy=False), s=(rows, cols), workers=_workers()))
    return height - height.mean(), _ratio(misfit, total), undetermined - 1


def _cosine(queue, p, q, filter):
    """The even (reflect) extension in cosine bases: h = Σ A·C_k(c)·C_l(r), C_k(c) = cos(πk(c+½)/W);
    p is a DST-II in columns × DCT-II in rows, q the transpose (orthonormal scipy.fft transforms),
    solved per frequency on the device (``cosine_division``)."""
    import scipy.fft

    rows, cols = p.shape
    workers = _workers()
    # np.asarray (no copy): as in _periodic
    p_hat = np.asarray(
        scipy.fft.dst(
            scipy.fft.dct(p, type=2, axis=0, norm="ortho", workers=workers),
            type=2,
            axis=1,
            norm="ortho",
            workers=workers,
        )
    )
    q_hat = np.asarray(
        scipy.fft.dst(
            scipy.fft.dct(q, type=2, axis=1, norm="ortho", workers=workers),
            type=2,
            axis=0,
            norm="ortho",
            workers=workers,
        )
    )
    P = np.zeros((rows, cols))
    Q = np.zeros((rows, cols))
    P[:, 1:] = p_hat[:, :-1]  # DST index j is frequency j + 1; the last (k = W) has no height term
    Q[1:, :] = q_hat[:-1, :]
    A, misfit, total, undetermined = _run_division(queue, "cosine_division", P, Q, filter, cols)
    height = np.asarray(
        scipy.fft.idct(
            scipy.fft.idct(A.astype(np.float64, copy=False), type=2, axis=0, norm="ortho", workers=workers),
            type=2,
            axis=1,
            norm="ortho",
            workers=workers,
        )
    )
    dropped = float(np.sum(p_hat[:, -1] ** 2) + np.sum(q_hat[-1, :] ** 2))
    return height - height.mean(), _ratio(misfit + dropped, total + dropped), undetermined - 1


def _ratio(misfit, total):
    return float(np.sqrt(max(misfit, 0.0) / total)) if total > 0 else 0.0


def _opencl_slopes(queue, normals, *, strength, y):
    _, real = runtime.real_type(queue, np.float64)
    kernel = runtime.get_kernel(queue.context, "integrate", "slopes", slope_options(queue.device))
    rows, cols = normals.shape[:2]
    count = rows * cols
    # On a CPU device the kernel reads the normals and writes page-aligned p, q and the invalid
    # flags in place (USE_HOST_PTR); elsewhere one copy each way.
    in_place = zero_copy_device(queue)
    slopes = [
        aligned_empty((rows, cols), real),
        aligned_empty((rows, cols), real),
        aligned_empty((rows, cols), np.uint8),
    ]
    normals, source = runtime.host_buffer(queue, normals, access="read", in_place=in_place)
    slope_buffers = [runtime.host_buffer(queue, x, access="write", in_place=in_place)[1] for x in slopes]
    kernel(
        queue,
        (count,),
        None,
        source,
        np.int32(count),
        real.type(1 / strength),
        real.type(1 if y == "opengl" else -1),
        *slope_buffers,
    )
    fetch_outputs(queue, slopes, slope_buffers, in_place=in_place)
    p, q, invalid = slopes
    return p.astype(np.float64, copy=False), q.astype(np.float64, copy=False), int(np.count_nonzero(invalid))
