"""Normal → height: kernel+scipy path vs the numpy.fft reference, round trips through every
filter's own response, closed forms, degenerate texels."""

from __future__ import annotations

import numpy as np
import pytest
from comparison import assert_close, assert_equal

import normaltools.integrate as integrate_module
from normaltools import height_to_normal, height_to_normal_map, normal_to_height
from normaltools.errors import InvalidDataError, UsageError
from normaltools.height_filters import HEIGHT_FILTERS, LOCAL_FILTERS
from normaltools.reference import integrate as reference

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)


FILTERS = (*HEIGHT_FILTERS, None)  # every row of the table, and None (the ideal derivative)
SHAPES = [(33, 45), (32, 48), (1, 1), (1, 16), (9, 1), (20, 7)]
SHAPE_IDS = ["odd", "even", "1x1", "1xN", "Nx1", "non-square"]
#: (border, filter): every filter with wrap; with reflect, the symmetric ones height_to_normal
#: offers there (forward is refused, tested below; the ideal reflect case is a closed form below).
ROUND_TRIPS = [("wrap", f) for f in FILTERS] + [("reflect", f) for f in LOCAL_FILTERS if f != "forward"]


def _determined_height(rng, shape, filter, border):
    """A random height field without the frequencies where the filter's response is below 0.1
    (float32 normals carry ≈ 1e-7 relative noise; dividing by the response amplifies it by 1/|D|)."""
    h = rng.normal(size=shape)
    rows, cols = shape
    if border == "reflect":
        from scipy.fft import dctn, idctn

        Dc, Dr = reference.derivative_response((2 * rows, 2 * cols), filter)
        keep = (np.abs(Dc) ** 2 + np.abs(Dr) ** 2)[:rows, :cols] > 1e-2
        return idctn(dctn(h, norm="ortho") * keep, norm="ortho")
    Dc, Dr = reference.derivative_response(shape, filter)
    keep = np.abs(Dc) ** 2 + np.abs(Dr) ** 2 > 1e-2
    return np.fft.ifft2(np.fft.fft2(h) * keep).real


def _normals(h, filter, border, strength=4.0):
    return height_to_normal(h, strength=strength, filter=filter or "spectral", border=border, backend="numpy")


@pytest.mark.parametrize("shape", SHAPES, ids=SHAPE_IDS)
@pytest.mark.parametrize("border,filter", ROUND_TRIPS, ids=lambda v: str(v or "ideal"))
def test_round_trip_and_backends_agree(queue, rng, shape, filter, border):
    h = 0.05 * _determined_height(rng, shape, filter, border)
    normals = _normals(h, filter, border)
    for y in ("opengl", "directx"):
        n = normals if y == "opengl" else normals * np.array([1, -1, 1], np.float32)
        got, got_report = normal_to_height(
            n, strength=4.0, y=y, filter=filter, border=border, return_report=True, queue=queue
        )
        expected, expected_report = normal_to_height(
            n, strength=4.0, y=y, filter=filter, border=border, return_report=True, backend="numpy"
        )
        assert got.dtype == np.float32 and expected.dtype == np.float32 and got.shape == shape
        assert_close(got, expected, atol=1e-6)
        assert got_report.undetermined_frequencies == expected_report.undetermined_frequencies
        assert abs(got_report.residual - expected_report.residual) < 1e-6
        scale = max(1e-12, float(np.abs(h).max()))
        assert_close(expected, h - h.mean(), atol=1e-4 * scale)  # float32 normals' noise over gains ≥ 1e-3
        assert expected_report.residual < 1e-5


@pytest.mark.parametrize(
    "border,filter", [("wrap", None), ("wrap", "sobel3"), ("reflect", "sobel5")], ids=lambda v: str(v or "ideal")
)
def test_copying_path_matches_the_reference(queue, rng, monkeypatch, border, filter):
    """The GPU path (device buffers, one copy each way), forced on this CPU device: the slopes, the
    invalid flags and the division come back as the reference computes them and, bit for bit, as
    the in-place path does."""
    h = 0.05 * _determined_height(rng, (33, 45), filter, border)
    normals = _normals(h, filter, border)
    normals[4, 7] = normals[20, 30] = (0, 0, -1)  # texels without a slope: counted
    options = dict(strength=4.0, filter=filter, border=border, return_report=True)
    in_place, in_place_report = normal_to_height(normals, queue=queue, **options)
    monkeypatch.setattr(integrate_module, "zero_copy_device", lambda queue: False)
    copied, report = normal_to_height(normals, queue=queue, **options)
    expected, expected_report = normal_to_height(normals, backend="numpy", **options)
    assert copied.dtype == np.float32
    assert_close(copied, expected, atol=1e-6)
    assert report.invalid_texels == expected_report.invalid_texels == 2
    assert report.undetermined_frequencies == expected_report.undetermined_frequencies
    assert abs(report.residual - expected_report.residual) < 1e-6
    assert_equal(copied, in_place)
    assert report == in_place_report


