"""One height file → one normal map file, whole, by bands or by tiles (normaltools.height_files):
the maps against closed-form normals, the three modes byte for byte against each other and the
command line, and the policy that picks the mode."""

from __future__ import annotations

import numpy as np
import pytest
from comparison import assert_angles_below

from normaltools import height_files
from normaltools.errors import InvalidDataError, UsageError
from normaltools.height import HeightOptions
from normaltools.height_files import conversion_mode, convert_height_file
from normaltools.io import read_image, write_image

NUMPY = {"backend": "numpy"}
WIDTH, HEIGHT = 48, 40


def _sinusoid():
    """h = A sin(2πc/W) + B sin(2πr/H): periodic, so wrap borders see no edge."""
    rows, cols = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)
    return (0.3 * np.sin(2 * np.pi * cols / WIDTH) + 0.2 * np.sin(2 * np.pi * rows / HEIGHT)).astype(np.float32)


def _closed_form(strength):
    """The central difference of sin(ωx) is sin(ω)·cos(ωx): n = normalize(−s ∂h/∂col, s ∂h/∂row, 1)."""
    rows, cols = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)
    w, v = 2 * np.pi / WIDTH, 2 * np.pi / HEIGHT
    d_col = 0.3 * np.sin(w) * np.cos(w * cols)
    d_row = 0.2 * np.sin(v) * np.cos(v * rows)
    return np.stack([-strength * d_col, strength * d_row, np.ones(d_col.shape)], axis=-1)


def _decoded(path):
    codes = read_image(path).astype(np.float64)
    return codes[:, :, :3] / 65535 * 2 - 1


@pytest.fixture
def source(tmp_path):
    return write_image(tmp_path / "h.tif", _sinusoid())


@pytest.mark.parametrize("mode", list(height_files.CONVERSION_MODES))
def test_every_mode_writes_the_closed_form_map(tmp_path, source, mode):
    options = HeightOptions(strength=3.0, filter="central")
    target = tmp_path / f"{mode}.tif"
    result = convert_height_file(source, target, options=options, bits=16, mode=mode, **NUMPY)
    assert result == ((HEIGHT, WIDTH, 3), mode)
    written = read_image(target)
    assert written.dtype == np.uint16 and written.shape == (HEIGHT, WIDTH, 3)
    # 16-bit codes: each component within half a code, about 0.002° of the direction
    assert_angles_below(_decoded(target), _closed_form(3.0), 0.005)


@pytest.mark.parametrize("encoding,bits", [("rgb", 8), ("xy", 16), ("oct", "float")])
def test_the_modes_agree_byte_for_byte_with_each_other_and_the_command(tmp_path, source, encoding, bits):
    from normaltools.cli.main import main

    options = HeightOptions(strength=5.0, filter="sobel5", border="mirror", y="directx", invert_height=True)
    outputs = {}
    for mode in height_files.CONVERSION_MODES:
        outputs[mode] = tmp_path / f"{mode}.tif"
        convert_height_file(source, outputs[mode], options=options, encoding=encoding, bits=bits, mode=mode, **NUMPY)
    command = tmp_path / "command.tif"
    bits_option = {8: "8", 16: "16", "float": "float"}[bits]
    assert (
        main(
            [
                "height2normal",
                str(source),
                str(command),
                "-q",
                "--strength",
                "5",
                "--filter",
                "sobel5",
                "--border",
                "mirror",
                "--y",
                "directx",
                "--invert-height",
                "--encoding",
                encoding,
                "--bits",
                bits_option,
                "--backend",
                "numpy",
            ]
        )
        == 0
    )
    expected = read_image(command)
    assert expected.shape[2] == 3  # two-channel encodings get B = 0, as the command writes them
    for mode, path in outputs.items():
        np.testing.assert_array_equal(read_image(path), expected, err_msg=mode)


def test_conversion_mode_is_the_documented_policy(tmp_path, source, monkeypatch):
    zarr = tmp_path / "o.zarr"
    assert conversion_mode(source, tmp_path / "o.png") == "whole"
    assert conversion_mode(source, tmp_path / "o.png", stream=True) == "bands"
    assert conversion_mode(source, tmp_path / "o.png", stream=True, filter="spectral") == "whole"
    assert conversion_mode(source, zarr) == "tiles"
    assert conversion_mode(source, zarr, tiles=False) == "whole"
    assert conversion_mode(source, zarr, filter="spectral") == "whole"
    assert conversion_mode(source, tmp_path / "o.tif") == "whole"
    assert conversion_mode(source, tmp_path / "o.tif", distributed=True) == "tiles"
    assert conversion_mode(source, tmp_path / "o.dds", distributed=True, stream=True) == "bands"
    assert height_files.converts_by_tiles(tmp_path / "missing.png", zarr)  # reads no image
    assert not height_files.converts_by_tiles(tmp_path / "missing.png", tmp_path / "o.tif")
    # larger than STREAM_ABOVE_PIXELS: bands, unless a pixel limit says to refuse instead
    monkeypatch.setattr(height_files, "STREAM_ABOVE_PIXELS", WIDTH * HEIGHT - 1)
    assert conversion_mode(source, tmp_path / "o.png") == "bands"
    assert conversion_mode(source, tmp_path / "o.png", max_pixels=10**9) == "whole"
    with pytest.raises(UsageError, match="filter must be one of"):
        conversion_mode(source, tmp_path / "o.png", filter="sobel")


