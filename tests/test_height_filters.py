"""The height filter table: each row's taps and response against the literature's closed forms,
the kernels' defines generated from it, and a build without a filter failing (never a fallback)."""

from __future__ import annotations

import numpy as np
import pytest

from normaltools import runtime
from normaltools.choices import FILTERS
from normaltools.errors import UsageError
from normaltools.height_filters import HEIGHT_FILTERS, LOCAL_FILTERS, height_filter

#: Angular frequencies per texel over (−π, π], the Nyquist frequency included.
OMEGA = np.linspace(-np.pi, np.pi, 97)[1:]

#: The literature's closed forms (docs/conventions.md, "Height → normal"): the derivative's
#: response d(ω) to e^{iωc} and the cross-axis smoothing's R(ω).
ANALYTIC = {
    "forward": (lambda w: np.exp(1j * w) - 1, lambda w: np.ones_like(w)),
    "central": (lambda w: 1j * np.sin(w), lambda w: np.ones_like(w)),
    "sobel3": (lambda w: 1j * np.sin(w), lambda w: (1 + np.cos(w)) / 2),
    "scharr": (lambda w: 1j * np.sin(w), lambda w: (10 + 6 * np.cos(w)) / 16),
    "prewitt": (lambda w: 1j * np.sin(w), lambda w: (1 + 2 * np.cos(w)) / 3),
    "sobel5": (
        lambda w: 1j * (np.sin(w) / 2 + np.sin(2 * w) / 4),
        lambda w: (6 + 8 * np.cos(w) + 2 * np.cos(2 * w)) / 16,
    ),
    "spectral": (lambda w: 1j * np.where(np.abs(w) == np.pi, 0, w), lambda w: np.ones_like(w)),
}

#: The 2-D kernels as published (∂/∂col: columns left to right, rows top to bottom), divided by
#: their ramp gain.
KERNELS = {
    "forward": np.array([[0, -1, 1]]) / 1,
    "central": np.array([[-1, 0, 1]]) / 2,
    "sobel3": np.array([[-1, 0, 1], [-2, 0, 2], [-1, 0, 1]]) / 8,
    "scharr": np.array([[-3, 0, 3], [-10, 0, 10], [-3, 0, 3]]) / 32,
    "prewitt": np.array([[-1, 0, 1], [-1, 0, 1], [-1, 0, 1]]) / 6,
    "sobel5": np.outer([1, 4, 6, 4, 1], [-1, -2, 0, 2, 1]) / 128,
}


def test_every_filter_has_a_closed_form_and_a_cli_name():
    assert set(ANALYTIC) == set(HEIGHT_FILTERS) == set(FILTERS)
    assert set(KERNELS) == set(LOCAL_FILTERS)
    assert HEIGHT_FILTERS["spectral"].is_global and "spectral" not in LOCAL_FILTERS


@pytest.mark.parametrize("name", list(HEIGHT_FILTERS))
def test_response_is_the_closed_form(name):
    row = HEIGHT_FILTERS[name]
    derivative, smoothing = ANALYTIC[name]
    np.testing.assert_allclose(row.derivative_response(OMEGA), derivative(OMEGA), rtol=0, atol=1e-15)
    np.testing.assert_allclose(row.smoothing_response(OMEGA), smoothing(OMEGA), rtol=0, atol=1e-15)
    w_col, w_row = np.meshgrid(OMEGA, OMEGA[::7])
    d_col, d_row = row.frequency_response(w_col, w_row)
    np.testing.assert_allclose(d_col, derivative(w_col) * smoothing(w_row), atol=1e-15)
    np.testing.assert_allclose(d_row, derivative(w_row) * smoothing(w_col), atol=1e-15)


@pytest.mark.parametrize("name", list(LOCAL_FILTERS))
def test_taps_are_the_published_kernel_with_unit_ramp_gain(name):
    row = HEIGHT_FILTERS[name]
    taps = np.array(row.derivative_taps) / row.derivative_divisor
    smoothing = np.array(row.smoothing_taps) / row.smoothing_divisor
    kernel = np.outer(smoothing, taps)
    published = KERNELS[name]
    pad = (kernel.shape[0] - published.shape[0]) // 2
    np.testing.assert_array_equal(kernel, np.pad(published, ((pad, pad), (0, 0))))
    offsets = np.arange(-row.radius, row.radius + 1)
    assert taps @ offsets == 1  # h = column: ∂h/∂col = 1
    assert taps.sum() == 0 and smoothing.sum() == 1  # flat fields give 0, constants pass
    assert row.radius == (len(published[0]) - 1) // 2


@pytest.mark.parametrize("name", list(LOCAL_FILTERS))
def test_response_is_what_the_reference_measures(name):
    """The reference measures a response as the DFT of its filter applied to an impulse."""
    from normaltools.reference import integrate as reference

    shape = (12, 10)
    d_col, d_row = reference.derivative_response(shape, name)
    w_row, w_col = np.meshgrid(
        2 * np.pi * np.fft.fftfreq(shape[0]), 2 * np.pi * np.fft.fftfreq(shape[1]), indexing="ij"
    )
    expected_col, expected_row = HEIGHT_FILTERS[name].frequency_response(w_col, w_row)
    np.testing.assert_allclose(d_col, expected_col, atol=1e-12)
    np.testing.assert_allclose(d_row, expected_row, atol=1e-12)


