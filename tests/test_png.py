"""The package's PNG writer: the filter kernel against its NumPy reference, bit for bit; files
decoded by independent decoders (OpenImageIO, OpenCV, Pillow, and the reference's unfilter after
the standard library's zlib); the file's structure (chunk CRCs, Adler-32, no colour chunks);
whole-image and streamed writes; the choice between this writer and OpenImageIO's."""

from __future__ import annotations

import struct
import threading
import zlib

import numpy as np
import pytest
from comparison import assert_equal

from normaltools.errors import ImageFileError, InvalidDataError, UsageError
from normaltools.io import png
from normaltools.io.bands import write_bands
from normaltools.io.images import read_image, write_image
from normaltools.reference import png as reference

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)

CHANNELS = [1, 2, 3, 4]
DTYPES = [np.uint8, np.uint16]


def _structured(kind, shape, dtype, rng):
    """Inputs where the predictor's branches and ties matter, plus random samples."""
    height, width, channels = shape
    top = np.iinfo(dtype).max
    rows, cols = np.mgrid[0:height, 0:width]
    if kind == "random":
        return rng.integers(0, top + 1, shape, dtype=dtype)
    if kind == "flat":
        return np.full(shape, top // 3, dtype)
    if kind == "ramp":  # wraps around: the filtered differences cross 0 and 255
        values = (rows * 37 + cols * 11)[:, :, None] + np.arange(channels) * 5
        return (values % (top + 1)).astype(dtype)
    if kind == "extremes":  # 0 and the maximum in a checkerboard: |a + b − 2c| at its largest
        values = ((rows + cols) % 2)[:, :, None] * top + np.zeros(channels, int)
        return values.astype(dtype)
    raise ValueError(kind)


def _file_order(pixels):
    """Scanlines as a PNG stores them: 16-bit samples big-endian, rows of bytes."""
    big = pixels.dtype.newbyteorder(">")
    return np.ascontiguousarray(pixels, dtype=big).view(np.uint8).reshape(len(pixels), -1)


FILTER_CASES = [
    # (height, width, channels, dtype, kind)
    (1, 1, 1, np.uint8, "random"),
    (1, 1, 4, np.uint16, "random"),
    (2, 3, 3, np.uint8, "ramp"),
    (5, 6, 2, np.uint16, "random"),  # 24-byte rows: one vector, then a short one
    (7, 37, 3, np.uint8, "random"),  # 111-byte rows: vectors and a tail of 15
    (9, 64, 4, np.uint16, "extremes"),  # 512-byte rows: whole vectors only
    (33, 17, 1, np.uint8, "ramp"),
    (16, 21, 3, np.uint16, "ramp"),
    (11, 40, 2, np.uint8, "extremes"),
    (4, 5, 4, np.uint8, "flat"),
    (64, 48, 3, np.uint8, "random"),
]


@pytest.mark.parametrize(
    "height,width,channels,dtype,kind",
    FILTER_CASES,
    ids=[f"{h}x{w}x{c}-{np.dtype(d).name}-{k}" for h, w, c, d, k in FILTER_CASES],
)
@pytest.mark.parametrize("byte_order", ["native", "big"])
@pytest.mark.parametrize("with_previous", [False, True], ids=["first-band", "later-band"])
def test_kernel_filter_equals_reference(queue, rng, height, width, channels, dtype, kind, byte_order, with_previous):
    pixels = _structured(kind, (height + 1, width, channels), dtype, rng)
    if byte_order == "big":
        pixels = pixels.astype(pixels.dtype.newbyteorder(">"))
    previous, rows = (pixels[0], pixels[1:]) if with_previous else (None, pixels[1:])
    lines = png.paeth_filter(rows, previous=previous, queue=queue)
    bpp = channels * np.dtype(dtype).itemsize
    above = None if previous is None else _file_order(previous[None])[0]
    expected = reference.paeth_filter(_file_order(rows), bpp, above)
    assert lines.dtype == np.uint8
    assert_equal(lines, expected, what="filtered bytes")


def test_bands_of_the_kernel_join_into_the_whole_filter(queue, rng):
    """A band filtered with the previous band's last row gives the same lines as the whole."""
    pixels = rng.integers(0, 65536, (23, 19, 3), dtype=np.uint16)
    whole = png.paeth_filter(pixels, queue=queue)
    bands = [
        png.paeth_filter(pixels[a:b], previous=pixels[a - 1] if a else None, queue=queue)
        for a, b in ((0, 1), (1, 8), (8, 9), (9, 23))
    ]
    assert_equal(np.concatenate(bands), whole, what="filtered bytes")


def test_paeth_predictor_follows_the_specification():
    # The specification's definition: of a, b, c the closest to p = a + b − c, ties in that order.
    values = np.arange(0, 256, 15)
    a, b, c = (v.ravel() for v in np.meshgrid(values, values, values, indexing="ij"))
    expected = []
    for x, y, z in zip(a.tolist(), b.tolist(), c.tolist()):
        p = x + y - z
        distances = [abs(p - x), abs(p - y), abs(p - z)]
        expected.append((x, y, z)[distances.index(min(distances))])
    assert reference.paeth_predictor(a, b, c).tolist() == expected
    # By hand: c when p = c exactly, a on an a-b tie, b when p = b, a when p is below 0.
    assert reference.paeth_predictor([10, 20, 10, 100, 0], [20, 10, 10, 50, 0], [15, 15, 20, 100, 255]).tolist() == [
        15,
        15,
        10,
        50,
        0,
    ]


# --- files ---------------------------------------------------------------------------------------


def _chunks(data: bytes):
    """(type, data) of every chunk, each CRC checked with the standard library's zlib."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    found = []
    offset = 8
    while offset < len(data):
        (length,) = struct.unpack(">I", data[offset : offset + 4])
        kind = data[offset + 4 : offset + 8]
        body = data[offset + 8 : offset + 8 + length]
        (crc,) = struct.unpack(">I", data[offset + 8 + length : offset + 12 + length])
        assert len(body) == length, f"{kind} chunk cut short"
        assert crc == zlib.crc32(kind + body), f"bad CRC in a {kind} chunk"
        found.append((kind, body))
        offset += 12 + length
    assert offset == len(data)
    return found


def _reference_decode(data: bytes):
    """Pixels from the file by the reference: IHDR, zlib (which checks the Adler-32), unfilter."""
    chunks = _chunks(data)
    width, height, depth, colour, compression, filtering, interlace = struct.unpack(">IIBBBBB", chunks[0][1])
    channels = {0: 1, 4: 2, 2: 3, 6: 4}[colour]
    stream = zlib.decompress(b"".join(body for kind, body in chunks if kind == b"IDAT"))
    bpp = channels * depth // 8
    lines = np.frombuffer(stream, np.uint8).reshape(height, 1 + width * bpp)
    scanlines = reference.unfilter(lines, bpp)
    dtype = np.dtype(">u2") if depth == 16 else np.dtype(np.uint8)
    return scanlines.view(dtype).reshape(height, width, channels).astype(dtype.newbyteorder("=")), lines


def _opencv_decode(path, channels):
    import cv2

    decoded = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if decoded.ndim == 2:
        return decoded[:, :, None]
    if channels == 2:  # OpenCV reads grey + alpha as BGRA with the grey repeated
        assert (decoded[:, :, 0] == decoded[:, :, 1]).all() and (decoded[:, :, 1] == decoded[:, :, 2]).all()
        return decoded[:, :, [0, 3]]
    order = [2, 1, 0, 3][:channels]
    return decoded[:, :, order]


def _pillow_decode(path):
    """Pillow keeps the samples of 8-bit images and of 16-bit grey ones (others it narrows)."""
    from PIL import Image

    with Image.open(path) as image:
        decoded = np.asarray(image)
    return decoded if decoded.ndim == 3 else decoded[:, :, None]


def _write(path, pixels, bands, level=png.DEFAULT_LEVEL):
    """Write through ``PngWriter``, fed the bands ``bands`` (a list of row boundaries)."""
    height, width, channels = pixels.shape
    writer = png.PngWriter(width, height, channels, pixels.dtype, level=level)
    with open(path, "wb") as file:
        for begin, end in zip(bands[:-1], bands[1:]):
            for data in writer.write(pixels[begin:end]):
                file.write(data)
    assert writer.complete
    return path.read_bytes()


def _band_bounds(height, cut):
    if cut == "one band":
        return [0, height]
    if cut == "bands of 3 rows":
        return [*range(0, height, 3), height]
    if cut == "more bands than rows":  # empty bands between the rows
        return [0, 0, *sorted([*range(1, height + 1), *range(1, height + 1)])]
    raise ValueError(cut)


@pytest.fixture(params=["default", "a segment per line"])
def segmenting(request, monkeypatch):
    """The writer's own cuts: its defaults (one segment for these images), or a kernel launch
    and a deflate segment for every line (the most cuts, each primed with the bytes before)."""
    if request.param == "a segment per line":
        monkeypatch.setattr(png, "SEGMENT_BYTES", 1)
        monkeypatch.setattr(png, "FILTER_BYTES", 1)
    return request.param


@pytest.mark.parametrize("dtype", DTYPES, ids=["8-bit", "16-bit"])
@pytest.mark.parametrize("channels", CHANNELS)
@pytest.mark.parametrize("cut", ["one band", "bands of 3 rows", "more bands than rows"])
def test_files_decode_to_the_pixels(tmp_path, rng, segmenting, dtype, channels, cut):
    pixels = rng.integers(0, np.iinfo(dtype).max + 1, (13, 9, channels), dtype=dtype)
    pixels[4:8] = pixels[0]  # repeats, so that deflate finds matches across the cuts
    path = tmp_path / "p.png"
    data = _write(path, pixels, _band_bounds(len(pixels), cut))
    assert_equal(read_image(path), pixels, what="samples read by OpenImageIO")
    assert_equal(_opencv_decode(path, channels), pixels, what="samples read by OpenCV")
    if dtype == np.uint8 or channels == 1:
        assert_equal(_pillow_decode(path), pixels, what="samples read by Pillow")
    decoded, lines = _reference_decode(data)
    assert_equal(decoded, pixels, what="samples unfiltered by the reference")
    assert (lines[:, 0] == reference.FILTER_PAETH).all()


@pytest.mark.parametrize("level", range(10))
def test_every_level_writes_the_pixels(tmp_path, rng, monkeypatch, level):
    monkeypatch.setattr(png, "SEGMENT_BYTES", 2000)  # several segments: the flushes at every level
    pixels = rng.integers(0, 40, (60, 50, 3), dtype=np.uint8)
    path = write_image(tmp_path / "l.png", pixels, attributes={"png:compressionLevel": level})
    data = path.read_bytes()
    assert_equal(read_image(path), pixels)
    decoded, _ = _reference_decode(data)
    assert_equal(decoded, pixels)
    stream = b"".join(body for kind, body in _chunks(data) if kind == b"IDAT")
    assert (stream[0] * 256 + stream[1]) % 31 == 0 and stream[0] == 0x78
    assert stream[1] >> 6 == (0 if level < 2 else 1 if level < 6 else 2 if level == 6 else 3)  # FLEVEL
    if level == 0:  # stored: every filtered byte is in the file
        assert len(data) > pixels.size + len(pixels)


def test_the_file_holds_only_ihdr_idat_and_iend(tmp_path, rng, monkeypatch):
    monkeypatch.setattr(png, "SEGMENT_BYTES", 500)
    pixels = rng.integers(0, 65536, (40, 30, 4), dtype=np.uint16)
    data = write_image(tmp_path / "c.png", pixels).read_bytes()
    kinds = [kind for kind, _ in _chunks(data)]
    assert kinds[0] == b"IHDR" and kinds[-1] == b"IEND" and set(kinds[1:-1]) == {b"IDAT"} and len(kinds) > 4
    assert _chunks(data)[0][1] == struct.pack(">IIBBBBB", 30, 40, 16, 6, 0, 0, 0)
    assert _chunks(data)[-1][1] == b""
    stream = b"".join(body for kind, body in _chunks(data) if kind == b"IDAT")
    lines = zlib.decompress(stream)  # raises on a wrong Adler-32
    assert struct.unpack(">I", stream[-4:])[0] == zlib.adler32(lines)
    for chunk in (b"sRGB", b"gAMA", b"iCCP", b"cHRM"):
        assert chunk not in kinds


def test_adler32_combine_matches_one_pass(rng):
    data = rng.integers(0, 256, 200_000, dtype=np.uint8).tobytes()
    for cut in (0, 1, 5552, 65521, 65522, 131_042, 199_999, 200_000):
        first, second = data[:cut], data[cut:]
        combined = png.adler32_combine(zlib.adler32(first), zlib.adler32(second), len(second))
        assert combined == zlib.adler32(data), cut
    assert png.adler32_combine(zlib.adler32(b"\xff" * 70000), zlib.adler32(b"\xff" * 70000), 70000) == zlib.adler32(
        b"\xff" * 140000
    )


def test_streamed_png_equals_the_whole_image_png(tmp_path, rng, monkeypatch):
    monkeypatch.setattr(png, "SEGMENT_BYTES", 700)
    pixels = rng.integers(0, 65536, (50, 21, 3), dtype=np.uint16)
    whole = write_image(tmp_path / "w.png", pixels)
    write_bands(
        tmp_path / "s.png",
        (pixels[a : a + 7] for a in range(0, 50, 7)),
        width=21,
        height=50,
        channels=3,
        dtype=np.uint16,
    )
    assert_equal(read_image(tmp_path / "s.png"), read_image(whole))
    assert_equal(read_image(tmp_path / "s.png"), pixels)
    assert (
        _reference_decode((tmp_path / "s.png").read_bytes())[1].tobytes()
        == _reference_decode(whole.read_bytes())[1].tobytes()
    )  # the same filtered lines


def test_streamed_png_with_missing_rows_publishes_nothing(tmp_path, rng):
    pixels = rng.integers(0, 256, (10, 4, 3), dtype=np.uint8)
    with pytest.raises(ImageFileError, match="6 of 10 rows"):
        write_bands(tmp_path / "s.png", [pixels[:6]], width=4, height=10, channels=3, dtype=np.uint8)
    with pytest.raises(InvalidDataError, match="12 rows given for an image of 10"):
        write_bands(tmp_path / "s.png", [pixels, pixels[:2]], width=4, height=10, channels=3, dtype=np.uint8)
    assert list(tmp_path.iterdir()) == []


def test_big_endian_strided_and_read_only_pixels_are_written_as_their_values(tmp_path, rng):
    pixels = rng.integers(0, 65536, (12, 10, 3), dtype=np.uint16)
    assert_equal(read_image(write_image(tmp_path / "b.png", pixels.astype(">u2"))), pixels)
    assert_equal(read_image(write_image(tmp_path / "s.png", pixels[::2, ::3, ::-1])), pixels[::2, ::3, ::-1])
    read_only = np.frombuffer(pixels.tobytes(), np.uint16).reshape(pixels.shape)  # the kernel's buffer, in place
    assert_equal(read_image(write_image(tmp_path / "r.png", read_only)), pixels)


def test_numpy_backend_writes_the_same_file(tmp_path, rng):
    pixels = rng.integers(0, 256, (30, 20, 4), dtype=np.uint8)
    files = [b"".join(bytes(d) for d in png.png_chunks(pixels, backend=backend)) for backend in ("numpy", "opencl")]
    assert files[0] == files[1]


def test_writers_in_threads_share_the_pool(tmp_path, rng, monkeypatch):
    monkeypatch.setattr(png, "SEGMENT_BYTES", 300)
    images = [rng.integers(0, 256, (40, 33, 3), dtype=np.uint8) for _ in range(4)]
    errors = []

    def write(i):
        try:
            write_image(tmp_path / f"t{i}.png", images[i])
        except Exception as error:  # reported below
            errors.append(error)

    threads = [threading.Thread(target=write, args=(i,)) for i in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert not errors
    for i, pixels in enumerate(images):
        assert_equal(read_image(tmp_path / f"t{i}.png"), pixels)


def _write_in_child(path, pixels):
    with open(path, "wb") as file:
        for data in png.png_chunks(pixels, backend="numpy"):  # no OpenCL in a forked child
            file.write(data)


def test_a_forked_child_deflates_with_threads_of_its_own(tmp_path, rng, monkeypatch):
    import multiprocessing

    monkeypatch.setattr(png, "SEGMENT_BYTES", 300)
    pixels = rng.integers(0, 256, (30, 20, 3), dtype=np.uint8)
    b"".join(png.png_chunks(pixels, backend="numpy"))  # the parent's pool exists and has run
    child = multiprocessing.get_context("fork").Process(target=_write_in_child, args=(tmp_path / "f.png", pixels))
    child.start()
    child.join(30)
    if child.is_alive():
        child.kill()
        pytest.fail("the forked child hung on the parent's deflate threads")
    assert child.exitcode == 0
    assert_equal(read_image(tmp_path / "f.png"), pixels)


# --- which writer --------------------------------------------------------------------------------


def test_the_settings_this_writer_follows():
    assert png.own_png_level({}) == png.DEFAULT_LEVEL == 4
    assert png.own_png_level({"png:compressionLevel": 0, "png:filter": 128}) == 0
    assert png.own_png_level({"png:compressionLevel": np.int64(9)}) == 9
    assert png.own_png_level({"oiio:ColorSpace": "Raw", "png:compressionLevel": 2}) == 2
    assert png.own_png_level({"png:filter": 0}) is None  # OpenImageIO's adaptive filters
    assert png.own_png_level({"oiio:ColorSpace": "sRGB"}) is None
    assert png.own_png_level({"ImageDescription": "a map"}) is None
    for level in (-1, 10, 4.0, "4", True):
        with pytest.raises(UsageError, match="0 \\(stored\\) to 9"):
            png.own_png_level({"png:compressionLevel": level})


def test_attributes_only_openimageio_writes_go_to_openimageio(tmp_path, rng):
    pixels = rng.integers(0, 256, (8, 8, 3), dtype=np.uint8)
    tagged = write_image(tmp_path / "srgb.png", pixels, attributes={"oiio:ColorSpace": "sRGB"})
    kinds = [kind for kind, _ in _chunks(tagged.read_bytes())]
    assert b"sRGB" in kinds  # OpenImageIO tags it, as the renderer asks
    assert_equal(read_image(tagged), pixels)
    own = write_image(tmp_path / "own.png", pixels, attributes={"png:compressionLevel": 9})
    assert [kind for kind, _ in _chunks(own.read_bytes())] == [b"IHDR", b"IDAT", b"IEND"]


def test_bad_input_is_refused():
    with pytest.raises(InvalidDataError, match="1 to 4 channels"):
        png.PngWriter(4, 4, 5, np.uint8)
    with pytest.raises(InvalidDataError, match="8- or 16-bit"):
        png.PngWriter(4, 4, 3, np.float32)
    with pytest.raises(InvalidDataError, match="pixels a side"):
        png.PngWriter(0, 4, 3, np.uint8)
    writer = png.PngWriter(4, 4, 3, np.uint8)
    with pytest.raises(InvalidDataError, match="rows of this image"):
        list(writer.write(np.zeros((2, 5, 3), np.uint8)))
    with pytest.raises(UsageError, match="compression level"):
        png.PngWriter(4, 4, 3, np.uint8, level=11)


# --- sizes at the default level --------------------------------------------------------------------


def _maps():
    """Normal maps of three kinds: grain (noise), smooth relief, and the brick sample's."""
    from pathlib import Path

    import normaltools as nt

    rows, cols = np.mgrid[0:256, 0:256].astype(np.float32)
    smooth = 0.5 + 0.3 * np.sin(rows / 40.0) * np.cos(cols / 33.0)
    grainy = smooth + 0.02 * np.random.default_rng(3).standard_normal(smooth.shape).astype(np.float32)
    brick = read_image(Path(__file__).parents[1] / "samples" / "brick.png")
    return {
        "grainy": nt.height_to_normal_map(grainy),
        "smooth": nt.height_to_normal_map(smooth),
        "brick": nt.height_to_normal_map(brick),
    }


@pytest.mark.parametrize("name", ["grainy", "smooth", "brick"])
def test_default_files_are_no_larger_than_openimageios(tmp_path, name):
    pixels = _maps()[name]
    ours = write_image(tmp_path / "ours.png", pixels).stat().st_size
    # OpenImageIO's writer at the settings it had as the default (level 4, Paeth), forced by an
    # attribute only it follows.
    theirs = write_image(
        tmp_path / "oiio.png",
        pixels,
        attributes={"png:compressionLevel": 4, "png:filter": 128, "ImageDescription": "a normal map"},
    )
    assert_equal(read_image(theirs), read_image(tmp_path / "ours.png"))
    assert ours <= theirs.stat().st_size, (ours, theirs.stat().st_size)


def _de_bruijn_pairs():
    """A byte sequence of 65,537 in which every ordered pair (x, y) of bytes occurs once as
    neighbours: the de Bruijn sequence B(256, 2), closed by repeating its first byte."""
    sequence, a = [], [0, 0, 0]

    def extend(t, p):
        if t > 2:
            if 2 % p == 0:
                sequence.extend(a[1 : p + 1])
            return
        a[t] = a[t - p]
        extend(t + 1, p)
        for j in range(a[t - p] + 1, 256):
            a[t] = j
            extend(t + 1, t)

    extend(1, 1)
    return np.array(sequence + sequence[:1], np.uint8)


def _specified_predictor(a, b, c):
    p = a + b - c
    pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - c)
    return np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))


