"""Image I/O: round trips per format, linear data, atomic writes, refusals, broken files."""

from __future__ import annotations

import os
import struct

import numpy as np
import pytest
from comparison import assert_close, assert_equal

import normaltools.io.images as images
from normaltools.errors import ImageFileError, InvalidDataError, UsageError
from normaltools.io import read_image, write_image


def _pixels(rng, dtype, channels, shape=(13, 17)):
    if np.dtype(dtype).kind == "u":
        return rng.integers(0, np.iinfo(dtype).max + 1, size=shape + (channels,), dtype=dtype)
    return rng.random(shape + (channels,)).astype(dtype)


LOSSLESS = [
    ("png", "uint8", 1),
    ("png", "uint8", 3),
    ("png", "uint8", 4),
    ("png", "uint16", 1),
    ("png", "uint16", 3),
    ("tif", "uint8", 3),
    ("tif", "uint16", 1),
    ("tif", "float32", 1),
    ("tif", "float32", 4),
    ("exr", "float16", 3),
    ("exr", "float32", 1),
    ("exr", "float32", 4),
    ("tga", "uint8", 3),
    ("tga", "uint8", 4),
    ("pgm", "uint8", 1),
    ("ppm", "uint16", 3),
]


@pytest.mark.parametrize("extension,dtype,channels", LOSSLESS, ids=[f"{e}-{d}-{c}" for e, d, c in LOSSLESS])
def test_lossless_round_trip(tmp_path, rng, extension, dtype, channels):
    pixels = _pixels(rng, dtype, channels)
    path = write_image(tmp_path / f"image.{extension}", pixels)
    back = read_image(path)
    assert back.dtype == np.dtype(dtype)
    assert_equal(back, pixels)
    assert [p.name for p in tmp_path.iterdir()] == [f"image.{extension}"]  # no temporary left


def test_jpeg_and_hdr_read_back_close(tmp_path, rng):
    smooth = np.linspace(0, 255, 32 * 32 * 3).reshape(32, 32, 3).astype(np.uint8)
    jpeg = read_image(write_image(tmp_path / "a.jpg", smooth))
    assert jpeg.dtype == np.uint8 and jpeg.shape == (32, 32, 3)
    assert np.abs(jpeg.astype(int) - smooth).mean() < 3
    radiance = rng.random((8, 9, 3)).astype(np.float32) + 0.5
    hdr = read_image(write_image(tmp_path / "a.hdr", radiance))
    assert hdr.dtype == np.float32
    # RGBE: 8 mantissa bits under an exponent shared with the brightest channel (≤ 1.5)
    assert_close(hdr, radiance, atol=1.5 / 128)


def test_dds_is_read(tmp_path):
    """A hand-made uncompressed RGBA8 DDS (legacy header): OpenImageIO reads it."""
    width, height = 4, 2
    pixels = np.arange(width * height * 4, dtype=np.uint8).reshape(height, width, 4)
    header = struct.pack("<4s7I44x", b"DDS ", 124, 0x100F, height, width, width * 4, 0, 1)
    pixel_format = struct.pack("<2I4s5I", 32, 0x41, b"\0\0\0\0", 32, 0xFF, 0xFF00, 0xFF0000, 0xFF000000)
    caps = struct.pack("<5I", 0x1000, 0, 0, 0, 0)
    (tmp_path / "a.dds").write_bytes(header + pixel_format + caps + pixels.tobytes())
    back = read_image(tmp_path / "a.dds")
    assert back.dtype == np.uint8
    assert_equal(back, pixels)


def test_png_carries_no_colour_space_chunks(tmp_path, rng):
    data = tmp_path / "n.png"
    write_image(data, _pixels(rng, "uint8", 3))
    content = data.read_bytes()
    for chunk in (b"sRGB", b"gAMA", b"iCCP", b"cHRM"):
        assert chunk not in content


