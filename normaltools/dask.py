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

``convert_tiled`` converts one large image file on a cluster by tiles: each worker reads its own
region of the file (``normaltools.io.tiles.read_tiles``), computes its tiles and writes them (a zarr
store) or encodes them for the client to write in order (a tiled TIFF).

The global spectral filter needs the whole array (an FFT) and is refused. Needs the ``[dask]``
extra (``pip install 'normaltools[dask]'``).
"""

from __future__ import annotations

import os
from typing import Any, Literal

import numpy as np

from .errors import ImageFileError, UsageError

try:  # the [dask] extra: name it here rather than fail later on a bare import inside a function
    import dask.array  # noqa: F401
except ImportError as error:
    raise ModuleNotFoundError(
        f"normaltools.dask needs the [dask] extra ({error}): pip install 'normaltools[dask]'", name=error.name
    ) from None
from .height import DEFAULT_STRENGTH, filter_radius, height_band_to_normal, height_band_to_normal_map, height_from_image

#: Border rule → numpy.pad mode (what dask.array.pad implements).
PAD_MODES: dict[str, Literal["wrap", "edge", "reflect", "symmetric"]] = {
    "wrap": "wrap",
    "clamp": "edge",
    "reflect": "symmetric",
    "mirror": "reflect",
}


def height_to_normal(
    array,
    *,
    strength: float = DEFAULT_STRENGTH,
    filter: str = "sobel3",
    border: str = "wrap",
    y: str = "opengl",
    invert_height: bool = False,
    channel: str = "luminance",
    replace_nonfinite: float | None = None,
    chunks=None,
    backend: str | None = None,
    queue=None,
):
    """``normaltools.height_to_normal`` of a dask array: an ``(H, W, 3)`` float32 dask array.

    Parameters
    ----------
    array : (H, W) or (H, W, C) dask or NumPy array
        C: as ``height_from_image`` takes them (the channel axis is gathered into one chunk).
    chunks : optional
        Rechunk the input first (``dask.array.rechunk`` syntax); default: its own chunks, or
        ``"auto"`` for a NumPy array.
    strength : float
        As for ``normaltools.height_to_normal``, as are the options below.
    filter : str
        As for ``normaltools.height_to_normal``, but ``"spectral"`` is refused.
    border : str
    y : str
    invert_height : bool
    channel : str
    replace_nonfinite : float, optional
    backend : {"auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional
    """
    options = dict(
        strength=strength,
        filter=filter,
        border=border,
        y=y,
        invert_height=invert_height,
        replace_nonfinite=replace_nonfinite,
        backend=backend,
        queue=queue,
    )
    return _overlapped(
        array,
        chunks,
        filter,
        border,
        channel,
        3,
        np.float32,
        lambda block, halo: height_band_to_normal(block, halo=halo, **{**options, "border": "clamp"}),
    )


def height_to_normal_map(
    array,
    *,
    encoding: str = "rgb",
    bits=8,
    alpha: bool = False,
    strength: float = DEFAULT_STRENGTH,
    filter: str = "sobel3",
    border: str = "wrap",
    y: str = "opengl",
    invert_height: bool = False,
    channel: str = "luminance",
    replace_nonfinite: float | None = None,
    chunks=None,
    backend: str | None = None,
    queue=None,
):
    """``normaltools.height_to_normal_map`` of a dask array: an ``(H, W, C)`` dask array of the
    encoded map (C = 3 or 4 for rgb, 2 for xy/oct). Parameters as ``height_to_normal``."""
    from . import codec

    codec.check_encoding(encoding, bits, alpha=alpha)
    channels = (4 if alpha else 3) if encoding == "rgb" else 2
    options: dict[str, Any] = dict(
        encoding=encoding,
        bits=bits,
        alpha=alpha,
        strength=strength,
        filter=filter,
        y=y,
        invert_height=invert_height,
        replace_nonfinite=replace_nonfinite,
        backend=backend,
        queue=queue,
    )
    return _overlapped(
        array,
        chunks,
        filter,
        border,
        channel,
        channels,
        codec.STORAGE[bits][0],
        lambda block, halo: height_band_to_normal_map(block, halo=halo, border="clamp", **options),
    )


def convert_tiled(
    source,
    target,
    *,
    client=None,
    tile=None,
    encoding: str = "rgb",
    bits=8,
    alpha: bool = False,
    blue_channel: bool = False,
    overwrite: bool = True,
    max_pixels=None,
    backend: str | None = None,
    **options,
):
    """Convert the height file (or zarr store) ``source`` into the normal map ``target`` by tiles.

    Every task runs in a worker: it reads its region of ``source`` (with the filter's halo, from
    its neighbours' reads), computes its tile of the map and writes it (``.zarr``: a chunk of the
    store) or encodes it (``.tif``/``.tiff``: deflate, the client writes the encoded tiles in
    order). The map is bit-identical to ``normaltools.height_to_normal_map`` of the whole image.
    ``docs/scale.md`` says which inputs read in parallel (tiled TIFF and EXR, striped TIFF and
    scanline EXR by bands of rows, zarr; PNG and JPEG decode in one task).

    Parameters
    ----------
    source : path
        A file ``read_image`` reads, or a zarr store of an ``(H, W)`` or ``(H, W, C)`` array.
    target : path
        ``.tif``/``.tiff`` (8, 16 bits or float) or ``.zarr``.
    client : distributed.Client, optional
        Where the tasks run; default: this process's threads (dask's threaded scheduler).
    tile : int or (int, int), optional
        Output tiles and compute chunks, multiples of 16 (default ``io.tiles.DEFAULT_TILE``).
    encoding, bits, alpha, **options
        As ``height_to_normal_map`` (strength, filter, border, y, invert_height, channel,
        replace_nonfinite); the spectral filter, global, is refused.
    blue_channel : bool
        Write two-channel encodings (xy, oct) as R, G with B = 0, as ``height2normal`` does.
    overwrite : bool
        Replace an existing ``target`` (default); with False a target that exists, or appears
        while the map is computed, is kept and ``OutputExistsError`` raised.
    max_pixels : int, optional
        Refuse larger images (default ``io.bands.MAX_STREAM_PIXELS``).

    Returns
    -------
    shape : (H, W, C) of the written map

    Notes
    -----
    GeoTIFF inputs: GDAL_NODATA heights count as non-finite (an error, or ``replace_nonfinite``),
    and a TIFF output keeps the georeferencing tags. Nothing is published at ``target`` unless
    every tile was written; the input is only read.
    """
    from pathlib import Path

    from . import codec
    from .io import check_output_path, same_file
    from .io.tiles import DEFAULT_TILE, check_tile, read_tiles, write_tiled_tiff, write_zarr

    target = Path(target)
    extension = target.suffix.lower()
    codec.check_encoding(encoding, bits)
    dtype = np.dtype(codec.STORAGE[bits][0])
    tile = check_tile(DEFAULT_TILE if tile is None else tile)
    if extension not in (".tif", ".tiff", ".zarr"):
        raise UsageError(
            f"{target}: the tiled conversion writes .tif, .tiff or .zarr (PNG has no tiles; "
            "EXR tiles are compressed by the process that writes the file, so workers cannot "
            "encode them); for other formats convert on one machine (--stream)"
        )
    if extension == ".zarr":
        folder = target.parent if str(target.parent) else Path(".")
        if not folder.is_dir():
            raise ImageFileError(f"{target}: the output folder {folder} does not exist; create it first")
        if same_file(target, source):
            raise UsageError(f"{target}: the output would overwrite the input; choose another name")
        if not overwrite and os.path.lexists(target):
            raise UsageError(f"{target} exists; add --overwrite to replace it")
    else:
        check_output_path(target, inputs=[source], dtype=dtype, overwrite=overwrite)
    opened = read_tiles(source, tile=max(tile), max_pixels=max_pixels)
    if opened.parallelism == "none":
        import logging

        logging.getLogger("normaltools").info(  # a note, not a problem: shown with --debug
            "%s: this format decodes from the top only, so one worker reads the whole image (no parallel "
            "reads; compute and encoding still spread); larger than a worker's memory: --stream on one machine",
            source,
        )
    heights = opened.array
    # compute in the output's tiles: the one chunk of a sequential file and the bands of a striped
    # one spread over the workers, tiny store chunks merge; a tile smaller than the halo at the
    # right or bottom edge is merged by the overlap and split again when written
    # dask's rechunk is unannotated: the checker takes its default, "auto", for chunks' type
    heights = heights.rechunk(tile + ((-1,) if heights.ndim == 3 else ()))  # pyright: ignore[reportArgumentType]
    if opened.nodata is not None:
        heights = _nodata_as_nan(heights, opened.nodata)
    normals = height_to_normal_map(heights, encoding=encoding, bits=bits, alpha=alpha, backend=backend, **options)
    if blue_channel and normals.shape[2] == 2:
        import dask.array as da

        normals = da.concatenate([normals, da.zeros_like(normals[:, :, :1])], axis=2)
    if extension == ".zarr":
        write_zarr(
            target,
            normals,
            tile=tile,
            client=client,
            overwrite=overwrite,
            attributes={"normaltools": {"encoding": encoding, "bits": str(bits), "y": options.get("y", "opengl")}},
        )
    else:
        write_tiled_tiff(
            target, normals, tile=tile, client=client, geotiff=opened.geotiff, overwrite=overwrite, sources=heights
        )
    return normals.shape


def _nodata_as_nan(heights, nodata):
    """``height.nodata_to_nan`` on every chunk of a single-band field (several bands keep their
    values)."""
    from .height import nodata_to_nan

    if heights.ndim != 2:
        return heights
    return heights.map_blocks(nodata_to_nan, nodata, dtype=np.float64 if heights.dtype == np.float64 else np.float32)


def _overlapped(array, chunks, filter, border, channel, channels, dtype, compute):
    """Pad by the border rule, overlap by the halo, compute each chunk, drop its halo columns."""
    import dask.array as da
    from dask.array.overlap import ensure_minimum_chunksize

    from .borders import check_border
    from .height import check_options
    from .height_filters import is_global_filter

    if is_global_filter(filter):
        raise UsageError(
            "the spectral filter is global (an FFT of the whole array) and cannot run on "
            "dask chunks; choose a local filter"
        )
    check_options(filter=filter, border=border, channel=channel)
    check_border(border)
    x = array if isinstance(array, da.Array) else da.from_array(np.asarray(array), chunks=chunks or "auto")
    if chunks is not None and isinstance(array, da.Array):
        x = x.rechunk(chunks)
    if x.ndim == 3:  # the height channel first, per pixel, on chunks that hold every channel
        # dask's rechunk is unannotated: the checker takes its default, "auto", for chunks' type
        x = x.rechunk({2: -1}).map_blocks(  # pyright: ignore[reportArgumentType]
            lambda b: height_from_image(b, channel=channel),
            drop_axis=2,
            dtype=np.float32 if x.shape[2] > 2 and channel not in "rgba" else x.dtype,
        )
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
    padded = padded.rechunk(
        tuple((c[0] + radius, *c[1:-1], c[-1] + radius) if len(c) > 1 else (c[0] + 2 * radius,) for c in original)
    )
    overlapped = da.overlap.overlap(padded, depth={0: radius, 1: radius}, boundary="none")

    def block_normals(block):
        return compute(block, radius)[:, radius:-radius]

    return overlapped.map_blocks(block_normals, new_axis=2, chunks=(original[0], original[1], (channels,)), dtype=dtype)


__all__ = ["PAD_MODES", "convert_tiled", "height_to_normal", "height_to_normal_map"]
