"""Height → normal: kernel against reference, and both against closed-form math."""

from __future__ import annotations

import logging
import math
import warnings

import numpy as np
import pytest
from comparison import assert_angles_below, assert_close, assert_equal

import normaltools.height as height_module
from normaltools import decode_normals, encode_normals, height_to_normal, height_to_normal_map
from normaltools.errors import InvalidDataError, UsageError
from normaltools.height_filters import HEIGHT_FILTERS, LOCAL_FILTERS
from normaltools.vectors import angle_degrees

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)

FILTERS = list(LOCAL_FILTERS)  # every filter the kernel runs (the table's rows but spectral)
BORDERS = ["wrap", "clamp", "mirror", "reflect"]
SHAPES = [(1, 1), (1, 9), (7, 1), (2, 2), (3, 5), (37, 53), (16, 48), (33, 17)]


def _shape_id(shape):
    return f"{shape[0]}x{shape[1]}"


# --- kernel against reference ---------------------------------------------------------------


@pytest.mark.parametrize("shape", SHAPES, ids=_shape_id)
@pytest.mark.parametrize("border", BORDERS)
@pytest.mark.parametrize("filter", FILTERS)
def test_kernel_matches_reference_float(queue, rng, filter, border, shape):
    heights = rng.random(shape, dtype=np.float32)
    for y in ("opengl", "directx"):
        options = dict(filter=filter, border=border, y=y, strength=5.0)
        kernel = height_to_normal(heights, queue=queue, **options)
        reference = height_to_normal(heights, backend="numpy", **options)
        assert kernel.dtype == np.float32 and kernel.shape == shape + (3,)
        # the issue asks for 0.01°; float32 against float64 measures ≈ 1e-5°
        assert_angles_below(kernel, reference, 1e-3)


@pytest.mark.parametrize("shape", [(1, 1), (2, 2), (5, 3), (37, 53), (20, 33)], ids=_shape_id)
@pytest.mark.parametrize("border", BORDERS)
@pytest.mark.parametrize("filter", FILTERS)
def test_kernel_matches_reference_unorm(queue, rng, filter, border, shape):
    heights = rng.integers(0, 256, size=shape, dtype=np.uint8)
    for bits, alpha, y in ((8, False, "opengl"), (8, True, "directx"), (16, False, "directx"), (16, True, "opengl")):
        options = dict(filter=filter, border=border, bits=bits, alpha=alpha, y=y, strength=40.0)
        kernel = height_to_normal_map(heights, queue=queue, **options)
        reference = height_to_normal_map(heights, backend="numpy", **options)
        assert kernel.dtype == reference.dtype == (np.uint8 if bits == 8 else np.uint16)
        assert kernel.shape == shape + (4 if alpha else 3,)
        assert_close(kernel, reference, atol=1, what="codes (1 LSB allowed)")


@pytest.mark.parametrize("dtype", ["uint8", "uint16", "float32", "float64", "int16", "float16"])
def test_every_input_dtype_maps_to_unit_range(backend, rng, dtype):
    info = np.iinfo(dtype) if np.dtype(dtype).kind in "ui" else None
    if info is not None:
        raw = rng.integers(info.min, int(info.max) + 1, size=(19, 23)).astype(dtype)
        unit = (raw.astype(np.float64) - info.min) / (float(info.max) - info.min)
    else:
        raw = rng.random((19, 23)).astype(dtype)
        unit = raw.astype(np.float64)
    expected = height_to_normal(unit, backend="numpy", strength=30.0)
    for kwargs in (backend.options, dict(backend="numpy")):
        normals = height_to_normal(raw, strength=30.0, **kwargs)
        assert normals.dtype == np.float32
        assert_angles_below(normals, expected, 0.01)


@pytest.mark.parametrize("border", BORDERS)
@pytest.mark.parametrize("filter", ["sobel3", "sobel5", "forward"])
def test_bands_give_the_same_result_as_one_pass(queue, rng, monkeypatch, filter, border):
    heights = rng.random((45, 29), dtype=np.float32)
    whole = height_to_normal_map(heights, queue=queue, filter=filter, border=border, alpha=True)
    normals = height_to_normal(heights, queue=queue, filter=filter, border=border)
    bytes_per_row = 29 * (4 + 4)
    monkeypatch.setattr(height_module, "MAX_BAND_BYTES", 4 * bytes_per_row)  # bands of 4 rows
    assert_equal(height_to_normal_map(heights, queue=queue, filter=filter, border=border, alpha=True), whole)
    assert_equal(height_to_normal(heights, queue=queue, filter=filter, border=border), normals)
    monkeypatch.setattr(height_module, "MAX_BAND_BYTES", 1)  # one row per band
    assert_equal(height_to_normal_map(heights, queue=queue, filter=filter, border=border, alpha=True), whole)


