"""Height fields as dask arrays: the normal map of an array larger than one machine's memory.

``height_to_normal`` and ``height_to_normal_map`` take a 2-D dask array (or a NumPy array, chunked
here) and return a dask array whose chunks are computed by the same kernels as the single-array
functions, bit-identical to them. Each chunk is handed over with the filter's halo (R rows and
columns each side, R = ``filter_radius``): the array is first padded by the border rule with
``dask.array.pad`` (wrap ↔ numpy's ``wrap``, the same as dask's ``periodic``; clamp ↔ ``edge``,
dask's ``nearest``; reflect ↔ ``symmetric``, dask's ``reflect``; mirror ↔ numpy's ``reflect``,
which dask's overlap has no boundary for), then overlapped with ``boundary="none"``, so every border
is mapped exactly and the four take one code path. Chunks smaller than the halo are merged first
(``ensure_minimum_chunksize``); arrays smaller than the halo are computed in one chunk.

The global spectral filter needs the whole array (an FFT) and is refused. Needs the ``[dask]``
extra (``pip install 'normaltools[dask]'``).
"""

from __future__ import annotations

import numpy as np

from .errors import UsageError
from .height import (DEFAULT_STRENGTH, filter_radius, height_band_to_normal, height_band_to_normal_map,
                     height_from_image)

#: Border rule → numpy.pad mode (what dask.array.pad implements).
PAD_MODES = {"wrap": "wrap", "clamp": "edge", "reflect": "symmetric", "mirror": "reflect"}


def height_to_normal(array, *, strength: float = DEFAULT_STRENGTH, filter: str = "sobel3",
                     border: str = "wrap", y: str = "opengl", invert_height: bool = False,
                     channel: str = "luminance", replace_nonfinite: float | None = None,
                     chunks=None, backend: str | None = None, queue=None):
    """``normaltools.height_to_normal`` of a dask array: an ``(H, W, 3)`` float32 dask array.

    Parameters
    ----------
    array : (H, W) or (H, W, C) dask or NumPy array
        C: as ``height_from_image`` takes them (the channel axis is gathered into one chunk).
    chunks : optional
        Rechunk the input first (``dask.array.rechunk`` syntax); default: its own chunks, or
        ``"auto"`` for a NumPy array.
    strength, filter, border, y, invert_height, channel, replace_nonfinite, backend, queue
        As ``normaltools.height_to_normal``; ``filter="spectral"`` is refused.
    """
    options = dict(strength=strength, filter=filter, border=border, y=y, invert_height=invert_height,
                   replace_nonfinite=replace_nonfinite, backend=backend, queue=queue)
    return _overlapped(array, chunks, filter, border, channel, 3, np.float32,
                       lambda block, halo: height_band_to_normal(block, halo=halo, **{**options, "border": "clamp"}))


def height_to_normal_map(array, *, encoding: str = "rgb", bits=8, alpha: bool = False,
                         strength: float = DEFAULT_STRENGTH, filter: str = "sobel3", border: str = "wrap",
                         y: str = "opengl", invert_height: bool = False, channel: str = "luminance",
                         replace_nonfinite: float | None = None, chunks=None, backend: str | None = None,
                         queue=None):
    """``normaltools.height_to_normal_map`` of a dask array: an ``(H, W, C)`` dask array of the
    encoded map (C = 3 or 4 for rgb, 2 for xy/oct). Parameters as ``height_to_normal``."""
    from . import codec

    codec.check_encoding(encoding, bits)
    if alpha and encoding != "rgb":
        raise UsageError("alpha is only added to rgb encodings")
    channels = (4 if alpha else 3) if encoding == "rgb" else 2
    options = dict(encoding=encoding, bits=bits, alpha=alpha, strength=strength, filter=filter, y=y,
                   invert_height=invert_height, replace_nonfinite=replace_nonfinite, backend=backend,
                   queue=queue)
    return _overlapped(array, chunks, filter, border, channel, channels, codec.STORAGE[bits][0],
                       lambda block, halo: height_band_to_normal_map(block, halo=halo, border="clamp", **options))


def _overlapped(array, chunks, filter, border, channel, channels, dtype, compute):
    """Pad by the border rule, overlap by the halo, compute each chunk, drop its halo columns."""
    import dask.array as da
    from dask.array.overlap import ensure_minimum_chunksize

    from .borders import check_border
    from .height import check_options

    if filter == "spectral":
        raise UsageError("the spectral filter is global (an FFT of the whole array) and cannot run on "
                         "dask chunks; choose a local filter")
    check_options(filter=filter, border=border, channel=channel)
    check_border(border)
    x = array if isinstance(array, da.Array) else da.from_array(np.asarray(array), chunks=chunks or "auto")
    if chunks is not None and isinstance(array, da.Array):
        x = x.rechunk(chunks)
    if x.ndim == 3:  # the height channel first, per pixel, on chunks that hold every channel
        x = x.rechunk({2: -1}).map_blocks(lambda b: height_from_image(b, channel=channel), drop_axis=2,
                                          dtype=np.float32 if x.shape[2] > 2 and channel not in "rgba" else x.dtype)
    elif x.ndim != 2:
        raise UsageError(f"a height field is (H, W) or (H, W, C); got a dask array of shape {x.shape}")
    else:
        x = x.map_blocks(lambda b: height_from_image(b, channel=channel), dtype=x.dtype)
    radius = filter_radius(filter)
    rows, cols = x.shape
    if rows == 0 or cols == 0:
        raise UsageError(f"the height field is empty ({cols}x{rows} pixels)")
    dtype = np.dtype(dtype)
    if min(rows, cols) <= 2 * radius:  # smaller than the halo: one chunk, padded in NumPy
        x = x.rechunk(-1)

        def whole(block):
            padded = np.pad(block, radius, mode=PAD_MODES[border])
            return compute(padded, radius)[:, radius:-radius]

        return x.map_blocks(whole, new_axis=2, chunks=(x.chunks[0], x.chunks[1], (channels,)), dtype=dtype)
    x = x.rechunk(tuple(ensure_minimum_chunksize(radius, c) for c in x.chunks))
    original = x.chunks
    padded = da.pad(x, radius, mode=PAD_MODES[border])
    # the pad joins the first and last chunk of each axis, so each chunk has its halo on both sides
    padded = padded.rechunk(tuple((c[0] + radius, *c[1:-1], c[-1] + radius) if len(c) > 1 else
                                  (c[0] + 2 * radius,) for c in original))
    overlapped = da.overlap.overlap(padded, depth={0: radius, 1: radius}, boundary="none")

    def block_normals(block):
        return compute(block, radius)[:, radius:-radius]

    return overlapped.map_blocks(block_normals, new_axis=2, chunks=(original[0], original[1], (channels,)),
                                 dtype=dtype)


__all__ = ["PAD_MODES", "height_to_normal", "height_to_normal_map"]