def test_options_are_checked_once_and_named(tmp_path, source):
    options = HeightOptions(strength=2, filter="scharr")
    assert options.strength == 2.0 and isinstance(options.strength, float)
    assert options.keywords() == {
        "strength": 2.0,
        "filter": "scharr",
        "border": "wrap",
        "y": "opengl",
        "channel": "luminance",
        "invert_height": False,
        "replace_nonfinite": None,
    }
    for bad, word in [
        ({"filter": "sobel"}, "filter"),
        ({"border": "tile"}, "border"),
        ({"y": "up"}, "y"),
        ({"channel": "z"}, "channel"),
        ({"strength": float("nan")}, "strength"),
        ({"filter": "spectral", "border": "clamp"}, "periodic"),
    ]:
        with pytest.raises(UsageError, match=word):
            HeightOptions(**bad)
    with pytest.raises(UsageError, match="HeightOptions"):
        convert_height_file(source, tmp_path / "o.png", options={"strength": 2})
    with pytest.raises(UsageError, match="texture writer"):
        convert_height_file(source, tmp_path / "o.dds")
    with pytest.raises(UsageError, match="mode must be one of"):
        convert_height_file(source, tmp_path / "o.png", mode="rows")


@pytest.mark.parametrize("mode", ["whole", "bands"])
def test_errors_name_the_source_and_replace_nonfinite_applies(tmp_path, mode):
    heights = _sinusoid()
    heights[3, 4] = np.nan
    source = write_image(tmp_path / "nan.tif", heights)
    with pytest.raises(InvalidDataError, match=r"^.*nan\.tif: .*NaN or infinite"):
        convert_height_file(source, tmp_path / "o.png", mode=mode, **NUMPY)
    assert not (tmp_path / "o.png").exists()
    options = HeightOptions(replace_nonfinite=0.0)
    assert convert_height_file(source, tmp_path / "o.png", options=options, mode=mode, **NUMPY).mode == mode
    assert read_image(tmp_path / "o.png").shape == (HEIGHT, WIDTH, 3)


def test_an_existing_target_is_kept_without_overwrite(tmp_path, source):
    target = write_image(tmp_path / "o.png", np.zeros((2, 2, 3), np.uint8))
    with pytest.raises(UsageError, match="exists"):
        convert_height_file(source, target, **NUMPY)
    assert read_image(target).shape == (2, 2, 3)
    convert_height_file(source, target, overwrite=True, **NUMPY)
    assert read_image(target).shape == (HEIGHT, WIDTH, 3)


SIGNED = {np.int8: 4, np.int16: 1000, np.int32: 2**26}  # a ramp's step per column, in codes


def _signed_ramp(dtype):
    """h = min + step·col (the type's minimum at column 0), the same in every row."""
    info = np.iinfo(dtype)
    ramp = info.min + SIGNED[dtype] * np.arange(WIDTH, dtype=np.int64)
    return np.tile(ramp, (HEIGHT, 1)).astype(dtype)


@pytest.mark.parametrize("dtype", list(SIGNED), ids=lambda dtype: np.dtype(dtype).name)
def test_signed_integer_files_read_from_their_minimum_to_their_maximum(tmp_path, dtype):
    """A signed-integer TIFF reads as its array converts (docs/conventions.md): the type's minimum
    at 0 and its maximum at 1, (x − min)/(max − min), by every reader (OpenImageIO alone gives
    x / max, in [−1, 1]), and every conversion mode then writes the closed-form map of the ramp:
    ∂h/∂col = step/(max − min), n = normalize(−s·step/(max − min), 0, 1)."""
    tifffile = pytest.importorskip("tifffile")
    pytest.importorskip("dask")
    from normaltools.io.bands import BandReader
    from normaltools.io.tiles import read_tiles

    info = np.iinfo(dtype)
    raw = _signed_ramp(dtype)
    path = tmp_path / "ramp.tif"
    tifffile.imwrite(path, raw, photometric="minisblack", metadata=None)
    expected = ((raw.astype(np.float64) - info.min) / (float(info.max) - info.min)).astype(np.float32)
    assert read_image(path).dtype == np.float32
    assert np.array_equal(read_image(path)[:, :, 0], expected)
    with BandReader(path) as reader:
        assert np.array_equal(reader.read_rows(0, HEIGHT)[:, :, 0], expected)
    assert np.array_equal(np.asarray(read_tiles(path, tile=16).array), expected)
    strength = 8.0
    slope = strength * SIGNED[dtype] / (float(info.max) - info.min)
    exact = np.broadcast_to(np.array([-slope, 0.0, 1.0]) / np.hypot(slope, 1.0), (HEIGHT, WIDTH - 4, 3))
    options = HeightOptions(strength=strength, filter="central", border="clamp")
    for mode in height_files.CONVERSION_MODES:
        target = tmp_path / f"{mode}.tif"
        convert_height_file(path, target, options=options, bits="float", mode=mode, **NUMPY)
        normals = read_image(target)[:, 2:-2, :3].astype(np.float64) * 2 - 1  # inside the clamped edges
        np.testing.assert_allclose(normals, exact, atol=2e-6, err_msg=mode)
    zarr = pytest.importorskip("zarr")
    store = zarr.create_array(store=str(tmp_path / "ramp.zarr"), shape=raw.shape, chunks=(16, 16), dtype=raw.dtype)
    store[...] = raw  # a zarr store keeps its integers; the conversion maps them by the same rule
    convert_height_file(tmp_path / "ramp.zarr", tmp_path / "zarr.tif", options=options, bits="float", **NUMPY)
    normals = read_image(tmp_path / "zarr.tif")[:, 2:-2, :3].astype(np.float64) * 2 - 1
    np.testing.assert_allclose(normals, exact, atol=2e-6, err_msg="zarr")
