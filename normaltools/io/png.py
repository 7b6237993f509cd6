"""PNG files written by the package: the Paeth filter on the OpenCL device, deflate on every core.

Why not OpenImageIO's writer (STYLE.md habit 15): libpng filters and deflates an image on one
core, and that serial encoder was most of a conversion's time (issue 13). The deflate itself is
still a library's: zlib-ng (PyPI ``zlib-ng``, the ``zlib`` API, which releases the GIL), with its
CRC-32 and Adler-32. What is written here is what no library here does: the filter as a kernel
(``kernels/png.cl``; NumPy reference ``normaltools.reference.png``), one zlib stream deflated in
parallel pieces, and PNG's framing around it (signature, IHDR, IDAT, IEND: a page).

The file: IHDR (8 or 16 bits; 1 to 4 channels as grey, grey + alpha, RGB, RGBA; no interlace),
IDAT chunks, IEND, and nothing else: no sRGB, gAMA, iCCP or cHRM chunk, since the pixels are
linear data (``normaltools.io.images``). Every row is Paeth filtered, as OpenImageIO's
``png:filter`` 128 did.

Parallel deflate: the filtered lines are cut into segments of about ``SEGMENT_BYTES``. Each
segment is raw-deflated on its own in a pool of threads (one per core), primed with the 32 KiB
of the stream before it as its dictionary, so that its matches reach back across the cut as one
deflate's would and the ratio stays that of one stream. Every segment but the image's last ends
with a sync flush (an empty stored block: byte aligned, not final), the last with the final
block, so their concatenation is one deflate stream; the zlib header goes before it and the
Adler-32 of all the filtered bytes (the segments' values, combined) after it. Each segment is
one IDAT chunk, its CRC computed in its thread.

``PngWriter`` takes the rows a band at a time and returns the file's bytes as they are ready:
the whole-image writer (``png_chunks``, through ``normaltools.io.images.stage_image``) and the
streaming band writer (``normaltools.io.bands.write_bands``) are this one writer.
"""

from __future__ import annotations

import collections
import contextlib
import os
import struct
import sys
import threading

import numpy as np

from .. import runtime
from ..errors import InvalidDataError, UsageError

#: PNG's signature, the first 8 bytes of every file.
SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: The zlib level when none is asked for: zlib-ng's level 4 writes files smaller than libpng's
#: level 4 did (grainy, smooth and brick normal maps: docs/scale.md, "PNG encoding").
DEFAULT_LEVEL = 4
#: Filtered bytes per deflate segment: enough that the per-segment costs (a deflate state, the
#: dictionary, a chunk header) vanish, small enough to keep every core busy to the end.
SEGMENT_BYTES = 1 << 20
#: Raw bytes filtered per kernel launch (bounds the filtered copy held at once).
FILTER_BYTES = 16 << 20
#: Deflate's window, and the dictionary each segment is primed with.
WINDOW_BYTES = 32768
#: OpenImageIO's ``png:filter`` value for "Paeth on every row", the one filter this writer uses.
PNG_FILTER_PAETH = 128

#: Colour type by channel count (PNG specification, table 11.1).
_COLOUR_TYPES = {1: 0, 2: 4, 3: 2, 4: 6}
_MAX_DIMENSION = 2**31 - 1
_ADLER_BASE = 65521
_VECTOR_BYTES = 16  # bytes per work item (kernels/png.cl's VECTOR_BYTES)


def own_png_level(settings) -> int | None:
    """The zlib level to write a PNG with, when this writer follows every one of ``settings``
    (OpenImageIO attribute names: ``png:compressionLevel``, ``png:filter`` = 128, the Paeth
    filter it always uses, ``oiio:ColorSpace`` = ``Raw``, what it always writes); None when one
    of them is something only OpenImageIO writes (metadata, an sRGB colour space, another
    filter), which then writes the file.

    Raises ``UsageError`` for a compression level outside 0-9.
    """
    settings = dict(settings or {})
    level = settings.pop("png:compressionLevel", DEFAULT_LEVEL)
    if (
        settings.pop("png:filter", PNG_FILTER_PAETH) != PNG_FILTER_PAETH
        or settings.pop("oiio:ColorSpace", "Raw") != "Raw"
        or settings
    ):
        return None
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or not 0 <= level <= 9:
        raise UsageError(f"png:compressionLevel is a zlib level from 0 (stored) to 9, not {level!r}")
    return int(level)