def test_values_are_not_colour_converted(tmp_path):
    ramp = np.arange(256, dtype=np.uint8).reshape(16, 16, 1)
    for extension in ("png", "tif", "tga"):
        assert_equal(read_image(write_image(tmp_path / f"r.{extension}", ramp)), ramp)


def test_two_dimensional_arrays_become_one_channel(tmp_path, rng):
    grey = _pixels(rng, "uint16", 1)[:, :, 0]
    back = read_image(write_image(tmp_path / "g.png", grey))
    assert back.shape == grey.shape + (1,)


@pytest.mark.parametrize(
    "name,dtype,message",
    [
        ("a.png", "float32", "cannot store float"),
        ("a.png", "float16", "cannot store half"),
        ("a.tif", "float16", "cannot store half"),  # OpenImageIO would widen it to float
        ("a.exr", "uint8", "cannot store 8-bit"),
        ("a.bmpx", "uint8", "cannot write .bmpx"),
        ("noextension", "uint8", "cannot write files without an extension"),
    ],
)
def test_format_refusals(tmp_path, name, dtype, message):
    with pytest.raises(UsageError, match=message):
        write_image(tmp_path / name, np.zeros((2, 2, 3), dtype))
    assert list(tmp_path.iterdir()) == []


def test_refuses_to_overwrite_an_input(tmp_path, rng):
    path = write_image(tmp_path / "in.png", _pixels(rng, "uint8", 3))
    before = path.read_bytes()
    with pytest.raises(UsageError, match="overwrite the input"):
        write_image(tmp_path / "in.png", _pixels(rng, "uint8", 3), inputs=[path])
    with pytest.raises(UsageError, match="overwrite the input"):  # the same file by another name
        write_image(tmp_path / "." / "in.png", _pixels(rng, "uint8", 3), inputs=[str(path)])
    assert path.read_bytes() == before


def test_missing_folder_and_folder_in_the_way(tmp_path):
    with pytest.raises(ImageFileError, match="does not exist"):
        write_image(tmp_path / "missing" / "a.png", np.zeros((2, 2), np.uint8))
    (tmp_path / "a.png").mkdir()
    with pytest.raises(ImageFileError, match="is a folder"):
        write_image(tmp_path / "a.png", np.zeros((2, 2), np.uint8))


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, rng, monkeypatch):
    # A TIFF: OpenImageIO writes it (PNGs are the package's own writer, tests/test_png.py).
    target = write_image(tmp_path / "out.tif", _pixels(rng, "uint8", 3))
    before = target.read_bytes()
    real = images.oiio_module()

    class FailingOutput:
        def __init__(self, output):
            self._output = output

        def open(self, *args):
            return self._output.open(*args)

        def write_image(self, pixels):
            return False

        def geterror(self):
            return "disk full (simulated)"

        def close(self):
            return self._output.close()

    class FakeOIIO:
        def __getattr__(self, name):
            return getattr(real, name)

        class ImageOutput:
            @staticmethod
            def create(name):
                return FailingOutput(real.ImageOutput.create(name))

    monkeypatch.setattr(images, "oiio_module", lambda: FakeOIIO())
    with pytest.raises(ImageFileError, match="disk full"):
        write_image(target, _pixels(rng, "uint8", 3))
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.tif"]


