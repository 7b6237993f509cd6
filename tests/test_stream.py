"""Streaming by bands of rows: bit-identical to the whole-image conversion, from every reader."""

from __future__ import annotations

import numpy as np
import pytest
from comparison import assert_equal

from normaltools import height_to_normal_map, read_image, write_image
from normaltools.errors import InvalidDataError, UsageError
from normaltools.io.bands import BandReader, read_geotiff_tags
from normaltools.stream import stream_height_to_normal_map

BORDERS = ["wrap", "clamp", "mirror", "reflect"]
SHAPE = (300, 517)  # rows, columns: odd, not a multiple of the band or of a tile


def _heights(rng, shape=SHAPE, dtype=np.uint16):
    """Smooth relief plus noise, so every filter sees real slopes."""
    rows, cols = shape
    r, c = np.mgrid[0:rows, 0:cols]
    smooth = 0.5 + 0.25 * np.sin(r / 17.0) * np.cos(c / 23.0)
    noisy = np.clip(smooth + 0.05 * rng.standard_normal(shape), 0, 1)
    if dtype == np.float32:
        return noisy.astype(np.float32)
    return np.round(noisy * np.iinfo(dtype).max).astype(dtype)


def _write_tiff(path, pixels, *, tiled):
    import OpenImageIO as oiio

    pixels = pixels[:, :, np.newaxis] if pixels.ndim == 2 else pixels
    spec = oiio.ImageSpec(
        pixels.shape[1],
        pixels.shape[0],
        pixels.shape[2],
        {"uint16": "uint16", "uint8": "uint8", "float32": "float"}[pixels.dtype.name],
    )
    if tiled:
        spec.tile_width, spec.tile_height = 64, 48
    else:
        spec.attribute("tiff:RowsPerStrip", 7)
    output = oiio.ImageOutput.create(str(path))
    assert output.open(str(path), spec) and output.write_image(pixels) and output.close()


@pytest.fixture(params=["png", "tiff-striped", "tiff-tiled"])
def height_file(request, tmp_path, rng):
    heights = _heights(rng)
    path = tmp_path / ("h.png" if request.param == "png" else "h.tif")
    if request.param == "png":
        write_image(path, heights)
    else:
        _write_tiff(path, heights, tiled=request.param == "tiff-tiled")
    return path, heights


@pytest.mark.parametrize("border", BORDERS)
@pytest.mark.parametrize("filter,bits", [("sobel3", 8), ("sobel5", 16), ("forward", 8)])
def test_bands_of_64_rows_are_bit_identical_to_one_pass(backend, tmp_path, height_file, filter, border, bits):
    path, heights = height_file
    assert_equal(read_image(path)[:, :, 0], heights)  # the file holds what was written
    expected = height_to_normal_map(heights, filter=filter, border=border, bits=bits, strength=6.0, **backend.options)
    out = tmp_path / "n.png"
    shape = stream_height_to_normal_map(
        path, out, band_rows=64, filter=filter, border=border, bits=bits, strength=6.0, **backend.options
    )
    assert shape == expected.shape
    assert_equal(read_image(out), expected)


@pytest.mark.parametrize("band_rows", [1, 2, 3, 5, 299, 300, 1000])
@pytest.mark.parametrize("border", BORDERS)
def test_any_band_height_is_bit_identical(queue, tmp_path, rng, border, band_rows):
    heights = _heights(rng, (23, 37))
    path = tmp_path / "h.png"
    write_image(path, heights)
    for filter in ("sobel5", "central"):
        expected = height_to_normal_map(heights, filter=filter, border=border, alpha=True, queue=queue)
        stream_height_to_normal_map(
            path, tmp_path / "n.png", band_rows=band_rows, filter=filter, border=border, alpha=True, queue=queue
        )
        assert_equal(read_image(tmp_path / "n.png"), expected)


@pytest.mark.parametrize("shape", [(1, 9), (2, 5), (3, 3), (5, 40)], ids=lambda s: f"{s[0]}x{s[1]}")
def test_images_smaller_than_the_halo_stream_too(queue, tmp_path, rng, shape):
    heights = _heights(rng, shape)
    path = tmp_path / "h.png"
    write_image(path, heights)
    for border in BORDERS:
        expected = height_to_normal_map(heights, filter="sobel5", border=border, queue=queue)
        stream_height_to_normal_map(path, tmp_path / "n.png", band_rows=1, filter="sobel5", border=border, queue=queue)
        assert_equal(read_image(tmp_path / "n.png"), expected)