def test_ideal_derivative_recovers_a_band_limited_sinusoid(backend):
    rows, cols = np.mgrid[0:48, 0:64]
    h = 0.3 * np.sin(2 * np.pi * 3 * cols / 64) * np.cos(2 * np.pi * 2 * rows / 48)
    # the exact normal of h: ∂h/∂col, ∂h/∂row in closed form
    d_col = 0.3 * 2 * np.pi * 3 / 64 * np.cos(2 * np.pi * 3 * cols / 64) * np.cos(2 * np.pi * 2 * rows / 48)
    d_row = -0.3 * 2 * np.pi * 2 / 48 * np.sin(2 * np.pi * 3 * cols / 64) * np.sin(2 * np.pi * 2 * rows / 48)
    s = 5.0
    n = np.stack([-s * d_col, s * d_row, np.ones_like(h)], axis=-1)
    got = normal_to_height(n / np.linalg.norm(n, axis=-1, keepdims=True), strength=s, **backend.options)
    assert_close(got, h, atol=2e-6)


def test_reflect_ideal_recovers_a_cosine_field_that_does_not_tile(backend):
    """h = cos(πk(c+½)/W)·cos(πl(r+½)/H) is a DCT-II basis function: exact under reflect."""
    rows, cols = np.mgrid[0:30, 0:44].astype(np.float64)
    wc, wr = np.pi * 3 / 44, np.pi * 5 / 30
    h = 0.2 * np.cos(wc * (cols + 0.5)) * np.cos(wr * (rows + 0.5))
    d_col = -0.2 * wc * np.sin(wc * (cols + 0.5)) * np.cos(wr * (rows + 0.5))
    d_row = -0.2 * wr * np.cos(wc * (cols + 0.5)) * np.sin(wr * (rows + 0.5))
    n = np.stack([-2 * d_col, 2 * d_row, np.ones_like(h)], axis=-1)
    got, report = normal_to_height(n, strength=2, border="reflect", return_report=True, **backend.options)
    assert_close(got, h, atol=2e-6)
    assert report.residual < 1e-5


@pytest.mark.stability
def test_residual_of_a_curl_field_is_large(rng, backend):
    """p = −r, q = c (a rotation) is no height field: the least squares keep nothing of it."""
    rows, cols = np.mgrid[0:32, 0:32].astype(np.float64)
    p = np.sin(2 * np.pi * rows / 32)
    q = -np.sin(2 * np.pi * cols / 32)  # ∂p/∂row − ∂q/∂col ≠ 0 everywhere
    n = np.stack([-p, q, np.ones_like(p)], axis=-1)
    height, report = normal_to_height(n, strength=1, return_report=True, **backend.options)
    assert report.residual > 0.99
    assert np.isfinite(height).all()


@pytest.mark.stability
@pytest.mark.parametrize("border", ["wrap", "reflect"])
def test_degenerate_texels_give_slope_zero(backend, border):
    n = np.zeros((5, 6, 3), np.float32)
    n[..., 2] = 1
    n[1, 2] = (0, 0, 0)
    n[3, 4] = (0.5, 0, -1)
    n[2, 2] = (1, 0, 0)
    height, report = normal_to_height(n, border=border, return_report=True, **backend.options)
    assert np.isfinite(height).all()
    assert report.invalid_texels == 3
    assert_close(height, np.zeros((5, 6)), atol=1e-7)  # every remaining slope is 0


@pytest.mark.stability
def test_undetermined_frequencies_get_height_zero_and_are_counted(backend):
    """Central differences have no response at (0, W/2), (H/2, 0) and (H/2, W/2): the Nyquist
    checkerboard has slope 0 everywhere, so its height cannot be recovered. It must come back as
    0 (not a division by zero), the three frequencies counted, the rest of the field exact."""
    rows, cols = np.mgrid[0:16, 0:20]
    checkerboard = 0.3 * (-1.0) ** (rows + cols)
    sine = 0.2 * np.sin(2 * np.pi * 3 * cols / 20) * np.cos(2 * np.pi * 2 * rows / 16)
    normals = height_to_normal(
        (checkerboard + sine).astype(np.float32), strength=2, filter="central", border="wrap", backend="numpy"
    )
    height, report = normal_to_height(
        normals, strength=2, filter="central", border="wrap", return_report=True, **backend.options
    )
    assert np.isfinite(height).all()
    assert report.undetermined_frequencies == 3
    assert_close(height, sine - sine.mean(), atol=1e-6)