def test_the_predictor_on_every_triple_is_the_specifications(queue):
    """Every (left a, above b, above-left c) of bytes, 2²⁴ of them, through the kernel's filter:
    odd rows are constant a under a row in which every pair (c, b) is adjacent, and the predictor
    is read back from the filtered byte, (raw − filtered) mod 256. It must be the specification's:
    of a, b, c the closest to a + b − c, ties to a, then b — as must the reference's predictor,
    on the same triples. (A tie broken the other way between a and b alone cannot show:
    |p − a| = |p − b| ≤ |p − c| holds only where a = b.)"""
    pairs = _de_bruijn_pairs()
    assert np.unique(pairs[:-1].astype(np.int64) * 256 + pairs[1:]).size == 65536
    a = np.arange(256, dtype=np.int16)[:, None]
    b, c = pairs[None, 1:].astype(np.int16), pairs[None, :-1].astype(np.int16)
    expected = _specified_predictor(a, b, c)
    assert_equal(
        reference.paeth_predictor(*np.broadcast_arrays(a, b, c)).astype(np.int16),
        expected,
        what="the reference's Paeth predictions",
    )
    rows = np.empty((512, pairs.size, 1), np.uint8)
    rows[0::2, :, 0] = pairs
    rows[1::2, :, 0] = np.arange(256, dtype=np.uint8)[:, None]
    lines = png.paeth_filter(rows, queue=queue)
    predictor = (rows[1::2, 1:, 0].astype(np.int16) - lines[1::2, 2:]) % 256
    assert_equal(predictor, expected, what="the kernel's Paeth predictions")


