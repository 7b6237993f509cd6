"""Heightfields larger than memory: a file → normal map file conversion by bands of rows.

The image is never held whole: bands of ``band_rows`` rows, each with the filter's halo of rows
gathered by the border rule, go from the reader (``normaltools.io.bands.BandReader``: scanline or
tile reads) through the same kernels as the whole-image path (``height_band_to_normal_map``) to the
writer (``write_bands``: scanline writes into a staged file, verified, then published). The result is
bit-identical to ``height_to_normal_map`` of the whole image.

Memory: one band of input, its heights and its output, plus the rows kept for the halo and, for
``wrap``, the first and last ``2R + 1`` rows (R = the filter's radius). ``wrap`` needs the image's
last rows before its first band: on formats without random access (PNG, JPEG) reading them first is
one extra decoding pass over the file (docs/scale.md gives its measured cost).

GeoTIFF inputs: the GDAL_NODATA value counts as a non-finite height (an error, or replaced with
``replace_nonfinite``), and the georeferencing tags are kept in a TIFF output.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from .borders import border_index
from .errors import UsageError
from .height import filter_radius, height_band_to_normal_map, nodata_to_nan
from .height_filters import is_global_filter

__all__ = [
    "BAND_BYTES",
    "stream_height_to_normal_map",
    "check_stream_target",
]

log = logging.getLogger("normaltools")

#: Bytes of output per band by default: large enough that per-band costs vanish, small enough
#: that a 32768-wide row band stays far below a gigabyte with everything else it needs.
BAND_BYTES = 48 * 2**20


def check_stream_target(target) -> None:
    """``UsageError`` for an output that cannot be written by bands: a GPU texture, whose mip
    chain and blocks are made from the whole image (its extension alone said "cannot write")."""
    target = os.fsdecode(os.fspath(target))
    if Path(target).suffix.lower() in (".dds", ".ktx2"):
        raise UsageError(
            f"{target}: a GPU texture (.dds, .ktx2) is made from the whole image (its mip chain "
            "and blocks), not by bands; convert it without --stream"
        )


def stream_height_to_normal_map(
    source,
    target,
    *,
    band_rows: int | None = None,
    encoding: str = "rgb",
    bits=8,
    alpha: bool = False,
    blue_channel: bool = False,
    inputs=(),
    max_pixels=None,
    attributes=None,
    overwrite=True,
    backend: str | None = None,
    queue=None,
    **options,
):
    """Convert the height file ``source`` into the normal map file ``target`` by bands of rows.

    Parameters
    ----------
    source, target : path
        Any image ``read_image`` reads; any extension ``write_image`` writes for ``bits``.
    band_rows : int, optional
        Rows per band (default: ``BAND_BYTES`` of output).
    encoding, bits, alpha, **options
        As ``height_to_normal_map`` (strength, filter, border, y, invert_height, channel,
        replace_nonfinite); the spectral filter, global, is refused.
    blue_channel : bool
        Write two-channel encodings (xy, oct) as R, G with B = 0, as ``height2normal`` does.
    inputs : sequence of paths
        Files the output must not overwrite (``source`` is always one).
    max_pixels : int, optional
        Refuse larger images (default ``io.bands.MAX_STREAM_PIXELS``, not the whole-image limit).
    overwrite : bool
        Replace an existing ``target`` (default); with False a file of that name, even one that
        appears while the image is converted, is kept and ``OutputExistsError`` raised.
    attributes : dict, optional
        Writer settings, as ``write_image`` takes them (``{"png:compressionLevel": 1}``).

    Returns
    -------
    shape : (H, W, C) of the written map
    """
    from . import codec
    from .io.bands import BandReader, write_bands

    check_stream_target(target)
    filter = options.get("filter", "sobel3")
    border = options.get("border", "wrap")
    if is_global_filter(filter):
        raise UsageError(
            "the spectral filter is global (an FFT of the whole image) and cannot stream; choose a local filter"
        )
    codec.check_encoding(encoding, bits)
    if band_rows is not None and (not isinstance(band_rows, int) or band_rows <= 0):
        raise UsageError(f"band_rows must be a positive whole number, not {band_rows!r}")
    radius = filter_radius(filter)
    channels = (4 if alpha else 3) if encoding == "rgb" else (3 if blue_channel else 2)
    dtype = np.dtype(codec.STORAGE[bits][0])
    with BandReader(source, max_pixels=max_pixels) as reader:
        width, height = reader.width, reader.height
        if band_rows is None:
            band_rows = max(1, BAND_BYTES // (width * channels * dtype.itemsize))
        rows = _HaloRows(reader, radius, border)
        nodata = reader.nodata

        def bands():
            for r0 in range(0, height, band_rows):
                r1 = min(height, r0 + band_rows)
                block = rows.block(r0, r1)
                if nodata is not None:  # every band scaled alike, nodata compared before the scaling
                    block = nodata_to_nan(block, nodata)
                band = height_band_to_normal_map(
                    block,
                    halo=radius,
                    encoding=encoding,
                    bits=bits,
                    alpha=alpha,
                    backend=backend,
                    queue=queue,
                    **options,
                )
                if band.shape[2] < channels:
                    band = np.concatenate([band, np.zeros_like(band[:, :, :1])], axis=2)
                yield band

        write_bands(
            target,
            _prefetched(bands()),
            width=width,
            height=height,
            channels=channels,
            dtype=dtype,
            inputs=(source, *inputs),
            geotiff=reader.geotiff,
            attributes=attributes,
            overwrite=overwrite,
        )
    return height, width, channels


def _prefetched(iterator, depth: int = 1):
    """``iterator``'s items, computed one ahead in a thread: the next band is read and converted
    while the writer encodes this one (memory: ``depth`` more bands). Its exceptions are raised
    here, in order; the thread stops when the consumer does."""
    import queue
    import threading

    items = queue.Queue(maxsize=depth)
    stop = threading.Event()
    done = object()

    def produce():
        try:
            for item in iterator:
                if not _offer(items, stop, (item, None)):
                    return
        except BaseException as error:  # handed to the consumer
            _offer(items, stop, (done, error))
            return
        _offer(items, stop, (done, None))

    worker = threading.Thread(target=produce, name="normaltools-stream-read", daemon=True)
    worker.start()
    try:
        while True:
            item, error = items.get()
            if item is done:
                if error is not None:
                    raise error
                return
            yield item
    finally:
        stop.set()  # the producer gives up within 0.1 s, even on a full queue
        worker.join()


def _offer(items, stop, entry) -> bool:
    """Put ``entry`` unless the consumer stopped first; whether it was put."""
    import queue

    while not stop.is_set():
        try:
            items.put(entry, timeout=0.1)
            return True
        except queue.Full:
            continue
    return False


class _HaloRows:
    """Rows of the image for band [r0, r1) with R rows of halo each side, read forward only.

    Rows near the band come from a window kept from the previous band; rows far from it (wrap:
    the last rows for the first band, the first rows for the last) from the edge rows read once.
    """

    def __init__(self, reader, radius, border):
        self.reader, self.radius, self.border = reader, radius, border
        height = reader.height
        edge = min(height, 2 * radius + 1)
        self.bottom_start = height - edge
        # wrap reads the last rows first: for a sequential format, one extra decoding pass.
        self.bottom = reader.read_rows(self.bottom_start, height) if border == "wrap" and height > edge else None
        self.top = None
        self.window_start, self.window = 0, None  # rows [window_start, window_start + len(window))

    def _forward(self, begin, end):
        """Rows [begin, end) from the forward window (begin ≥ what was dropped)."""
        have_end = self.window_start + (0 if self.window is None else len(self.window))
        if end > have_end:
            new = self.reader.read_rows(have_end, end)
            self.window = new if self.window is None else np.concatenate([self.window, new])
            if self.top is None:
                self.top = self.window[: min(len(self.window), 2 * self.radius + 1)].copy()
        assert self.window is not None  # the first band read it
        # keep only what a later band can still read
        drop = begin - self.window_start
        if drop > 0:
            self.window = self.window[drop:]
            self.window_start = begin
        return self.window[begin - self.window_start : end - self.window_start]

    def block(self, r0, r1):
        height, radius = self.reader.height, self.radius
        needed = border_index(np.arange(r0 - radius, r1 + radius), height, self.border)
        lo, hi = max(0, r0 - 2 * radius - 1), min(height, r1 + 2 * radius + 1)
        near = (needed >= lo) & (needed < hi)
        low_near = int(needed[near].min()) if near.any() else r0
        forward = self._forward(min(low_near, r0), max(int(needed[near].max()) + 1, r1) if near.any() else r1)
        start = min(low_near, r0)
        pieces, index = [forward], np.empty(len(needed), np.int64)
        index[near] = needed[near] - start
        far = ~near
        if far.any():
            offset = len(forward)
            edge = np.concatenate([x for x in (self.top, self.bottom) if x is not None])
            top_len = 0 if self.top is None else len(self.top)
            pieces.append(edge)
            for position in np.flatnonzero(far):
                row = int(needed[position])
                if row < top_len:
                    index[position] = offset + row
                elif self.bottom is not None and row >= self.bottom_start:
                    index[position] = offset + top_len + row - self.bottom_start
                else:  # cannot happen: far rows are within 2R + 1 of an edge
                    raise AssertionError(f"row {row} is neither near band {r0}..{r1} nor at an edge")
        pool = pieces[0] if len(pieces) == 1 else np.concatenate(pieces)
        return pool[index]