def test_options_are_checked():
    flat = np.dstack([np.zeros((4, 4)), np.zeros((4, 4)), np.ones((4, 4))])
    with pytest.raises(UsageError):
        normal_to_height(flat, border="clamp")
    with pytest.raises(UsageError):
        normal_to_height(flat, filter="forward", border="reflect")
    with pytest.raises(UsageError):
        normal_to_height(flat, strength=0)
    with pytest.raises(UsageError):
        normal_to_height(flat, filter="gauss")
    with pytest.raises(InvalidDataError):
        normal_to_height(flat[..., :2])


# --- 16-bit storage of integrated heights ------------------------------------------------------


def test_quantized_heights_span_the_codes_and_dequantize_within_half_a_code(rng):
    from normaltools.integrate import QuantizedHeight, quantize_height

    height = rng.normal(size=(23, 31)).astype(np.float32)
    quantized = quantize_height(height)
    assert isinstance(quantized, QuantizedHeight) and quantized.codes.dtype == np.uint16
    low, high = float(height.min()), float(height.max())
    assert quantized.offset == low and quantized.scale == high - low
    assert quantized.codes.min() == 0 and quantized.codes.max() == 65535
    # truth: the code nearest (h − min)/(max − min)·65535, computed in float64
    exact = (height.astype(np.float64) - low) / (high - low) * 65535
    assert np.abs(quantized.codes - exact).max() <= 0.5 + 1e-3
    back = quantized.dequantized()
    assert back.dtype == np.float64
    assert np.abs(back - height).max() <= (high - low) / 65535 / 2 * (1 + 1e-3)
    described = quantized.attributes()["ImageDescription"]
    offset, scale = (float(word) for word in described.split("h = ")[1].replace("* code / 65535", "").split(" + "))
    assert (offset, scale) == (quantized.offset, quantized.scale)


def test_a_flat_height_quantizes_to_zero_and_bad_fields_are_refused():
    from normaltools.integrate import quantize_height

    flat = quantize_height(np.full((4, 5), 0.25, np.float32))
    assert (flat.codes == 0).all() and flat.scale == 0 and flat.offset == 0.25
    assert_equal(flat.dequantized(), np.full((4, 5), 0.25))
    for bad in (np.zeros((0, 3)), np.zeros(5), np.array([[0.0, np.nan]])):
        with pytest.raises(InvalidDataError):
            quantize_height(bad)


def test_normal2height_writes_the_library_quantization(tmp_path):
    from normaltools.cli.main import main
    from normaltools.fields import normals_from_image
    from normaltools.integrate import quantize_height
    from normaltools.io import read_image, write_image

    rows, cols = np.mgrid[0:24, 0:32]
    h = 0.1 * np.sin(2 * np.pi * cols / 32) * np.cos(2 * np.pi * rows / 24)
    source = write_image(tmp_path / "n.png", height_to_normal_map(h.astype(np.float32), bits=16, backend="numpy"))
    out = tmp_path / "h.png"
    assert main(["normal2height", str(source), str(out), "--bits", "16", "-q", "--backend", "numpy"]) == 0
    normals = normals_from_image(read_image(source), backend="numpy")
    expected = quantize_height(normal_to_height(normals, backend="numpy")).codes
    written = read_image(out)
    assert written.dtype == np.uint16
    assert_equal(written.reshape(expected.shape), expected)


def test_only_texels_within_a_thousandth_of_the_horizon_are_invalid(backend):
    """The documented threshold (IntegrationReport.invalid_texels): n.z ≤ 0.001·|n| has no slope.
    Texels at 89.97° (z = 0.0005·|n|) are counted; steep but valid ones at 87° and 84.3°
    (z = 0.05, 0.1 of |n|) are not, and are integrated."""
    n = np.tile(np.float32([0, 0, 1]), (16, 16, 1))
    for (row, col), z in {(2, 3): 0.0005, (5, 9): 0.0005, (8, 4): 0.05, (11, 12): 0.1, (13, 1): 0.1}.items():
        n[row, col] = (np.sqrt(1 - z * z), 0, z)
    _, report = normal_to_height(n, strength=4.0, return_report=True, **backend.options)
    assert report.invalid_texels == 2