@pytest.mark.parametrize("shape", [(1, 1), (3, 5), (37, 53), (64, 80)], ids=_shape_id)
@pytest.mark.parametrize("bits,alpha", [(8, False), (8, True), (16, False), (16, True)])
def test_fused_quantization_is_exactly_the_codec(queue, rng, bits, alpha, shape):
    """The fused kernel's codes are the reference codec's rounding of the kernel's own float
    normals, bit for bit: a wrong scale or rounding rule in the fused path cannot hide in 1 LSB."""
    from normaltools.reference import codec as reference_codec

    heights = rng.random(shape, dtype=np.float32)
    for filter in FILTERS:
        fused = height_to_normal_map(heights, bits=bits, alpha=alpha, filter=filter, queue=queue, strength=12.0)
        normals = height_to_normal(heights, filter=filter, queue=queue, strength=12.0)
        expected = reference_codec.encode_normals(normals, encoding="rgb", bits=bits)
        assert_equal(fused[..., :3], expected, what=f"{filter} codes")
        if alpha:
            assert (fused[..., 3] == np.iinfo(fused.dtype).max).all()


@pytest.mark.parametrize("encoding,bits", [("rgb", 8), ("rgb", 16), ("rgb", "half"), ("xy", 8), ("oct", 16)])
def test_normal_map_is_the_encoded_normals(queue, rng, encoding, bits):
    heights = rng.random((21, 34), dtype=np.float32)
    fused = height_to_normal_map(heights, encoding=encoding, bits=bits, queue=queue)
    composed = encode_normals(height_to_normal(heights, queue=queue), encoding=encoding, bits=bits, queue=queue)
    assert fused.dtype == composed.dtype
    assert_close(fused, composed, atol=1 if fused.dtype.kind == "u" else 1e-3)


# --- closed-form truths (both backends) -------------------------------------------------------


@pytest.fixture
def run(backend):
    """height_to_normal on the backend under test (conftest.py's ``backend``)."""
    return lambda h, **kw: height_to_normal(h, **backend.options, **kw)


@pytest.mark.parametrize("filter,border", [(f, b) for f in FILTERS for b in BORDERS] + [("spectral", "wrap")])
def test_flat_field_gives_the_flat_normal(backend, filter, border):
    flat = np.full((9, 14), 0.37, dtype=np.float32)
    normals = height_to_normal(flat, filter=filter, border=border, **backend.options, strength=100.0)
    assert normals.dtype == np.float32
    up = np.broadcast_to(np.float32([0, 0, 1]), (9, 14, 3)).copy()
    if filter == "spectral":  # exact in arithmetic; the FFT's round-off is ~1e-15
        assert_close(normals, up, atol=1e-12)
    else:  # differences of equal heights are exactly zero
        assert_equal(normals, up)
    encoded = height_to_normal_map(flat, filter=filter, border=border, **backend.options)
    assert_equal(encoded, np.broadcast_to(np.uint8([128, 128, 255]), (9, 14, 3)).copy())


@pytest.mark.parametrize("filter", FILTERS)
@pytest.mark.parametrize("strength", [0.5, 3.0, -2.0])
def test_ramp_slope_is_exactly_the_strength(run, filter, strength):
    """h = column/W·… : ∂h/∂col = a exactly, so n = normalize(−s·a, 0, 1) away from the border."""
    a = 0.01
    rows, cols = np.mgrid[0:12, 0:40].astype(np.float64)
    for heights, expected_xy in ((a * cols, (-strength * a, 0.0)), (a * rows, (0.0, strength * a))):
        normals = run(heights, filter=filter, border="clamp", strength=strength)
        assert normals.dtype == np.float32
        expected = np.array([expected_xy[0], expected_xy[1], 1.0])
        expected /= np.linalg.norm(expected)
        interior = normals[3:-3, 3:-3]
        assert_close(interior, np.broadcast_to(expected, interior.shape), atol=2e-7)


def _sinusoid(shape, periods, amplitude=0.2):
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float64)
    w_col = 2 * np.pi / periods[1]
    w_row = 2 * np.pi / periods[0]
    return amplitude, w_col, w_row, rows, cols