def test_a_lossy_output_streams_and_is_checked_without_comparing_bytes(backend, tmp_path, rng):
    # JPEG changes the pixels by design: the read-back of the last row used to compare them byte
    # for byte and failed every streamed JPEG ("the last row read back differs").
    heights = _heights(rng, (61, 45), dtype=np.float32)
    path = tmp_path / "h.tif"
    _write_tiff(path, heights, tiled=False)
    expected = height_to_normal_map(heights, border="mirror", **backend.options)
    out = tmp_path / "n.jpg"
    stream_height_to_normal_map(path, out, band_rows=8, border="mirror", **backend.options)
    decoded = read_image(out).astype(np.int32)
    assert decoded.shape == expected.shape
    # JPEG's loss on random heights (chroma subsampled), far below the ≈ 60 of unrelated pixels
    assert np.abs(decoded - expected).mean() < 12


@pytest.mark.parametrize(
    "encoding,bits,extension",
    [("oct", 16, ".png"), ("rgb", "half", ".exr"), ("xy", 8, ".tif"), ("rgb", "float", ".tif")],
)
def test_other_encodings_and_formats_stream(backend, tmp_path, rng, encoding, bits, extension):
    heights = _heights(rng, (61, 45), dtype=np.float32)
    path = tmp_path / "h.tif"
    _write_tiff(path, heights, tiled=False)
    expected = height_to_normal_map(heights, encoding=encoding, bits=bits, border="mirror", **backend.options)
    out = tmp_path / f"n{extension}"
    stream_height_to_normal_map(
        path, out, band_rows=8, encoding=encoding, bits=bits, border="mirror", **backend.options
    )
    assert_equal(read_image(out), expected)


def test_colour_heights_use_the_chosen_channel(queue, tmp_path, rng):
    rgb = np.stack([_heights(rng, (40, 33), np.uint8) for _ in range(3)], axis=2)
    path = tmp_path / "h.png"
    write_image(path, rgb)
    for channel in ("luminance", "g", "max"):
        expected = height_to_normal_map(rgb, channel=channel, queue=queue)
        stream_height_to_normal_map(path, tmp_path / "n.png", band_rows=9, channel=channel, queue=queue)
        assert_equal(read_image(tmp_path / "n.png"), expected)


def test_spectral_is_refused(tmp_path, rng):
    path = tmp_path / "h.png"
    write_image(path, _heights(rng, (8, 8)))
    with pytest.raises(UsageError, match="spectral filter is global"):
        stream_height_to_normal_map(path, tmp_path / "n.png", filter="spectral")
    assert not (tmp_path / "n.png").exists()


def test_a_failure_mid_stream_leaves_no_output(queue, tmp_path, rng):
    heights = _heights(rng, (50, 20), np.float32)
    heights[40, 3] = np.nan  # met in the fourth band of 12 rows
    path = tmp_path / "h.tif"
    _write_tiff(path, heights, tiled=False)
    with pytest.raises(InvalidDataError, match="NaN or infinite"):
        stream_height_to_normal_map(path, tmp_path / "n.png", band_rows=12, queue=queue)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["h.tif"]  # no partial file, no temporary


def test_the_streaming_reader_is_not_bound_by_the_whole_image_limit(tmp_path, rng, monkeypatch):
    heights = _heights(rng, (64, 64))
    path = tmp_path / "h.png"
    write_image(path, heights)
    monkeypatch.setenv("NORMALTOOLS_MAX_PIXELS", "100")
    from normaltools.errors import ImageFileError

    with pytest.raises(ImageFileError, match="more than the 100"):
        read_image(path)
    stream_height_to_normal_map(path, tmp_path / "n.png", backend="numpy")
    assert_equal(read_image(tmp_path / "n.png", max_pixels=10**6), height_to_normal_map(heights, backend="numpy"))
    with pytest.raises(ImageFileError, match="more than the 1,000 pixels the streaming reader takes"):
        stream_height_to_normal_map(path, tmp_path / "m.png", max_pixels=1000)


GEO_TAGS = [
    (33550, "d", 3, (30.0, 30.0, 0.0)),
    (33922, "d", 6, (0.0, 0.0, 0.0, 440720.0, 3751320.0, 0.0)),
    (34735, "H", 16, (1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, 32611)),
    (42113, "s", 0, "-9999"),
]


def _geotiff(path, heights, *, tile=None):
    """A float32 GeoTIFF as GDAL writes them (tifffile: a writer independent of OpenImageIO)."""
    import tifffile

    tifffile.imwrite(
        path, heights, tile=tile, extratags=[(*tag, False) for tag in GEO_TAGS], photometric="minisblack", metadata=None
    )