def paeth_filter(rows, *, previous=None, backend: str | None = None, queue=None) -> np.ndarray:
    """PNG's Paeth filter of every row: the lines a PNG deflates.

    Parameters
    ----------
    rows : (R, W, C) array_like
        uint8 or uint16 (either byte order), 1 to 4 channels.
    previous : (W, C) array_like, optional
        The row above the first (the last row of the band before); None on an image's first
        row.

    Returns
    -------
    lines : (R, 1 + W·C·itemsize) uint8
        Each row's filter-type byte (4) and its filtered bytes, 16-bit samples big-endian.

    Notes
    -----
    For each byte x with left a, above b and above-left c (0 outside the image), the predictor
    is whichever of a, b, c is closest to p = a + b − c (ties in that order); the line stores
    (x − predictor) mod 256 (``kernels/png.cl``).
    """
    rows = _checked_rows(rows)
    if previous is not None:
        previous = np.asarray(previous)
        if previous.shape != rows.shape[1:] or previous.dtype != rows.dtype:
            raise InvalidDataError(
                f"the previous row must be {rows.shape[1:]} {rows.dtype}, not {previous.shape} {previous.dtype}"
            )
    return _filter(backend, queue, rows, previous)


def _checked_rows(rows) -> np.ndarray:
    rows = np.asarray(rows)
    if rows.ndim != 3 or not 1 <= rows.shape[2] <= 4:
        raise InvalidDataError(f"PNG rows are (rows, width, 1-4 channels) arrays, not shape {rows.shape}")
    if rows.dtype.kind != "u" or rows.dtype.itemsize not in (1, 2):
        raise InvalidDataError(f"PNG stores 8- or 16-bit unsigned samples, not {rows.dtype}")
    return rows


def _filter(backend, queue, rows, previous):
    """Dispatch: ``rows`` (R, W, C) → (R, 1 + N) filtered lines, N the bytes of a row."""
    height, width, channels = rows.shape
    bpp = channels * rows.dtype.itemsize

    def numpy():
        from ..reference import png as reference

        big = rows.dtype.newbyteorder(">")
        scanlines = np.ascontiguousarray(rows, dtype=big).view(np.uint8).reshape(height, width * bpp)
        above = None if previous is None else np.ascontiguousarray(previous, dtype=big).view(np.uint8).reshape(-1)
        return reference.paeth_filter(scanlines, bpp, above)

    return runtime.dispatch(
        backend,
        queue,
        numpy=numpy,
        opencl=lambda queue: _opencl_filter(queue, np.ascontiguousarray(rows), previous, bpp) if rows.size else numpy(),
    )


def _little_endian(dtype) -> bool:
    order = dtype.byteorder
    return dtype.itemsize == 2 and (order == "<" or (order in "=|" and sys.byteorder == "little"))


