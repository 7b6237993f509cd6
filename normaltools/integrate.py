"""Normal map → height field: least-squares integration of the slope field.

DESIGN.md ("Normal → height"): slopes ``p = −n.x/(s·n.z)``, ``q = +n.y/(s·n.z)`` (OpenGL), then
Frankot–Chellappa ``H = (conj(Dc)·P + conj(Dr)·Q) / (|Dc|² + |Dr|²)`` with Dc, Dr the frequency
responses of the derivative that made the map. For a tiling map (``border="wrap"``) the transform
is the DFT; for a map that does not tile (``border="reflect"``, the height extended evenly across
each edge) it is the DCT-II of h (p and q in mixed DST-II/DCT-II bases), the Poisson solution with
Neumann borders. Passing the ``filter`` that made the map divides by that filter's own response,
so ``height → normal → height`` returns the height up to its mean wherever the response is
non-zero; frequencies where it vanishes (a gain below 10⁻³ of the ideal derivative's,
``|Dc|² + |Dr|² < 1e-6·(ωc² + ωr²)``) are set to 0 and counted.

The slopes are a per-texel OpenCL kernel (``kernels/integrate.cl``); the transforms are
``scipy.fft`` with worker threads, and the responses are written in closed form from each filter's
taps. The reference (``reference/integrate.py``) uses ``numpy.fft``, the (2H, 2W) even extension
for ``reflect``, and measures each response as the DFT of the filter applied to an impulse: the
two share no code beyond the formulas.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass

import numpy as np

from . import runtime
from .choices import FILTERS, INTEGRATION_BORDERS  # noqa: F401 (re-exported)
from .errors import UsageError
from .fields import check_y, finite_number, normal_field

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


def check_integration_options(*, strength=DEFAULT_STRENGTH, y="opengl", border="wrap", filter=None):
    """Validate the options without data; returns the strength as a float."""
    strength = finite_number(strength, name="strength")
    if strength == 0:
        raise UsageError("strength must not be 0 (it divides the slopes)")
    check_y(y)
    if border not in INTEGRATION_BORDERS:
        raise UsageError(f"border must be one of {', '.join(INTEGRATION_BORDERS)}, not {border!r}")
    if filter is not None and filter not in FILTERS:
        raise UsageError(f"filter must be None or one of {', '.join(FILTERS)}, not {filter!r}")
    if filter == "forward" and border == "reflect":
        raise UsageError("the forward difference is not symmetric, so the even (reflect) extension "
                         "cannot invert it; use border='wrap' or another filter")
    return strength


def normal_to_height(normals, *, strength: float = DEFAULT_STRENGTH, y: str = "opengl",
                     border: str = "wrap", filter: str | None = None, return_report: bool = False,
                     backend: str | None = None, queue=None):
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
    kind, queue = runtime.resolve_backend(backend, queue)
    if kind == "numpy":
        from .reference import integrate as reference

        height, residual, undetermined, invalid = reference.normal_to_height(
            normals, strength=strength, y=y, border=border, filter=filter)
    else:
        p, q, invalid = _opencl_slopes(queue, normals, strength=strength, y=y)
        if border == "wrap":
            height, residual, undetermined = _periodic(p, q, filter)
        else:
            height, residual, undetermined = _cosine(p, q, filter)
    if undetermined:
        log.info("%d frequencies are not determined by this derivative; their height is 0", undetermined)
    height = height.astype(np.float32)
    if not return_report:
        return height
    return height, IntegrationReport(residual, undetermined, invalid)


def _workers():
    return max(1, os.cpu_count() or 1)


def derivative_taps(filter):
    """(d(ω), R(ω)): the 1-D derivative response along an axis and the smoothing across it.

    Closed forms of the taps in ``FILTERS``: a difference h[c+j] − h[c−j] responds 2i·sin(jω),
    a symmetric smoothing tap pair cos(jω); the forward difference e^{iω} − 1.
    """
    def ideal(w, n):
        d = 1j * w
        if n % 2 == 0:
            d[n // 2] = 0  # the Nyquist bin of an even length carries no derivative
        return d

    def central(w):
        return 1j * np.sin(w)

    one = lambda w: np.ones_like(w)  # noqa: E731
    return {
        None: (ideal, one),
        "spectral": (ideal, one),
        "forward": (lambda w, n: np.exp(1j * w) - 1, one),
        "central": (lambda w, n: central(w), one),
        "sobel3": (lambda w, n: central(w), lambda w: (1 + np.cos(w)) / 2),
        "scharr": (lambda w, n: central(w), lambda w: (10 + 6 * np.cos(w)) / 16),
        "prewitt": (lambda w, n: central(w), lambda w: (1 + 2 * np.cos(w)) / 3),
        "sobel5": (lambda w, n: 1j * (np.sin(w) / 2 + np.sin(2 * w) / 4),
                   lambda w: (6 + 8 * np.cos(w) + 2 * np.cos(2 * w)) / 16),
    }[filter]


def _periodic(p, q, filter):
    """Frankot–Chellappa on the real DFT grid (scipy.fft.rfft2)."""
    import scipy.fft

    rows, cols = p.shape
    derivative, smoothing = derivative_taps(filter)
    w_col = 2 * np.pi * np.fft.rfftfreq(cols)  # ω along columns, 0 … π
    w_row = 2 * np.pi * np.fft.fftfreq(rows)  # ω along rows, −π … π
    # the ideal derivative's Nyquist rule needs the full-length grid: rfftfreq ends at +Nyquist
    d_col = derivative(2 * np.pi * np.fft.fftfreq(cols), cols)[: cols // 2 + 1]
    if cols % 2 == 0 and filter in (None, "spectral"):
        d_col[-1] = 0
    d_row = derivative(w_row, rows)
    Dc = d_col[None, :] * smoothing(w_row)[:, None]
    Dr = d_row[:, None] * smoothing(w_col)[None, :]
    P = scipy.fft.rfft2(p, workers=_workers())
    Q = scipy.fft.rfft2(q, workers=_workers())
    denominator = Dc.real ** 2 + Dc.imag ** 2 + Dr.real ** 2 + Dr.imag ** 2
    determined = (denominator >= MIN_GAIN_SQUARED * (w_col[None, :] ** 2 + w_row[:, None] ** 2)) & (denominator > 0)
    determined[0, 0] = False
    H = (np.conj(Dc) * P + np.conj(Dr) * Q) / np.where(determined, denominator, 1.0)
    H[~determined] = 0
    height = scipy.fft.irfft2(H, s=(rows, cols), workers=_workers())
    # Parseval on the half spectrum: interior columns stand for two bins each
    weight = np.full(H.shape[1], 2.0)
    weight[0] = 1.0
    if cols % 2 == 0:
        weight[-1] = 1.0
    misfit = (np.abs(Dc * H - P) ** 2 + np.abs(Dr * H - Q) ** 2) @ weight
    total = (np.abs(P) ** 2 + np.abs(Q) ** 2) @ weight
    residual = _ratio(misfit.sum(), total.sum())
    undetermined_bins = (~determined).astype(np.int64) @ weight.astype(np.int64)
    undetermined = int(undetermined_bins.sum()) - 1
    return height - height.mean(), residual, undetermined


def _cosine(p, q, filter):
    """The even (reflect) extension in cosine bases: h = Σ A·C_k(c)·C_l(r), C_k(c) = cos(πk(c+½)/W).

    A column derivative of C_k (antisymmetric taps) is −S(ω_k)·sin(ω_k(c+½)) and the smoothing
    across it multiplies by R(ω_l), so p is a DST-II in columns × DCT-II in rows of
    a·A with a = −S(ω_k)·R(ω_l), and q the transpose; orthonormal transforms make the least-squares
    solution A = (a·P + b·Q) / (a² + b²) per frequency. Each S is the imaginary part of the
    periodic response d(ω) = i·S(ω).
    """
    import scipy.fft

    rows, cols = p.shape
    derivative, smoothing = derivative_taps(filter)
    w_col = np.pi * np.arange(cols) / cols
    w_row = np.pi * np.arange(rows) / rows
    # the ideal derivative here is ω itself (frequency πk/W of the 2W-periodic extension)
    s_col = w_col if filter in (None, "spectral") else derivative(w_col, 2 * cols).imag
    s_row = w_row if filter in (None, "spectral") else derivative(w_row, 2 * rows).imag
    a = -s_col[None, :] * smoothing(w_row)[:, None]
    b = -s_row[:, None] * smoothing(w_col)[None, :]
    workers = _workers()
    p_hat = scipy.fft.dst(scipy.fft.dct(p, type=2, axis=0, norm="ortho", workers=workers),
                          type=2, axis=1, norm="ortho", workers=workers)
    q_hat = scipy.fft.dst(scipy.fft.dct(q, type=2, axis=1, norm="ortho", workers=workers),
                          type=2, axis=0, norm="ortho", workers=workers)
    P = np.zeros((rows, cols))
    Q = np.zeros((rows, cols))
    P[:, 1:] = p_hat[:, :-1]  # DST index j is frequency j + 1; the last (k = W) has no height term
    Q[1:, :] = q_hat[:-1, :]
    denominator = a * a + b * b
    determined = (denominator >= MIN_GAIN_SQUARED * (w_col[None, :] ** 2 + w_row[:, None] ** 2)) & (denominator > 0)
    determined[0, 0] = False
    A = np.where(determined, (a * P + b * Q) / np.where(determined, denominator, 1.0), 0.0)
    height = scipy.fft.idct(scipy.fft.idct(A, type=2, axis=0, norm="ortho", workers=workers),
                            type=2, axis=1, norm="ortho", workers=workers)
    misfit = (np.sum((a * A - P) ** 2) + np.sum((b * A - Q) ** 2)
              + np.sum(p_hat[:, -1] ** 2) + np.sum(q_hat[-1, :] ** 2))
    total = np.sum(p_hat ** 2) + np.sum(q_hat ** 2)
    undetermined = int(np.count_nonzero(~determined)) - 1
    return height - height.mean(), _ratio(misfit, total), undetermined


def _ratio(misfit, total):
    return float(np.sqrt(max(misfit, 0.0) / total)) if total > 0 else 0.0


def _opencl_slopes(queue, normals, *, strength, y):
    import pyopencl as cl

    defines, real = runtime.real_type(queue, np.float64)
    kernel = runtime.get_kernel(queue.context, "integrate", "slopes", runtime.build_options(defines))
    rows, cols = normals.shape[:2]
    count = rows * cols
    mf = cl.mem_flags
    source = cl.Buffer(queue.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=normals)
    p = np.empty((rows, cols), real)
    q = np.empty((rows, cols), real)
    invalid = np.empty((rows, cols), np.uint8)
    p_buffer = cl.Buffer(queue.context, mf.WRITE_ONLY, p.nbytes)
    q_buffer = cl.Buffer(queue.context, mf.WRITE_ONLY, q.nbytes)
    invalid_buffer = cl.Buffer(queue.context, mf.WRITE_ONLY, invalid.nbytes)
    kernel(queue, (count,), None, source, np.int32(count), real.type(1 / strength),
           real.type(1 if y == "opengl" else -1), p_buffer, q_buffer, invalid_buffer)
    cl.enqueue_copy(queue, p, p_buffer)
    cl.enqueue_copy(queue, q, q_buffer)
    cl.enqueue_copy(queue, invalid, invalid_buffer)
    return p.astype(np.float64, copy=False), q.astype(np.float64, copy=False), int(np.count_nonzero(invalid))
