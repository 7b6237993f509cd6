"""NumPy reference for PNG filtering: written for clarity, not speed; the ground truth the OpenCL
filter kernel (``kernels/png.cl``) is tested against, and the NumPy backend of the PNG writer.

A scanline is a row's samples as bytes in file order (16-bit samples big-endian); ``bpp`` is the
bytes per complete pixel. PNG's five filters (specification, section 9) predict byte x from
``a`` (the byte ``bpp`` to the left), ``b`` (the byte above) and ``c`` (above and to the left),
each 0 where it falls outside the image, and store ``(raw − prediction) mod 256`` after a
filter-type byte: 0 None, 1 Sub (a), 2 Up (b), 3 Average (floor((a + b) / 2)), 4 Paeth.

``paeth_filter`` filters every row with Paeth, as the writer does; ``unfilter`` undoes any of
the five on each line, the inverse a decoder applies, written from the specification and not
from the filter (the tests decode files with it next to OpenImageIO, OpenCV and Pillow).
"""

from __future__ import annotations

import numpy as np

#: PNG filter-type bytes (specification, table 9.1).
FILTER_NONE, FILTER_SUB, FILTER_UP, FILTER_AVERAGE, FILTER_PAETH = range(5)


def paeth_predictor(a, b, c):
    """The Paeth predictor of the specification (9.4), elementwise on integer arrays: of a, b
    and c, the one closest to p = a + b − c, ties in the order a, b, c."""
    a, b, c = (np.asarray(v, dtype=np.int32) for v in (a, b, c))
    p = a + b - c
    pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - c)
    return np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))


def paeth_filter(scanlines, bpp: int, previous=None) -> np.ndarray:
    """Filter every scanline with Paeth.

    Parameters
    ----------
    scanlines : (R, N) uint8 array
        R rows of N bytes in file order.
    bpp : int
        Bytes per complete pixel (N is a multiple of it).
    previous : (N,) uint8 array, optional
        The row above the first (a band's predecessor); None on the image's first row, where
        the bytes above count as 0.

    Returns
    -------
    filtered : (R, 1 + N) uint8
        Each row's filter-type byte (4) and its filtered bytes.
    """
    raw = np.asarray(scanlines, dtype=np.uint8).astype(np.int32)
    rows, length = raw.shape
    above = np.zeros_like(raw)
    above[1:] = raw[:-1]
    if previous is not None:
        above[0] = np.asarray(previous, dtype=np.uint8)
    left = np.zeros_like(raw)
    left[:, bpp:] = raw[:, :-bpp]
    above_left = np.zeros_like(raw)
    above_left[:, bpp:] = above[:, :-bpp]
    filtered = np.empty((rows, 1 + length), np.uint8)
    filtered[:, 0] = FILTER_PAETH
    filtered[:, 1:] = (raw - paeth_predictor(left, above, above_left)) % 256
    return filtered


def unfilter(lines, bpp: int) -> np.ndarray:
    """Undo the filters of decompressed PNG lines, top to bottom.

    Parameters
    ----------
    lines : (R, 1 + N) uint8 array
        Each line's filter-type byte and its N filtered bytes.
    bpp : int

    Returns
    -------
    scanlines : (R, N) uint8
    """
    lines = np.asarray(lines, dtype=np.uint8)
    rows, length = lines.shape[0], lines.shape[1] - 1
    raw = np.zeros((rows, length), np.int32)
    above = np.zeros(length, np.int32)
    for y in range(rows):
        kind, data = int(lines[y, 0]), lines[y, 1:].astype(np.int32)
        row = raw[y]
        if kind == FILTER_NONE:
            row[:] = data
        elif kind == FILTER_UP:
            row[:] = (data + above) % 256
        elif kind in (FILTER_SUB, FILTER_AVERAGE, FILTER_PAETH):
            # Left to right one pixel at a time: byte x needs the reconstructed byte x − bpp.
            for x0 in range(0, length, bpp):
                x = slice(x0, x0 + bpp)
                a = row[x0 - bpp : x0] if x0 else np.zeros(bpp, np.int32)
                c = above[x0 - bpp : x0] if x0 else np.zeros(bpp, np.int32)
                b = above[x]
                if kind == FILTER_SUB:
                    prediction = a
                elif kind == FILTER_AVERAGE:
                    prediction = (a + b) // 2
                else:
                    prediction = paeth_predictor(a, b, c)
                row[x] = (data[x] + prediction) % 256
        else:
            raise ValueError(f"line {y}: filter type {kind} is not one of PNG's 0-4")
        above = row
    return raw.astype(np.uint8)