def kernel_options(dtype, channels: int) -> tuple[str, ...]:
    """The build options of ``kernels/png.cl`` for samples of ``dtype`` (either byte order)."""
    dtype = np.dtype(dtype)
    defines: dict[str, int | None] = {"BPP": channels * dtype.itemsize}
    if _little_endian(dtype):
        defines["SWAP_SAMPLE_BYTES"] = None
    return runtime.build_options(defines)


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant this module can build: 8-bit and 16-bit samples of either byte
    order × 1 to 4 channels."""
    return [
        ("png", options)
        for options in dict.fromkeys(
            kernel_options(dtype, channels) for dtype in ("u1", "<u2", ">u2") for channels in _COLOUR_TYPES
        )
    ]


def _opencl_filter(queue, rows, previous, bpp):
    import pyopencl as cl

    height, width, channels = rows.shape
    row_bytes = width * bpp
    kernel = runtime.get_kernel(queue.context, "png", "paeth_filter", kernel_options(rows.dtype, channels))
    context = queue.context
    mf = cl.mem_flags
    in_place = runtime.zero_copy_device(queue)
    output = runtime.aligned_empty((height, row_bytes + 1), np.uint8)
    raw = rows.view(np.uint8).reshape(height, row_bytes)
    above = (
        np.zeros(row_bytes, np.uint8)
        if previous is None
        else np.ascontiguousarray(previous, dtype=rows.dtype).view(np.uint8).reshape(-1)
    )
    # CPU device: the arrays are the buffers; a GPU: one transfer each way
    raw, raw_buffer = runtime.host_buffer(queue, raw, access="read", in_place=in_place)
    _, output_buffer = runtime.host_buffer(queue, output, access="write", in_place=in_place)
    above_buffer = cl.Buffer(context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=above)
    kernel(
        queue,
        (-(-row_bytes // _VECTOR_BYTES), height),
        None,
        raw_buffer,
        above_buffer,
        np.int32(previous is not None),
        np.int32(row_bytes),
        np.int32(height),
        output_buffer,
    )
    runtime.fetch_outputs(queue, [output], [output_buffer], in_place=in_place)
    return output


def zlib_header(level: int) -> bytes:
    """The 2-byte zlib header (RFC 1950): deflate with a 32 KiB window, FLEVEL from ``level``,
    no preset dictionary, FCHECK making the pair a multiple of 31."""
    method = 0x78
    flags = (0 if level < 2 else 1 if level < 6 else 2 if level == 6 else 3) << 6
    flags += 31 - (method * 256 + flags) % 31
    return bytes((method, flags))


def adler32_combine(first: int, second: int, second_length: int) -> int:
    """The Adler-32 of A + B from that of A, that of B and B's length (zlib's adler32_combine)."""
    remainder = second_length % _ADLER_BASE
    low = ((first & 0xFFFF) + (second & 0xFFFF) - 1) % _ADLER_BASE
    high = ((first >> 16) + (second >> 16) + remainder * (first & 0xFFFF) - remainder) % _ADLER_BASE
    return low | (high << 16)


def chunk(kind: bytes, data: bytes) -> bytes:
    """One PNG chunk: length, type, data, CRC-32 of type and data."""
    from zlib_ng import zlib_ng

    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib_ng.crc32(data, zlib_ng.crc32(kind)))


_pool = None
_pool_pid = None
_pool_lock = threading.Lock()


def _deflate_pool():
    """The threads that deflate segments, one per core, shared by every writer of the process (a
    threaded batch's images share the cores instead of each taking all of them). A forked child
    (a worker process) makes its own: the parent's threads do not exist there."""
    global _pool, _pool_pid
    with _pool_lock:
        if _pool is None or _pool_pid != os.getpid():
            _pool_pid = os.getpid()
            from concurrent.futures import ThreadPoolExecutor

            _pool = ThreadPoolExecutor(max_workers=runtime.core_count(), thread_name_prefix="normaltools-png")
        return _pool


@contextlib.contextmanager
def deflate_threads(count: int):
    """Deflate with a pool of ``count`` threads inside the ``with`` block, then with the shared
    pool again (the benchmarks compare thread counts with it).

    Parameters
    ----------
    count : int
        Threads that deflate segments while the block runs.
    """
    global _pool
    from concurrent.futures import ThreadPoolExecutor

    shared, _pool = _pool, ThreadPoolExecutor(count)
    try:
        yield
    finally:
        _pool.shutdown()
        _pool = shared


def _deflate_segment(data, dictionary, level, prefix, final):
    """One segment as an IDAT chunk: (the chunk's bytes as a list, Adler-32 and length of
    ``data``, and when ``final`` the running CRC of the chunk so far, else None).

    The final segment's chunk is left open: its length counts the Adler-32 that follows the
    deflate stream, which the caller appends with the CRC once every segment's Adler-32 is known.
    """
    from zlib_ng import zlib_ng

    options = {"zdict": dictionary} if dictionary else {}
    # Z_FILTERED: libpng's strategy for filtered rows (at level 9 a grainy map is 9% smaller).
    compressor = zlib_ng.compressobj(level, zlib_ng.DEFLATED, -15, 8, zlib_ng.Z_FILTERED, **options)
    body = prefix + compressor.compress(data) + compressor.flush(zlib_ng.Z_FINISH if final else zlib_ng.Z_SYNC_FLUSH)
    crc = zlib_ng.crc32(body, zlib_ng.crc32(b"IDAT"))
    head = struct.pack(">I", len(body) + (4 if final else 0)) + b"IDAT"
    adler = zlib_ng.adler32(data)
    if final:
        return [head, body], adler, len(data), crc
    return [head, body, struct.pack(">I", crc)], adler, len(data), None


class PngWriter:
    """A PNG file's bytes, from its rows given a band at a time, top to bottom.

    Parameters
    ----------
    width, height, channels : int
        The image: 1 to 4 channels (grey, grey + alpha, RGB, RGBA).
    dtype : uint8 or uint16
        The samples' type (the rows may come in either byte order).
    level : int
        zlib level, 0 (stored) to 9.
    backend, queue
        Where the filter runs (``normaltools.runtime.resolve_backend``).

    Examples
    --------
    >>> writer = PngWriter(width, height, 3, np.uint8)          # doctest: +SKIP
    >>> for band in bands:                                      # doctest: +SKIP
    ...     for data in writer.write(band):
    ...         file.write(data)
    >>> writer.complete                                         # doctest: +SKIP
    True
    """

    def __init__(
        self,
        width: int,
        height: int,
        channels: int,
        dtype,
        *,
        level: int = DEFAULT_LEVEL,
        backend: str | None = None,
        queue=None,
    ):
        dtype = np.dtype(dtype)
        if dtype.kind != "u" or dtype.itemsize not in (1, 2):
            raise InvalidDataError(f"PNG stores 8- or 16-bit unsigned samples, not {dtype}")
        if channels not in _COLOUR_TYPES:
            raise InvalidDataError(f"PNG stores 1 to 4 channels, not {channels}")
        if not (1 <= width <= _MAX_DIMENSION and 1 <= height <= _MAX_DIMENSION):
            raise InvalidDataError(f"a PNG is 1 to {_MAX_DIMENSION} pixels a side, not {width}x{height}")
        if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or not 0 <= level <= 9:
            raise UsageError(f"the PNG compression level is 0 (stored) to 9, not {level!r}")
        self.width, self.height, self.channels, self.dtype = int(width), int(height), int(channels), dtype
        self.level = int(level)
        # A missing device is an error now, not at the first band; each band's filter is then
        # dispatched (runtime.dispatch) with this queue, so a filter that does not run there
        # makes every band NumPy's, with one warning.
        kind, queue = runtime.resolve_backend(backend, queue)
        self._backend, self._queue = (backend, queue) if kind == "opencl" else ("numpy", None)
        self._line_bytes = 1 + self.width * self.channels * dtype.itemsize
        self._rows_written = 0
        self._previous = None  # the last row given, for the next band's first line
        self._tail = b""  # the last WINDOW_BYTES of the filtered stream: the next segment's dictionary
        self._adler = 1  # Adler-32 of the filtered stream so far (of nothing: 1)

    @property
    def rows_written(self) -> int:
        return self._rows_written

    @property
    def complete(self) -> bool:
        """Whether every row has been given (and the file's last bytes returned)."""
        return self._rows_written == self.height

    def header(self) -> bytes:
        """The signature and IHDR chunk: the first bytes of the file."""
        ihdr = struct.pack(
            ">IIBBBBB", self.width, self.height, 8 * self.dtype.itemsize, _COLOUR_TYPES[self.channels], 0, 0, 0
        )
        return SIGNATURE + chunk(b"IHDR", ihdr)

    def write(self, rows):
        """Encode the next rows; yields the file's bytes as they are ready, in order: the header
        before the first rows, one IDAT chunk per segment, and after the last row the Adler-32
        and IEND. Consume it entirely before the next call.

        Parameters
        ----------
        rows : (R, W, C) array_like
            The next R rows (R may be 0), of the writer's width, channels and dtype.
        """
        rows = _checked_rows(rows)
        if rows.shape[1:] != (self.width, self.channels) or rows.dtype.itemsize != self.dtype.itemsize:
            raise InvalidDataError(
                f"PNG rows of this image are (rows, {self.width}, {self.channels}) "
                f"{self.dtype}, not {rows.shape} {rows.dtype}"
            )
        if self._rows_written + len(rows) > self.height:
            raise InvalidDataError(f"{self._rows_written + len(rows)} rows given for an image of {self.height}")
        pool = _deflate_pool()
        pending = collections.deque()
        launches = max(1, -(-len(rows) * self._line_bytes // FILTER_BYTES))
        rows_per_launch = max(1, -(-len(rows) // launches))  # even launches, no short last one
        rows_per_segment = max(1, SEGMENT_BYTES // self._line_bytes)
        in_flight = rows_per_launch // rows_per_segment + 1  # about one launch, deflated while the next is filtered
        try:
            for start in range(0, len(rows), rows_per_launch):
                piece = rows[start : start + rows_per_launch]
                lines = _filter(self._backend, self._queue, piece, self._previous).reshape(-1)
                self._previous = piece[-1].copy()  # the caller may reuse its band's memory
                for first in range(0, len(piece), rows_per_segment):
                    count = min(rows_per_segment, len(piece) - first)
                    begin, end = first * self._line_bytes, (first + count) * self._line_bytes
                    dictionary = (self._tail + lines[max(0, begin - WINDOW_BYTES) : begin].tobytes())[-WINDOW_BYTES:]
                    prefix = b""
                    if self._rows_written == 0:  # the file's first bytes, then the zlib stream's
                        yield self.header()
                        prefix = zlib_header(self.level)
                    self._rows_written += count
                    pending.append(
                        pool.submit(_deflate_segment, lines[begin:end], dictionary, self.level, prefix, self.complete)
                    )
                    while len(pending) > in_flight:
                        yield from self._finished(pending.popleft())
                self._tail = (self._tail + lines[-WINDOW_BYTES:].tobytes())[-WINDOW_BYTES:]
            while pending:
                yield from self._finished(pending.popleft())
        finally:
            for future in pending:  # an error, or the caller stopped early: drop the rest
                future.cancel()

    def _finished(self, future):
        """The bytes of a deflated segment, in order; after the image's last, the trailer."""
        from zlib_ng import zlib_ng

        parts, adler, length, open_crc = future.result()
        yield from parts
        self._adler = adler32_combine(self._adler, adler, length)
        if open_crc is not None:  # the image's last segment: the stream's Adler-32 closes its chunk
            trailer = struct.pack(">I", self._adler)
            yield trailer + struct.pack(">I", zlib_ng.crc32(trailer, open_crc))
            yield chunk(b"IEND", b"")


def png_chunks(pixels, *, level: int = DEFAULT_LEVEL, backend: str | None = None, queue=None):
    """A whole image's PNG file, as the byte strings to write one after another.

    Parameters
    ----------
    pixels : (H, W, C) array_like
        uint8 or uint16 (either byte order), 1 to 4 channels.
    level : int
        zlib level, 0 (stored) to 9.
    """
    pixels = _checked_rows(pixels)
    height, width, channels = pixels.shape
    writer = PngWriter(width, height, channels, pixels.dtype, level=level, backend=backend, queue=queue)
    yield from writer.write(pixels)


__all__ = [
    "DEFAULT_LEVEL",
    "PngWriter",
    "own_png_level",
    "paeth_filter",
    "png_chunks",
    "SIGNATURE",
    "SEGMENT_BYTES",
    "FILTER_BYTES",
    "WINDOW_BYTES",
    "PNG_FILTER_PAETH",
    "kernel_options",
    "program_variants",
    "zlib_header",
    "adler32_combine",
    "chunk",
    "deflate_threads",
]