def _filter_response(filter, w):
    """(derivative gain of sin(w·x)'s cosine term, smoothing gain of a cosine/sine across)."""
    derivative = {
        "central": np.sin(w),
        "sobel3": np.sin(w),
        "scharr": np.sin(w),
        "prewitt": np.sin(w),
        "sobel5": (np.sin(2 * w) + 2 * np.sin(w)) / 4,
        "spectral": w,
    }[filter]
    return derivative


def _smoothing(filter, w):
    return {
        "central": 1.0,
        "spectral": 1.0,
        "sobel3": (1 + np.cos(w)) / 2,
        "scharr": (10 + 6 * np.cos(w)) / 16,
        "prewitt": (1 + 2 * np.cos(w)) / 3,
        "sobel5": (6 + 8 * np.cos(w) + 2 * np.cos(2 * w)) / 16,
    }[filter]


# every filter of the table but forward (shifted half a texel: its own test below); a new row fails
# here until its closed form joins _filter_response and _smoothing
@pytest.mark.parametrize("filter", [name for name in HEIGHT_FILTERS if name != "forward"])
def test_sinusoid_response_matches_the_closed_form(run, filter):
    """h = A sin(ωc·c) sin(ωr·r): a filter with derivative taps d and smoothing taps s measures
    ∂h/∂col = A·D(ωc)·cos(ωc·c)·S(ωr)·sin(ωr·r) — sin ω for the central difference, times the
    cross-axis smoothing (1 + cos ω)/2 for Sobel, ω itself for the spectral derivative."""
    shape = (48, 60)
    amplitude, w_col, w_row, rows, cols = _sinusoid(shape, periods=(16, 12))
    heights = amplitude * np.sin(w_col * cols) * np.sin(w_row * rows)
    d_col = (
        amplitude
        * _filter_response(filter, w_col)
        * np.cos(w_col * cols)
        * _smoothing(filter, w_row)
        * np.sin(w_row * rows)
    )
    d_row = (
        amplitude
        * _filter_response(filter, w_row)
        * np.cos(w_row * rows)
        * _smoothing(filter, w_col)
        * np.sin(w_col * cols)
    )
    strength = 4.0
    expected = np.stack([-strength * d_col, strength * d_row, np.ones(shape)], axis=-1)
    normals = run(heights, filter=filter, border="wrap", strength=strength)
    assert normals.dtype == np.float32
    tolerance = 2e-5 if filter != "spectral" else 1e-5  # float32 output; the spectral one is exact
    assert_angles_below(normals, expected, tolerance)


def test_forward_difference_is_shifted_half_a_texel(run):
    """h[c+1] − h[c] of sin(ω·c) is 2·sin(ω/2)·cos(ω·(c + ½)): the derivative half a texel on."""
    shape = (40, 36)
    amplitude, w_col, w_row, rows, cols = _sinusoid(shape, periods=(10, 12))
    heights = amplitude * np.sin(w_col * cols) * np.sin(w_row * rows)
    d_col = amplitude * 2 * np.sin(w_col / 2) * np.cos(w_col * (cols + 0.5)) * np.sin(w_row * rows)
    d_row = amplitude * 2 * np.sin(w_row / 2) * np.cos(w_row * (rows + 0.5)) * np.sin(w_col * cols)
    expected = np.stack([-3.0 * d_col, 3.0 * d_row, np.ones(shape)], axis=-1)
    normals = run(heights, filter="forward", border="wrap", strength=3.0)
    assert normals.dtype == np.float32
    assert_angles_below(normals, expected, 2e-5)


def test_boolean_and_byte_swapped_heights(backend, rng):
    mask = rng.random((12, 15)) > 0.5
    as_float = height_to_normal(mask.astype(np.float32), **backend.options)  # True is height 1.0
    assert_equal(height_to_normal(mask, **backend.options), as_float)
    assert_equal(height_to_normal(np.repeat(mask[..., None], 3, axis=2), **backend.options, channel="r"), as_float)
    assert_equal(height_to_normal(mask, backend="numpy"), height_to_normal(mask.astype(np.float32), backend="numpy"))
    for dtype in (">u2", ">f4", ">f8", ">i2"):
        native = rng.integers(0, 1000, size=(9, 11)).astype(np.dtype(dtype).newbyteorder("="))
        for kwargs in (backend.options, dict(backend="numpy")):
            assert_equal(height_to_normal(native.astype(dtype), **kwargs), height_to_normal(native, **kwargs))
        assert_equal(
            height_to_normal_map(native.astype(dtype), **backend.options),
            height_to_normal_map(native, **backend.options),
        )