@pytest.mark.parametrize("tile", [None, (32, 48)], ids=["striped", "tiled"])
def test_geotiff_nodata_is_a_nonfinite_height_and_the_georeferencing_stays(backend, tmp_path, rng, tile):
    import tifffile

    heights = _heights(rng, (70, 90), np.float32) * 500.0
    heights[10:13, 20:25] = -9999.0
    heights[69, 0] = -9999.0
    path = tmp_path / "dem.tif"
    _geotiff(path, heights, tile=tile)
    with BandReader(path) as reader:
        assert reader.nodata == -9999.0 and set(reader.geotiff) == {33550, 33922, 34735, 42113}
    with pytest.raises(InvalidDataError, match="NaN or infinite"):
        stream_height_to_normal_map(path, tmp_path / "n.tif", band_rows=16, strength=0.01, **backend.options)
    out = tmp_path / "n.tif"
    stream_height_to_normal_map(
        path, out, band_rows=16, strength=0.01, replace_nonfinite=0.0, bits=16, **backend.options
    )
    expected = height_to_normal_map(
        np.where(heights == -9999.0, 0.0, heights).astype(np.float32), strength=0.01, bits=16, **backend.options
    )
    assert_equal(read_image(out), expected)
    with tifffile.TiffFile(out) as written:
        tags = written.pages[0].tags
        for code, _, _, value in GEO_TAGS:
            kept = tags[code].value
            assert (kept == value) if isinstance(value, str) else tuple(kept) == value, code
    assert read_geotiff_tags(tmp_path / "n.tif")[33922][2] == GEO_TAGS[1][3]
    # a PNG cannot hold the tags: the pixels are the same, nothing else is promised
    stream_height_to_normal_map(
        path, tmp_path / "n.png", band_rows=16, strength=0.01, replace_nonfinite=0.0, bits=16, **backend.options
    )
    assert_equal(read_image(tmp_path / "n.png"), expected)


# --- the command line -----------------------------------------------------------------------


def test_stream_option_and_automatic_streaming_write_the_same_file(tmp_path, rng, monkeypatch, capsys):
    from normaltools import height_files, stream
    from normaltools.cli.main import main

    heights = _heights(rng, (70, 41))
    path = write_image(tmp_path / "h.png", heights)
    assert main(["height2normal", str(path), str(tmp_path / "whole.png"), "-q", "--encoding", "xy"]) == 0
    calls = []
    real = stream.stream_height_to_normal_map
    monkeypatch.setattr(stream, "stream_height_to_normal_map", lambda *a, **k: calls.append(a[0]) or real(*a, **k))
    assert main(["height2normal", str(path), str(tmp_path / "s.png"), "--stream", "-q", "--encoding", "xy"]) == 0
    assert_equal(read_image(tmp_path / "s.png"), read_image(tmp_path / "whole.png"))  # B = 0 as well
    monkeypatch.setattr(height_files, "STREAM_ABOVE_PIXELS", 70 * 41 - 1)  # automatic above the threshold
    assert main(["height2normal", str(path), str(tmp_path / "a.png"), "-q", "--encoding", "xy"]) == 0
    assert_equal(read_image(tmp_path / "a.png"), read_image(tmp_path / "whole.png"))
    assert calls == [path, path]
    # an explicit --max-pixels refuses instead of streaming
    assert main(["height2normal", str(path), str(tmp_path / "r.png"), "--max-pixels", "100"]) == 1
    assert "more than the 100" in capsys.readouterr().err and not (tmp_path / "r.png").exists()
    assert main(["height2normal", str(path), str(tmp_path / "x.png"), "--stream", "--filter", "spectral"]) == 2
    assert "cannot stream" in capsys.readouterr().err


def test_cli_streams_a_geotiff_and_keeps_its_georeferencing(tmp_path, rng, capsys):
    import tifffile

    from normaltools.cli.main import main

    heights = _heights(rng, (40, 50), np.float32) * 100.0
    heights[5, 5] = -9999.0
    path = tmp_path / "dem.tif"
    _geotiff(path, heights)
    assert main(["height2normal", str(path), str(tmp_path / "n.tif"), "-q"]) == 1
    assert "dem.tif" in capsys.readouterr().err
    assert (
        main(
            [
                "height2normal",
                str(path),
                str(tmp_path / "n.tif"),
                "-q",
                "--replace-nonfinite",
                "0",
                "--strength",
                "0.05",
            ]
        )
        == 0
    )
    with tifffile.TiffFile(tmp_path / "n.tif") as written:
        assert tuple(written.pages[0].tags[33922].value) == GEO_TAGS[1][3]
    assert_equal(
        read_image(tmp_path / "n.tif"),
        height_to_normal_map(np.where(heights == -9999.0, 0, heights).astype(np.float32), strength=0.05),
    )


def test_prefetching_keeps_order_raises_in_place_and_stops_with_the_consumer():
    import threading

    from normaltools.stream import _prefetched

    def items(fail_at=None):
        for i in range(6):
            if i == fail_at:
                raise ValueError(f"item {i}")
            yield i

    assert list(_prefetched(items())) == list(range(6))
    seen = []
    with pytest.raises(ValueError, match="item 3"):
        for item in _prefetched(items(fail_at=3)):
            seen.append(item)
    assert seen == [0, 1, 2]
    before = threading.active_count()
    consumer = _prefetched(iter(range(10**9)))
    assert next(consumer) == 0
    consumer.close()  # the writer failed: the reading thread ends too
    assert threading.active_count() == before