def test_animated_png_chunks_follow_the_apng_specification_and_decode_to_the_frames():
    """The APNG (``preview --apng``) read chunk by chunk as the APNG specification lays it out,
    without Pillow (which wrote it): the sRGB chunk every rendered picture carries (rendering
    intent 0, docs/render.md), acTL (frames, plays), then per frame an fcTL (sequence number,
    the whole canvas at (0, 0), delay duration/1000 s, dispose NONE = 0, blend SOURCE = 0: a frame
    replaces the canvas) and its data (IDAT for the first frame, which is part of the animation;
    fdAT with the next sequence number after), sequence numbers 0, 1, 2, … without a gap; each
    frame's zlib stream unfiltered by the reference decodes to that frame."""
    from normaltools.io.apng import encode_apng

    rng = np.random.default_rng(4)
    frames = [rng.integers(0, 256, (6, 5, 3), dtype=np.uint8) for _ in range(3)]
    chunks = _chunks(encode_apng(frames, duration_ms=50, loop=2))
    kinds = [kind for kind, _ in chunks]
    assert kinds[0] == b"IHDR" and kinds[-1] == b"IEND"
    assert struct.unpack(">IIBBBBB", chunks[0][1]) == (5, 6, 8, 2, 0, 0, 0)
    assert (b"sRGB", b"\x00") in chunks and kinds.index(b"sRGB") < kinds.index(b"IDAT")
    assert (b"acTL", struct.pack(">II", 3, 2)) in chunks and kinds.index(b"acTL") < kinds.index(b"IDAT")
    sequence, decoded, data = 0, [], None
    for kind, body in chunks:
        if kind == b"fcTL":
            if data is not None:
                decoded.append(data)
            fields = struct.unpack(">IIIIIHHBB", body)
            assert fields[:5] == (sequence, 5, 6, 0, 0) and fields[5] * 1000 == 50 * fields[6]
            assert fields[7:] == (0, 0), "dispose_op NONE and blend_op SOURCE"
            sequence, data = sequence + 1, b""
        elif kind == b"IDAT":
            assert sequence == 1, "the default image is the first frame (its fcTL comes before IDAT)"
            data += body
        elif kind == b"fdAT":
            assert struct.unpack(">I", body[:4])[0] == sequence
            sequence, data = sequence + 1, data + body[4:]
    decoded.append(data)
    assert len(decoded) == 3
    for frame, stream in zip(frames, decoded):
        lines = np.frombuffer(zlib.decompress(stream), np.uint8).reshape(6, 1 + 5 * 3)
        assert np.array_equal(reference.unfilter(lines, 3).reshape(6, 5, 3), frame)