@pytest.mark.stability
def test_float64_beyond_float32_is_refused_with_its_reason():
    heights = np.zeros((4, 4))
    heights[1, 1] = 1e300
    with pytest.raises(InvalidDataError, match="1 of 16 heights are beyond float32"):
        height_to_normal(heights)


def test_spectral_is_exact_where_finite_differences_are_not(backend):
    shape = (32, 40)
    amplitude, w_col, w_row, rows, cols = _sinusoid(shape, periods=(8, 5))
    heights = amplitude * np.sin(w_col * cols) * np.sin(w_row * rows)
    exact = np.stack(
        [
            -2 * amplitude * w_col * np.cos(w_col * cols) * np.sin(w_row * rows),
            2 * amplitude * w_row * np.cos(w_row * rows) * np.sin(w_col * cols),
            np.ones(shape),
        ],
        axis=-1,
    )
    spectral = angle_degrees(height_to_normal(heights, filter="spectral", strength=2.0, **backend.options), exact)
    central = angle_degrees(height_to_normal(heights, filter="central", strength=2.0, **backend.options), exact)
    assert spectral.max() < 1e-4
    assert central.max() > 1.0  # sin(ω)/ω at 5 texels per period is 0.94: degrees off


@pytest.mark.parametrize("filter", FILTERS)
def test_sign_convention_on_a_bump(run, filter):
    """On a raised bump the left flank has n.x < 0 and the top flank n.y > 0 (OpenGL)."""
    rows, cols = np.mgrid[0:31, 0:31].astype(np.float64)
    bump = np.exp(-((rows - 15) ** 2 + (cols - 15) ** 2) / 30.0)
    gl = run(bump, filter=filter, border="clamp", strength=10.0)
    dx = run(bump, filter=filter, border="clamp", strength=10.0, y="directx")
    left, right, top, bottom = gl[15, 10], gl[15, 20], gl[10, 15], gl[20, 15]
    assert left[0] < 0 < right[0]
    assert top[1] > 0 > bottom[1]
    assert dx[10, 15, 1] < 0 < dx[20, 15, 1]
    assert_equal(dx[..., 0], gl[..., 0])
    assert_equal(dx[..., 1], -gl[..., 1])
    inverted = run(bump, filter=filter, border="clamp", strength=10.0, invert_height=True)
    assert inverted[15, 10, 0] > 0 and inverted[10, 15, 1] < 0


@pytest.mark.parametrize("filter", FILTERS + ["spectral"])
def test_wrap_is_seamless(run, rng, filter):
    """Wrapping makes the result shift-equivariant: rolling the input rolls the output, so the
    seam between the last and the first column (and row) is like any other pair."""
    heights = rng.random((24, 30))
    normals = run(heights, filter=filter, border="wrap", strength=3.0)
    rolled = run(np.roll(heights, (11, 13), axis=(0, 1)), filter=filter, border="wrap", strength=3.0)
    assert_close(np.roll(rolled, (-11, -13), axis=(0, 1)), normals, atol=1e-6)


def test_strength_zero_is_flat_and_signs_flip(run, rng):
    heights = rng.random((10, 12))
    flat = run(heights, strength=0.0)
    assert_equal(flat, np.broadcast_to(np.float32([0, 0, 1]), flat.shape).copy())
    up = run(heights, strength=2.0)
    down = run(heights, strength=-2.0)
    assert_close(down[..., :2], -up[..., :2], atol=1e-7)
    assert_close(run(heights, strength=2.0, invert_height=True), down, atol=1e-7)


def test_normals_are_unit_length(run, rng):
    normals = run(rng.random((40, 41)), strength=50.0, filter="sobel5")
    assert_close(np.linalg.norm(normals.astype(np.float64), axis=-1), np.ones((40, 41)), atol=3e-7)
    assert (normals[..., 2] > 0).all()


# --- channels --------------------------------------------------------------------------------


def test_channels_of_an_rgba_image(backend, rng):
    image = rng.integers(0, 256, size=(8, 9, 4), dtype=np.uint8)
    unit = image.astype(np.float64) / 255
    expected_heights = {
        "r": unit[..., 0],
        "g": unit[..., 1],
        "b": unit[..., 2],
        "a": unit[..., 3],
        "luminance": unit[..., :3] @ np.array([0.2126, 0.7152, 0.0722]),
        "average": unit[..., :3].mean(axis=2),
        "max": unit[..., :3].max(axis=2),
    }
    for channel, heights in expected_heights.items():
        normals = height_to_normal(image, channel=channel, **backend.options, strength=20.0)
        expected = height_to_normal(heights, backend="numpy", strength=20.0)
        assert normals.dtype == np.float32
        assert_angles_below(normals, expected, 0.01, what=f"normals from channel {channel}")