def test_operating_system_errors_are_reported_as_file_errors(tmp_path, rng, monkeypatch):
    with pytest.raises(ImageFileError, match="cannot write"):
        write_image("/proc/normaltools-test.png", _pixels(rng, "uint8", 3))
    target = write_image(tmp_path / "kept.png", _pixels(rng, "uint8", 3))
    before = target.read_bytes()

    def no_space(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(images.os, "replace", no_space)
    with pytest.raises(ImageFileError, match="No space left on device"):
        write_image(target, _pixels(rng, "uint8", 3))
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept.png"]


def test_nothing_to_write(tmp_path):
    with pytest.raises(InvalidDataError, match="nothing to write"):
        write_image(tmp_path / "a.png", np.zeros((0, 4, 3), np.uint8))


def test_broken_inputs(tmp_path, rng):
    with pytest.raises(ImageFileError, match="file not found"):
        read_image(tmp_path / "missing.png")
    with pytest.raises(ImageFileError, match="is a folder"):
        read_image(tmp_path)
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(ImageFileError, match="not a readable image"):
        read_image(tmp_path / "empty.png")
    (tmp_path / "text.png").write_text("this is not an image\n")
    with pytest.raises(ImageFileError, match="not a readable image"):
        read_image(tmp_path / "text.png")
    good = write_image(tmp_path / "good.png", _pixels(rng, "uint16", 3, shape=(64, 64))).read_bytes()
    for fraction in (0.9, 0.5, 0.1):
        cut = tmp_path / f"cut{fraction}.png"
        cut.write_bytes(good[: int(len(good) * fraction)])
        with pytest.raises(ImageFileError):
            read_image(cut)
    exr = write_image(tmp_path / "good.exr", _pixels(rng, "float32", 3, shape=(64, 64))).read_bytes()
    (tmp_path / "cut.exr").write_bytes(exr[: len(exr) // 2])
    with pytest.raises(ImageFileError):
        read_image(tmp_path / "cut.exr")


def test_reading_leaves_the_file_untouched(tmp_path, rng):
    path = write_image(tmp_path / "a.tif", _pixels(rng, "float32", 1))
    stat = os.stat(path)
    content = path.read_bytes()
    read_image(path)
    assert path.read_bytes() == content and os.stat(path).st_mtime_ns == stat.st_mtime_ns


# --- arrays in any byte order, JPEG through OpenCV ---------------------------------------------------

BIG_ENDIAN = [
    ("png", ">u2", 3),
    ("png", ">u2", 1),
    ("tif", ">f4", 1),
    ("tif", ">u2", 4),
    ("exr", ">f2", 3),
    ("ppm", ">u2", 3),
]


@pytest.mark.parametrize("extension,dtype,channels", BIG_ENDIAN, ids=[f"{e}-{d}-{c}" for e, d, c in BIG_ENDIAN])
def test_big_endian_arrays_are_written_as_their_values(tmp_path, rng, extension, dtype, channels):
    """Once "buffer is wrong size": the writer converts to native order at its door."""
    values = _pixels(rng, np.dtype(dtype).newbyteorder("="), channels)
    back = read_image(write_image(tmp_path / f"image.{extension}", values.astype(dtype)))
    assert back.dtype == values.dtype
    assert_equal(back, values)


def test_jpeg_keeps_the_channel_order(tmp_path):
    """OpenCV encodes BGR: the writer hands it the channels reversed, so red stays red."""
    colour = np.array([200, 60, 10], np.uint8)
    pixels = np.broadcast_to(colour, (16, 24, 3)).copy()
    pixels[:, 12:] = colour[::-1]
    back = read_image(write_image(tmp_path / "c.jpg", pixels)).astype(int)
    assert back.shape == (16, 24, 3)
    assert np.abs(back[4:12, 2:8] - colour).max() <= 3
    assert np.abs(back[4:12, 16:22] - colour[::-1]).max() <= 3


def test_jpeg_takes_the_quality_and_drops_alpha(tmp_path, rng):
    pixels = rng.integers(0, 256, (64, 64, 4), dtype=np.uint8)
    low = write_image(tmp_path / "low.jpg", pixels, attributes={"CompressionQuality": 20})
    high = write_image(tmp_path / "high.jpg", pixels)
    assert low.stat().st_size < high.stat().st_size
    assert read_image(high).shape == (64, 64, 3)
    with pytest.raises(UsageError, match="CompressionQuality"):
        write_image(tmp_path / "x.jpg", pixels, attributes={"jpeg:subsampling": "4:4:4"})
    with pytest.raises(UsageError, match="1 or 3 channels"):
        write_image(tmp_path / "x.jpg", pixels[:, :, :2])