def test_kernel_defines_come_from_the_table():
    from normaltools import height

    defines = height.kernel_defines("sobel5", "float32", "float", 3)
    assert {key: defines[key] for key in HEIGHT_FILTERS["sobel5"].kernel_defines()} == {
        "FILTER_RADIUS": 2,
        "FILTER_DERIVATIVE": "-1,-2,0,2,1",
        "FILTER_DIFFERENCES": 2,
        "FILTER_WEIGHTS": "2,1",
        "FILTER_AHEAD": "1,2",
        "FILTER_BEHIND": "1,2",
        "FILTER_DERIVATIVE_DIVISOR": 8,
        "FILTER_SMOOTHING": "1,4,6,4,1",
        "FILTER_SMOOTHING_DIVISOR": 16,
    }
    assert HEIGHT_FILTERS["forward"].kernel_defines()["FILTER_SMOOTHING"] == "0,1,0"
    assert HEIGHT_FILTERS["spectral"].kernel_defines() == {"FILTER_IDEAL": None}
    assert [height.filter_radius(name) for name in LOCAL_FILTERS] == [1, 1, 1, 1, 1, 2]
    with pytest.raises(UsageError, match="filter must be one of forward, central"):
        height_filter("sobel")


def _build(queue, name, defines):
    import pyopencl as cl

    options = [f"-I{runtime.kernels_dir()}", "-cl-std=CL1.2", *runtime.build_options(defines)]
    return cl.Program(queue.context, runtime.kernel_source(name)).build(options=options)


#: Each kernel that takes a filter, with the defines it needs besides the filter's.
OTHER_DEFINES = {
    "height": {
        "HEIGHT_T": "float",
        "OUTPUT_FLOAT3": None,
        "CHANNELS": 3,
        "ROWS_PER_ITEM": 8,
        "MAX_SLOPE_SQUARED": "1e36f",
        "VECTOR_WIDTH": 8,
    },
    "integrate": {"REAL_IS_DOUBLE": None},
}


@pytest.mark.kernels
@pytest.mark.parametrize("kernel", list(OTHER_DEFINES))
@pytest.mark.filterwarnings("ignore:Non-empty compiler output")  # the builds' notes (the #error's, warnings)
def test_a_build_without_a_known_filter_is_an_error(queue, kernel):
    """No fallback: the taps missing, or a filter named the old way (FILTER_SOBEL3), or a misspelt
    one, fail the build with the kernel's #error; the table's own defines build."""
    import pyopencl as cl

    from normaltools import integrate

    other = dict(OTHER_DEFINES[kernel])
    if kernel == "integrate":
        other = dict(runtime.device_real_type(queue.device, np.float64)[0])
    # (a device that builds nothing here, PoCL on a CPU its LLVM lacks, is left out by conftest.py)
    _build(queue, kernel, {**other, **HEIGHT_FILTERS["sobel5"].kernel_defines()})
    if kernel == "integrate":
        _build(queue, kernel, {**other, "FILTER_IDEAL": None})
        assert "-DFILTER_IDEAL" in integrate.division_options(queue.device, None)
        _build(queue, kernel, {**other, "SLOPES_ONLY": None})  # the slopes alone need no filter
    for wrong in ({}, {"FILTER_SOBEL3": None}, {"FILTER_SOBLE3": None}):
        with pytest.raises(cl.RuntimeError, match="define (FILTER_IDEAL or )?a filter's taps"):
            _build(queue, kernel, {**other, **wrong})


@pytest.mark.kernels
@pytest.mark.parametrize("name", [*HEIGHT_FILTERS, None])
def test_the_kernel_evaluates_the_tables_response(queue, name):
    """kernels/integrate.cl's axis_responses (what normal_to_height divides by) against the
    row's derivative_response and smoothing_response, at ω = k·π/16."""
    import pyopencl as cl

    from normaltools import integrate

    _, real = runtime.device_real_type(queue.device, np.float64)
    options = integrate.division_options(queue.device, name)
    kernel = runtime.get_kernel(queue.context, "integrate", "axis_responses", options)
    count, bins = 17, 32  # ω from 0 to π; the ideal derivative's Nyquist bin is k = 16 of 32
    table = np.empty((count, 4), real)
    buffer = cl.Buffer(queue.context, cl.mem_flags.WRITE_ONLY, table.nbytes)
    kernel(queue, (count,), None, np.int32(count), np.int32(bins), real.type(np.pi / 16), buffer)
    cl.enqueue_copy(queue, table, buffer)
    row = HEIGHT_FILTERS[name or "spectral"]
    omega = np.arange(count) * np.pi / 16
    derivative = row.derivative_response(omega)
    tolerance = 1e-14 if real == np.float64 else 1e-6
    np.testing.assert_allclose(table[:, 0], derivative.real, atol=tolerance)
    np.testing.assert_allclose(table[:, 1], derivative.imag, atol=tolerance)
    np.testing.assert_allclose(table[:, 2], row.smoothing_response(omega), atol=tolerance)