def test_grey_and_alpha_image(backend, rng):
    image = rng.integers(0, 65536, size=(6, 7, 2), dtype=np.uint16)
    grey = height_to_normal(image[..., 0], **backend.options)
    for channel in ("luminance", "r", "average"):
        assert_equal(height_to_normal(image, channel=channel, **backend.options), grey)
    assert_equal(
        height_to_normal(image, channel="a", **backend.options), height_to_normal(image[..., 1], **backend.options)
    )


@pytest.mark.parametrize("shape", [(5, 5), (5, 5, 1), (5, 5, 3)])
def test_absent_alpha_is_an_error(shape):
    with pytest.raises(InvalidDataError, match="no alpha"):
        height_to_normal(np.zeros(shape, np.uint8), channel="a")


@pytest.mark.stability
@pytest.mark.parametrize("filter", FILTERS + ["spectral"])
def test_one_texel_and_one_row_images(run, filter):
    """A 1×1 image has no slope: the flat normal, for every filter and border. A 1×N row (and an
    N×1 column) has no slope across it: n.y (n.x) is exactly 0 and the along-slope is the
    filter's own (a ramp's slope exactly, away from a clamped border)."""
    borders = ["wrap"] if filter == "spectral" else list(BORDERS)
    a, strength = 0.05, 3.0
    for border in borders:
        one = run(np.float32([[0.4]]), filter=filter, border=border, strength=strength)
        assert_equal(np.abs(one), np.float32([[[0, 0, 1]]]))
        for shape, axis in (((1, 23), 1), ((23, 1), 0)):
            ramp = (a * np.arange(23, dtype=np.float32)).reshape(shape)
            normals = run(ramp, filter=filter, border=border, strength=strength)
            assert normals.shape == shape + (3,) and np.isfinite(normals).all()
            assert_close(np.linalg.norm(normals, axis=-1), np.ones(shape), atol=1e-6)
            assert_equal(np.abs(normals[..., axis]), np.zeros(shape, np.float32))  # nothing across
            if border == "clamp":
                line = normals.reshape(23, 3)[3:-3]
                expected = np.array([-strength * a, 0.0, 1.0]) if axis == 1 else np.array([0.0, strength * a, 1.0])
                assert_close(line, np.broadcast_to(expected / np.linalg.norm(expected), line.shape), atol=2e-7)


@pytest.mark.stability
def test_spectral_derivative_of_non_periodic_input_rings_but_stays_finite(queue):
    """The spectral filter assumes a periodic field; on a ramp (whose periodic extension jumps)
    it returns finite unit normals that ring (Gibbs) — wrong slopes, by design documented — while a
    finite difference with a clamped border recovers the ramp exactly. Other borders are refused."""
    a = 0.01
    ramp = np.tile(a * np.arange(64, dtype=np.float32), (8, 1))
    spectral = height_to_normal(ramp, filter="spectral", strength=1.0, queue=queue)
    assert np.isfinite(spectral).all()
    assert_close(np.linalg.norm(spectral, axis=-1), np.ones(ramp.shape), atol=1e-6)
    slope = -spectral[..., 0] / spectral[..., 2]  # the measured ∂h/∂col
    assert np.abs(slope - a).max() > 0.5 * a  # ringing: far from the true slope somewhere
    sobel = height_to_normal(ramp, filter="sobel3", border="clamp", strength=1.0, queue=queue)
    assert_close(-sobel[:, 2:-2, 0] / sobel[:, 2:-2, 2], np.full((8, 60), a), atol=1e-7)
    with pytest.raises(UsageError, match="periodic"):
        height_to_normal(ramp, filter="spectral", border="clamp", queue=queue)


# --- bad input -------------------------------------------------------------------------------


@pytest.mark.stability
def test_non_finite_heights_are_counted(backend):
    heights = np.zeros((6, 6), np.float32)
    heights[1, 2] = np.nan
    heights[4, 4] = np.inf
    heights[0, 0] = -np.inf
    kwargs = backend.options
    with pytest.raises(InvalidDataError, match="3 of 36 heights are NaN or infinite"):
        height_to_normal(heights, **kwargs)
    replaced = height_to_normal(heights, replace_nonfinite=0.0, **kwargs)
    assert replaced.dtype == np.float32 and np.isfinite(replaced).all()
    assert_equal(replaced, height_to_normal(np.zeros((6, 6), np.float32), **kwargs))


@pytest.mark.parametrize(
    "kwargs,message",
    [
        (dict(strength=float("nan")), "strength must be finite"),
        (dict(strength=float("inf")), "strength must be finite"),
        (dict(strength="strong"), "strength must be a number"),
        (dict(filter="gauss"), "filter must be one of"),
        (dict(border="repeat"), "border must be one of"),
        (dict(y="up"), "y must be"),
        (dict(filter="spectral", border="clamp"), "periodic"),
        (dict(channel="red"), "channel must be one of"),
        (dict(backend="cuda"), "backend must be one of"),
        (dict(replace_nonfinite=float("nan")), None),
    ],
)
def test_bad_options_are_usage_errors(kwargs, message):
    heights = np.zeros((4, 4), np.float32)
    if message is None:  # a NaN replacement only matters when something needs replacing
        heights[0, 0] = np.nan
        message = "replace_nonfinite must be finite"
    with pytest.raises(UsageError, match=message):
        height_to_normal(heights, **kwargs)


@pytest.mark.stability
@pytest.mark.parametrize(
    "heights,message",
    [
        (np.zeros((0, 5), np.float32), "empty"),
        (np.zeros((5, 0), np.uint8), "empty"),
        (np.zeros((2, 3, 4, 5)), "shape"),
        (np.zeros(7), "shape"),
        (np.array([["a", "b"]]), "real numbers"),
    ],
)
def test_unusable_height_fields(heights, message):
    with pytest.raises(InvalidDataError, match=message):
        height_to_normal(heights)


@pytest.mark.stability
def test_slopes_beyond_float_range_are_refused_alike(backend):
    kwargs = backend.options
    columns = np.arange(8, dtype=np.float32)[np.newaxis, :].repeat(5, axis=0)
    huge_but_flat = np.full((5, 8), 3e37, np.float32)
    assert_equal(height_to_normal(huge_but_flat, **kwargs), np.broadcast_to(np.float32([0, 0, 1]), (5, 8, 3)).copy())
    height_to_normal(columns * 1e17, strength=1.0, border="clamp", **kwargs)  # slope 1e17: fine
    with pytest.raises(InvalidDataError, match="slopes exceed 1e\\+18"):
        height_to_normal(columns * 1e19, strength=1.0, border="clamp", **kwargs)
    with pytest.raises(InvalidDataError, match="slopes exceed"):
        height_to_normal(columns, strength=1e20, border="clamp", **kwargs)


def test_spectral_on_opencl_says_it_runs_in_numpy(queue, caplog):
    with caplog.at_level(logging.INFO, logger="normaltools"):
        height_to_normal(np.zeros((4, 4)), filter="spectral", queue=queue)
    assert "NumPy" in caplog.text


def test_decoding_a_baked_map_gives_back_the_normals(backend, rng):
    heights = rng.random((30, 31), dtype=np.float32)
    normals = height_to_normal(heights, **backend.options, strength=10.0)
    decoded = decode_normals(
        height_to_normal_map(heights, **backend.options, strength=10.0, bits=16), **backend.options
    )
    assert decoded.dtype == np.float32
    assert_angles_below(decoded, normals, 0.003)


# --- inputs where the two backends used to part ---------------------------------------------------


def _ramp_beyond_float32_sums():
    """Heights up to ±3.4e38 along the columns, 9.7e37 a texel: the float32 filter sum (4 × 1.94e38)
    overflows, the float64 reference does not; with strength 1e-30 the slope is only 9.7e7."""
    columns = (np.arange(8, dtype=np.float64) - 3.5) * 9.7e37
    return np.broadcast_to(columns.astype(np.float32), (5, 8)).copy()


@pytest.mark.stability
@pytest.mark.parametrize(
    "heights,strength,slope",
    [
        (np.zeros((6, 8), np.float32), 1e300, 0.0),  # OpenCL: float32(1e300) = inf, inf·0 = NaN
        (np.full((6, 8), 3e37, np.float32), 1e300, 0.0),
        (_ramp_beyond_float32_sums(), 1e-30, 9.7e7),  # OpenCL: the filter sum overflows
        (_ramp_beyond_float32_sums(), -1e-30, -9.7e7),
    ],
    ids=["flat-1e300", "flat-3e37-1e300", "ramp-3.4e38-1e-30", "ramp-inverted"],
)
def test_both_backends_accept_what_the_float64_reference_holds(backend, heights, strength, slope):
    """The backends must accept and refuse the same inputs: these have finite, small slopes in
    exact arithmetic, so both give the closed-form normal normalize(−slope, 0, 1) inside."""
    normals = height_to_normal(heights, strength=strength, border="clamp", **backend.options)
    assert normals.dtype == np.float32 and np.isfinite(normals).all()
    expected = np.array([-slope, 0.0, 1.0]) / math.hypot(slope, 1.0)
    assert_close(normals[:, 1:-1], np.broadcast_to(expected, normals[:, 1:-1].shape), atol=1e-7)
    fused = height_to_normal_map(heights, strength=strength, border="clamp", bits=16, alpha=True, **backend.options)
    assert_equal(fused[..., :3], encode_normals(normals, bits=16, backend="numpy"))
    assert (fused[..., 3] == 65535).all()


@pytest.mark.stability
def test_random_heights_of_plus_minus_float32_max_agree_between_backends(queue, rng):
    """The issue's field: ±3.4e38 at random, strength 1e-30 (slopes up to ≈ 3.4e8)."""
    heights = np.where(rng.random((9, 13)) < 0.5, np.float32(3.4e38), np.float32(-3.4e38))
    numpy_normals = height_to_normal(heights, strength=1e-30, backend="numpy")
    opencl_normals = height_to_normal(heights, strength=1e-30, queue=queue)
    assert np.isfinite(numpy_normals).all()
    assert_close(opencl_normals, numpy_normals, atol=1e-6)


@pytest.mark.stability
@pytest.mark.parametrize(
    "call,error,match",
    [
        (lambda: height_to_normal(np.zeros((4, 4, 0))), InvalidDataError, "1 to 4 channels"),
        (lambda: height_to_normal(np.zeros((4, 4, 5))), InvalidDataError, "1 to 4 channels"),
        (lambda: height_to_normal(np.zeros((4, 4)), filter=["sobel3"]), UsageError, "filter must be one of"),
        (lambda: height_to_normal(np.zeros((4, 4)), border=["wrap"]), UsageError, "border must be one of"),
        (lambda: height_to_normal(np.zeros((4, 4, 3)), channel=["r"]), UsageError, "channel must be one of"),
        (lambda: height_to_normal(np.zeros((4, 4)), y=["opengl"]), UsageError, "y must be"),
        (lambda: height_to_normal_map(np.zeros((4, 4)), encoding=["rgb"]), UsageError, "encoding must be one of"),
        (lambda: height_to_normal_map(np.zeros((4, 4)), bits=[8]), UsageError, "bits must be"),
        (lambda: encode_normals(np.float32([[0, 0, 1]]), encoding={"rgb"}), UsageError, "encoding must be one of"),
        (lambda: decode_normals(np.uint8([[0, 0, 1]]), encoding=["rgb"]), UsageError, "encoding must be one of"),
        (
            lambda: height_to_normal(np.full((4, 4), np.nan, np.float32), replace_nonfinite=1e39),
            UsageError,
            "beyond float32",
        ),
        (lambda: height_to_normal(np.zeros((4, 4)), replace_nonfinite=[0]), UsageError, "must be a number"),
    ],
    ids=[
        "0-channels",
        "5-channels",
        "filter-list",
        "border-list",
        "channel-list",
        "y-list",
        "encoding-list",
        "bits-list",
        "encode-set",
        "decode-list",
        "replace-1e39",
        "replace-list",
    ],
)
def test_bad_arguments_raise_the_package_errors(call, error, match):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning on the way (1e39 overflowed float32)
        with pytest.raises(error, match=match):
            call()


@pytest.mark.stability
@pytest.mark.parametrize("replace", [None, 0.0], ids=["plain", "replace-nonfinite"])
def test_finite_float64_beyond_float32_is_not_called_non_finite(replace):
    """1e300 is finite: "beyond float32", never "NaN or infinite", and never replaced."""
    heights = np.full((8, 8), 1e300)
    heights[0, 0] = np.nan
    with pytest.raises(InvalidDataError, match="63 of 64 heights are beyond float32"):
        height_to_normal(heights, replace_nonfinite=replace, backend="numpy")


# --- out=: the caller's array as the output ------------------------------------------------


@pytest.mark.parametrize(
    "options",
    [
        dict(),
        dict(alpha=True),
        dict(bits=16, border="mirror", filter="sobel5"),
        dict(encoding="oct", bits=16),
        dict(bits="float", filter="scharr"),
        dict(filter="spectral"),
        dict(encoding="xy", bits=8, border="reflect"),
    ],
    ids=lambda o: ",".join(f"{k}={v}" for k, v in o.items()) or "default",
)
def test_out_gives_the_same_bits_as_a_fresh_output(backend, rng, monkeypatch, options):
    heights = rng.random((37, 61), dtype=np.float32)
    flipped = heights[::-1].copy()
    expected = height_to_normal_map(heights, strength=12.0, **backend.options, **options)
    expected_flipped = height_to_normal_map(flipped, strength=12.0, **backend.options, **options)
    # OpenCL: the in-place path, then the copying path a GPU takes (device buffers, one transfer
    # each way) forced on this CPU device.
    for copying in (False, True) if backend.name == "opencl" else (False,):
        if copying:
            monkeypatch.setattr(height_module, "zero_copy_device", lambda queue: False)
        out = np.full_like(expected, 7)  # garbage that must all be overwritten
        result = height_to_normal_map(heights, strength=12.0, out=out, **backend.options, **options)
        assert result is out
        assert_equal(out, expected)
        again = height_to_normal_map(flipped, strength=12.0, out=out, **backend.options, **options)  # reused
        assert_equal(again, expected_flipped)


def test_copying_path_matches_the_reference(queue, rng, monkeypatch):
    """The GPU path (copies, not host pointers) computes what the in-place one does, bands too."""
    heights = rng.integers(0, 65536, size=(45, 29), dtype=np.uint16)
    in_place = height_to_normal_map(heights, queue=queue, border="wrap", filter="sobel5", bits=16)
    monkeypatch.setattr(height_module, "zero_copy_device", lambda queue: False)
    monkeypatch.setattr(height_module, "MAX_BAND_BYTES", 4 * 29 * (2 + 6))  # bands of 4 rows
    assert_equal(height_to_normal_map(heights, queue=queue, border="wrap", filter="sobel5", bits=16), in_place)


def test_zero_copy_is_decided_by_the_device_type(queue):
    import pyopencl as cl

    assert height_module.zero_copy_device(queue) == bool(queue.device.type & cl.device_type.CPU)


@pytest.mark.parametrize(
    "bad, message",
    [
        (lambda: np.empty((37, 61, 4), np.uint8), "shape"),  # alpha not asked for
        (lambda: np.empty((61, 37, 3), np.uint8), "shape"),  # transposed
        (lambda: np.empty((37, 61, 3), np.uint16), "dtype"),
        (lambda: np.empty((37, 61, 6), np.uint8)[:, :, ::2], "C-contiguous"),
        (lambda: np.empty((37, 122, 3), np.uint8)[:, ::2], "C-contiguous"),
        (lambda: np.empty((37, 61, 3), np.uint8).tolist(), "NumPy array"),
    ],
    ids=["channels", "transposed", "dtype", "strided-channels", "strided-columns", "list"],
)
def test_out_of_the_wrong_kind_is_refused(backend, rng, bad, message):
    heights = rng.random((37, 61), dtype=np.float32)
    with pytest.raises(UsageError, match=message):
        height_to_normal_map(heights, out=bad(), **backend.options)
    frozen = np.empty((37, 61, 3), np.uint8)
    frozen.flags.writeable = False
    with pytest.raises(UsageError, match="writeable"):
        height_to_normal_map(heights, out=frozen, **backend.options)


def test_float32_heights_are_not_copied(queue, rng, monkeypatch):
    """The zero-overhead path hands the caller's float32 array to the kernel as it is."""
    heights = rng.random((16, 48), dtype=np.float32)
    seen = []
    real = height_module._opencl_height_to_normal
    monkeypatch.setattr(
        height_module,
        "_opencl_height_to_normal",
        lambda queue, values, **kw: seen.append(values) or real(queue, values, **kw),
    )
    height_to_normal_map(heights, queue=queue)
    assert seen and np.shares_memory(seen[0], heights)


def test_fresh_outputs_are_page_aligned(queue, rng):
    encoded = height_to_normal_map(rng.random((37, 61), dtype=np.float32), queue=queue, alpha=True)
    assert encoded.ctypes.data % 4096 == 0 and encoded.flags.c_contiguous and encoded.flags.writeable
