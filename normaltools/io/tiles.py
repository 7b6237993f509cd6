"""Images by tiles on a cluster: a file as a dask array read region by region in the workers, and a
normal map written tile by tile from them.

Reading (``read_tiles``): the dask array's tasks carry only the file's path and their region; each
task opens the file in the process it runs in (a worker) and reads that region alone, through
OpenImageIO's tile reads (tiled TIFF, tiled EXR: chunks are whole multiples of the file's tiles)
or scanline reads (striped TIFF, scanline EXR: chunks are bands of whole rows, multiples of the
rows per strip, since a strip holds whole rows), or ``dask.array.from_zarr`` for a zarr store.
Nothing is read on the client but the header. Formats without random access (PNG, JPEG, TGA, …)
decode from the top whatever region is asked: they are read in one task, whole, so they allow no
read parallelism and must fit one worker's memory (``TileSource.parallelism`` says which case
applies; ``normaltools.stream`` converts such files larger than memory by bands on one machine).

Writing:

* ``write_tiled_tiff``: each worker computes its tiles and encodes them as tifffile writes them
  (deflate, the codec tifffile itself uses, of the tile zero-padded to the full tile shape); the
  client receives the encoded tiles, in order, a few rows of tiles ahead, and hands them to
  tifffile, which writes pre-encoded tiles from an iterator of bytes. The client's serial write
  of bytes is the only serial step. Published as every file is (``publish``): staged, verified
  (header and last row read back), put in place in one step. GeoTIFF tags are kept.
* ``write_zarr``: each worker writes its own chunks (files) of a zarr store in a hidden temporary
  folder beside the target; the folder is verified (every chunk present), ``fsync``-ed and renamed
  to the target name in one step (``publish.staged_folder``), so a failure leaves nothing there.

EXR is not written by tiles: OpenImageIO compresses inside ``ImageOutput.write_tile`` in the
process that holds the file, so workers could not encode their tiles and the client would compress
every tile itself. Write a zarr store or a float32 tiled TIFF instead.
"""

from __future__ import annotations

import collections
import contextlib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import runtime
from ..errors import ImageFileError, UsageError
from ..native import one_line

if TYPE_CHECKING:
    import dask.array

#: Edge of the tiles written and of the chunks computed, in pixels, unless asked otherwise
#: (a multiple of 16, as TIFF tiles must be).
DEFAULT_TILE = 512

#: Formats whose decoders start from the top whatever region is asked.
SEQUENTIAL_FORMATS = ("png", "jpeg", "gif", "pnm", "targa", "hdr")  # as io.bands.BandReader.sequential

_TIFF = (".tif", ".tiff")


@dataclass
class TileSource:
    """An image file opened for reading by regions.

    Attributes
    ----------
    array : dask.array.Array
        ``(H, W)`` or ``(H, W, C)``, chunked along the file's own layout.
    parallelism : str
        ``"tiles"`` (tiled TIFF or EXR, a zarr store: any region reads only its tiles),
        ``"rows"`` (striped TIFF, scanline EXR: regions are bands of whole rows) or ``"none"``
        (PNG, JPEG, …: one task decodes the whole file).
    geotiff : dict
        GeoTIFF tags by code (``bands.GEOTIFF_TAGS``), empty if none.
    nodata : float or None
        GDAL_NODATA, the value of missing heights.
    """

    array: dask.array.Array
    parallelism: str
    geotiff: dict = field(default_factory=dict)
    nodata: float | None = None


def is_zarr_store(path) -> bool:
    """Whether ``path`` is a zarr store (a folder with zarr v3 or v2 metadata).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    bool
    """
    path = Path(path)
    return path.is_dir() and any((path / name).is_file() for name in ("zarr.json", ".zarray"))


def read_tiles(path, *, tile: int = DEFAULT_TILE, max_pixels=None) -> TileSource:
    """Open ``path`` (an image file or a zarr store) as a dask array read region by region.

    Parameters
    ----------
    path : str or os.PathLike
    tile : int
        The chunk edge wanted; rounded up to whole tiles (or strips) of the file.
    max_pixels : int, optional
        Refuse larger images (default ``bands.MAX_STREAM_PIXELS``).
    """
    import dask.array as da

    from ..native import captured_native_stderr, oiio_error
    from .bands import MAX_STREAM_PIXELS, nodata_as_read, nodata_value, read_geotiff_tags
    from .images import SIGNED_TYPES, oiio_module, openable_name

    limit = MAX_STREAM_PIXELS if max_pixels is None else int(max_pixels)
    path = os.fsdecode(os.fspath(path))
    if is_zarr_store(path):
        array = _open_zarr(path, tile)
        _check_size(path, array.shape[1], array.shape[0], limit)
        return TileSource(array, "tiles")
    if not os.path.isfile(path):
        raise ImageFileError(
            f"{path}: file not found" if not os.path.exists(path) else f"{path}: not a regular file or zarr store"
        )
    oiio = oiio_module()
    with captured_native_stderr() as chatter, openable_name(path) as name:
        image_input = oiio.ImageInput.open(name)
    if image_input is None:
        raise ImageFileError(f"{path}: not a readable image ({oiio_error() or chatter.text or 'unknown format'})")
    try:
        spec = image_input.spec()
        format_name = image_input.format_name()
    finally:
        image_input.close()
        oiio_error()
    width, height, channels = spec.width, spec.height, spec.nchannels
    if width <= 0 or height <= 0 or channels <= 0:
        raise ImageFileError(f"{path}: the image has no pixels ({width}x{height})")
    _check_size(path, width, height, limit)
    native = str(spec.format)
    kind = native if native in ("uint8", "uint16", "half", "float", "double", *SIGNED_TYPES) else "float"
    # signed integers are read as stored and returned as signed_to_unit's [0, 1] float32
    dtype = np.dtype(
        "float32"
        if kind in SIGNED_TYPES
        else {"half": "float16", "float": "float32", "double": "float64"}.get(kind, kind)
    )
    if spec.tile_width > 0:
        parallelism = "tiles"
        rows = _multiple(tile, spec.tile_height, height)
        cols = _multiple(tile, spec.tile_width, width)
    elif format_name in SEQUENTIAL_FORMATS:
        parallelism, rows, cols = "none", height, width
    else:
        parallelism = "rows"
        strip = int(spec.getattribute("tiff:RowsPerStrip") or 0) or (16 if format_name == "openexr" else 1)
        rows, cols = _multiple(tile, strip, height), width
    lazy = _RegionReader(path, (height, width, channels), dtype, kind, spec.tile_width > 0)
    chunks = (rows, cols) if channels == 1 else (rows, cols, channels)
    # dask's from_array is unannotated: the checker takes its default, "auto", for chunks' type
    array = da.from_array(
        lazy,
        lock=False,
        asarray=True,
        meta=np.empty((0,) * lazy.ndim, dtype),
        chunks=chunks,  # pyright: ignore[reportArgumentType]
        name=f"read-tiles-{_token(path)}",
    )
    geotiff, nodata = {}, None
    if os.path.splitext(path)[1].lower() in _TIFF:
        geotiff = read_geotiff_tags(path)
        nodata = nodata_as_read(nodata_value(geotiff.get(42113)), native)
    return TileSource(array, parallelism, geotiff, nodata)


def _check_size(path, width, height, limit):
    if width * height > limit:
        raise ImageFileError(f"{path}: {width}x{height} is more than the {limit:,} pixels the tiled reader takes")


def _multiple(wanted: int, unit: int, extent: int) -> int:
    """``wanted`` rounded up to whole ``unit``s, at most the extent."""
    return min(extent, max(1, math.ceil(wanted / unit)) * unit)


def _token(path) -> str:
    from dask.base import tokenize

    stat = os.stat(path)
    return tokenize(os.path.realpath(path), stat.st_mtime_ns, stat.st_size)


#: Most chunks a zarr store read here may have: each is a task (a file and a decode), so more make
#: the task graph, not the pixels, the cost (a lone ``zarr.json`` declaring 4000² float32 in 1 × 1
#: chunks is 16 M of them, and grew past 2.4 GB). 2¹⁸ is a 131072² image in 256² chunks.
MAX_ZARR_CHUNKS = 2**18
#: Largest zarr chunk read here, in bytes (each is decoded whole by one task).
MAX_ZARR_CHUNK_BYTES = 2**30


def _open_zarr(path, tile=DEFAULT_TILE):
    """The store's array as a dask array of tasks that each read a region of whole chunks through
    ``_ZarrRegionReader`` (a corrupt chunk is the file's error, on any worker); absurd chunkings
    refused from the metadata."""
    import dask.array as da

    try:
        import zarr
    except ImportError:
        raise UsageError("reading a zarr store needs zarr: pip install 'normaltools[dask]'") from None
    try:
        array = zarr.open_array(store=path, mode="r")
        shape, chunks, dtype = tuple(array.shape), tuple(array.chunks), np.dtype(array.dtype)
    except Exception as error:  # zarr reports a bad store in its own words
        reason = one_line(error) or type(error).__name__  # some of zarr's errors say nothing
        if isinstance(error, KeyError):  # zarr's metadata parser: the key alone ("('data_type')")
            reason = f"its metadata has no {reason}"
        raise ImageFileError(f"{path}: not a readable zarr array ({reason})") from None
    if len(shape) not in (2, 3):
        raise ImageFileError(f"{path}: a height field is (H, W) or (H, W, C); the zarr array is {shape}")
    if 0 in shape:
        raise ImageFileError(f"{path}: the zarr array has no pixels (shape {shape})")
    count = math.prod(math.ceil(n / c) for n, c in zip(shape, chunks))
    if count > MAX_ZARR_CHUNKS:
        raise ImageFileError(
            f"{path}: {' × '.join(map(str, shape))} in chunks of {' × '.join(map(str, chunks))} is "
            f"{count:,} chunks, more than the {MAX_ZARR_CHUNKS:,} read here; rechunk the store"
        )
    chunk_bytes = math.prod(chunks) * dtype.itemsize
    if chunk_bytes > MAX_ZARR_CHUNK_BYTES:
        raise ImageFileError(
            f"{path}: chunks of {' × '.join(map(str, chunks))} {dtype} are {chunk_bytes:,} bytes "
            f"each, more than the {MAX_ZARR_CHUNK_BYTES:,} read here; rechunk the store"
        )
    regions = tuple(_multiple(tile, c, n) for c, n in zip(chunks[:2], shape[:2])) + tuple(shape[2:])
    # dask's from_array is unannotated: the checker takes its default, "auto", for chunks' type
    return da.from_array(
        _ZarrRegionReader(path, shape, dtype),
        lock=False,
        asarray=True,
        chunks=regions,  # pyright: ignore[reportArgumentType]
        meta=np.empty((0,) * len(shape), dtype),
        name=f"read-zarr-{_token_of_store(path)}",
    )


def _token_of_store(path) -> str:
    from dask.base import tokenize

    stats = [
        (name, os.stat(os.path.join(folder, name)).st_mtime_ns)
        for folder, _, names in os.walk(path)
        for name in names[:64]
    ][:4096]
    return tokenize(os.path.realpath(path), stats)


class _ZarrRegionReader:
    """A zarr store's array-like for ``dask.array.from_array``: ``[rows, cols]`` opens the store
    where the task runs and reads that region; what zarr raises on a chunk it cannot decode
    (a corrupt or truncated file: ``RuntimeError: Zstd decompression error``) becomes an
    ``ImageFileError`` naming the store and the region."""

    def __init__(self, path, shape, dtype):
        self.path, self.shape, self.dtype, self.ndim = path, tuple(shape), np.dtype(dtype), len(shape)

    def __getitem__(self, key):
        import zarr

        key = key if isinstance(key, tuple) else (key,)
        (r0, r1, _), (c0, c1, _) = (k.indices(n) for k, n in zip(key[:2], self.shape[:2]))
        try:
            return np.asarray(zarr.open_array(store=self.path, mode="r")[key], dtype=self.dtype)
        except Exception as error:  # a chunk zarr cannot decode: the store's fault, said in one line
            raise ImageFileError(
                f"{self.path}: cannot read rows {r0}..{r1}, columns {c0}..{c1} of the zarr "
                f"array ({type(error).__name__}: {one_line(error)})"
            ) from None


class _RegionReader:
    """An array-like whose ``[rows, cols]`` opens the file where it runs and reads only that region:
    what ``dask.array.from_array`` pickles into each task (a path and a shape, no pixels)."""

    def __init__(self, path, shape, dtype, kind, tiled):
        self.path, self.dtype, self.kind, self.tiled = path, np.dtype(dtype), kind, tiled
        self.channels = shape[2]
        self.shape = shape[:2] if self.channels == 1 else shape
        self.ndim = len(self.shape)

    def __getitem__(self, key):
        from ..native import captured_native_stderr, oiio_error
        from .images import SIGNED_TYPES, oiio_module, openable_name, signed_to_unit

        key = key if isinstance(key, tuple) else (key,)
        rows, cols = (k.indices(n) for k, n in zip(key[:2], self.shape[:2]))
        (r0, r1, _), (c0, c1, _) = rows, cols
        channels = self.channels
        if r1 <= r0 or c1 <= c0:
            return np.empty((max(0, r1 - r0), max(0, c1 - c0), channels)[: self.ndim], self.dtype)
        oiio = oiio_module()
        config = oiio.ImageSpec()
        config.attribute("oiio:UnassociatedAlpha", 1)
        with captured_native_stderr() as chatter, openable_name(self.path) as name:
            image_input = oiio.ImageInput.open(name, config)
            if image_input is None:
                raise ImageFileError(f"{self.path}: not a readable image ({oiio_error() or chatter.text})")
            try:
                if self.tiled:
                    pixels = image_input.read_tiles(0, 0, c0, c1, r0, r1, 0, 1, 0, channels, self.kind)
                else:
                    pixels = image_input.read_scanlines(0, 0, r0, r1, 0, 0, channels, self.kind)
                error = oiio_error(image_input)
            finally:
                image_input.close()
                oiio_error()
        if pixels is None or error:
            raise ImageFileError(
                f"{self.path}: could not read rows {r0}..{r1}, columns {c0}..{c1} "
                f"({error or chatter.text or 'truncated or corrupt'})"
            )
        pixels = np.asarray(pixels).reshape(r1 - r0, -1, channels)
        if not self.tiled:
            pixels = pixels[:, c0:c1]
        pixels = signed_to_unit(pixels) if self.kind in SIGNED_TYPES else pixels.astype(self.dtype, copy=False)
        return pixels[:, :, 0] if self.ndim == 2 else pixels


# --- writing -------------------------------------------------------------------------------------


def check_tile(tile) -> tuple[int, int]:
    """``tile`` (an int or a (rows, columns) pair) as a pair of positive multiples of 16."""
    pair = (tile, tile) if isinstance(tile, (int, np.integer)) else tuple(tile)
    if len(pair) != 2 or not all(isinstance(t, (int, np.integer)) and t > 0 and t % 16 == 0 for t in pair):
        raise UsageError(f"tile must be a positive multiple of 16 (TIFF tiles are), or two of them; not {tile!r}")
    return int(pair[0]), int(pair[1])


def write_tiled_tiff(
    path, normals, *, tile, client=None, geotiff=None, overwrite=True, ahead=None, sources=None
) -> None:
    """Write the ``(H, W, C)`` dask array ``normals`` as a deflate-compressed tiled TIFF, all or nothing.

    The workers (``client``) compute and encode each tile; the client writes the encoded tiles in
    order, holding at most ``ahead`` rows of tiles (default: enough to keep every worker thread
    busy twice over) in the cluster's memory at once. Without a client, dask's threaded scheduler
    computes one row of tiles at a time (each row reads the rows of tiles around it again for its
    halo: a bounded memory for three reads of the input). ``sources``, the dask array ``normals``
    is computed from, in the same tiles: each of its rows is kept in the cluster until the next
    row of tiles has been asked for, so the halo of a row is never read twice.
    """
    import tifffile

    from .images import read_back
    from .publish import publication

    rows, cols = tile
    height, width, channels = normals.shape
    dtype = np.dtype(normals.dtype)
    normals = normals.rechunk((rows, cols, -1))
    graph, keys, held = _tile_graph(normals, rows, cols, sources)
    last = []
    extratags = [
        (code, dtype_code, count, value, True) for code, (dtype_code, count, value) in sorted((geotiff or {}).items())
    ]

    def encoded():
        # Closed here, not left to the garbage collector: after a failure its cancellations
        # must reach the cluster while the client is still open.
        with contextlib.closing(_in_order(graph, keys, client, ahead, held)) as tiles:
            for data, last_row in tiles:
                if last_row is not None:
                    last.append(last_row)
                yield data

    with publication() as transaction:
        staged = transaction.stage(path, overwrite=overwrite)
        # Through an open file: the staged file's /proc/self/fd name resolves to "#inode (deleted)".
        with open(staged.path, "r+b") as file, contextlib.closing(encoded()) as tiles:
            tifffile.imwrite(
                file,
                data=tiles,
                shape=(height, width, channels),
                dtype=dtype,
                tile=(rows, cols),
                compression="zlib",
                planarconfig="contig",
                photometric="rgb" if channels >= 3 else "minisblack",
                extratags=extratags,
                metadata=None,
            )
        last_row = np.concatenate(last, axis=0) if len(last) == len(keys[0]) else None
        if last_row is None:
            raise ImageFileError(f"{path}: writing failed (the last row of tiles was not written)")
        staged.written_by_name(lambda s: read_back(s, (height, width, channels), dtype, last_row))


def encode_tile(block, rows: int, cols: int, keep_last_row: bool):
    """One tile as tifffile stores it: the block zero-padded to (rows, cols, C), little-endian,
    compressed by tifffile's own deflate codec. Returns (bytes, the block's last row or None)."""
    import tifffile

    block = np.asarray(block)
    if block.shape[:2] != (rows, cols):
        padded = np.zeros((rows, cols, block.shape[2]), block.dtype)
        padded[: block.shape[0], : block.shape[1]] = block
    else:
        padded = block
    data = np.ascontiguousarray(padded, padded.dtype.newbyteorder("<")).tobytes()
    compress = tifffile.TIFF.COMPRESSORS[tifffile.COMPRESSION.ADOBE_DEFLATE]
    return compress(data), (block[-1].copy() if keep_last_row else None)


def _tile_graph(normals, rows, cols, sources):
    """The task graph (a dict, built once) of every encoded tile: (graph, keys of the encoded tiles
    by row of tiles, keys of ``sources`` by row or None). Each row is submitted culled from it, so
    the scheduler receives each task once, under the keys of the dask arrays (which the window of
    ``_in_order`` holds by name)."""
    from dask.base import tokenize

    graph = dict(normals.__dask_graph__())
    count_rows, count_cols = normals.numblocks[:2]
    name = "encode-tile-" + tokenize(normals.name, rows, cols)
    keys = [[(name, i, j) for j in range(count_cols)] for i in range(count_rows)]
    for i in range(count_rows):
        for j in range(count_cols):
            graph[(name, i, j)] = (encode_tile, (normals.name, i, j, 0), rows, cols, i == count_rows - 1)
    held = None
    if sources is not None and sources.numblocks[0] == count_rows:  # rows of the same tiles
        graph.update(sources.__dask_graph__())
        held = _keys_by_row(sources)
    return graph, keys, held


def _keys_by_row(array):
    """The chunk keys of a dask array, one list per row of chunks."""
    import itertools

    counts = array.numblocks
    return [
        [(array.name, i, *rest) for rest in itertools.product(*(range(n) for n in counts[1:]))]
        for i in range(counts[0])
    ]


def _in_order(graph, keys, client, ahead, held=None):
    """(encoded tile, last row or None) of every tile, row-major, computed ``ahead`` tile rows ahead;
    the rows of ``held`` (the inputs' keys) that the next rows' halos read stay in the cluster
    meanwhile (wrap: the first and last rows all along), so no input is read twice."""
    import dask.threaded
    from dask.optimization import cull

    count_rows = len(keys)
    if client is None:  # the threaded scheduler: one row of tiles at a time
        for row in keys:
            yield from dask.threaded.get(cull(graph, row)[0], row)
        return
    if ahead is None:
        threads = sum(client.nthreads().values()) or 1
        ahead = max(2, math.ceil(2 * threads / len(keys[0])))
    pending = collections.deque()
    kept = {}
    submitted = 0
    try:
        while submitted < count_rows or pending:
            while submitted < count_rows and len(pending) < ahead:
                if held is not None:
                    edges = (0, count_rows - 1)
                    for row in {submitted, min(submitted + 1, count_rows - 1), *edges} - kept.keys():
                        kept[row] = client.get(cull(graph, held[row])[0], held[row], sync=False)
                    for row in [row for row in kept if row < submitted - 1 and row not in edges]:
                        del kept[row]
                pending.append(client.get(cull(graph, keys[submitted])[0], keys[submitted], sync=False))
                submitted += 1
            for future in pending.popleft():
                yield future.result()
    finally:  # an error or an early stop: what is still running is of no use
        for futures in pending:
            client.cancel([future for future in futures if not future.done()])


def write_zarr(path, normals, *, tile, client=None, overwrite=True, attributes=None) -> None:
    """Write the ``(H, W, C)`` dask array ``normals`` as a zarr store of (rows, cols, C) chunks:
    each worker writes its own chunks into a hidden folder beside ``path``, published once every
    chunk is there (``publish.staged_folder``)."""
    import dask
    import dask.array as da

    from .publish import staged_folder

    try:
        import zarr
    except ImportError:
        raise UsageError("writing a zarr store needs zarr: pip install 'normaltools[dask]'") from None
    rows, cols = tile
    height, width, channels = normals.shape
    normals = normals.rechunk((rows, cols, -1))
    with staged_folder(path, overwrite=overwrite) as folder:
        array = zarr.create_array(
            store=os.fspath(folder),
            shape=normals.shape,
            chunks=(rows, cols, channels),
            dtype=normals.dtype,
            fill_value=0,
            config={"write_empty_chunks": True},
            attributes=attributes or {},
        )
        stored = da.store(normals, array, lock=False, compute=False)
        # On a failure every chunk write still running must end before the folder is removed,
        # or it would make the folder again (zarr creates the folders it writes into).
        if client is None:
            from concurrent.futures import ThreadPoolExecutor

            pool = ThreadPoolExecutor(runtime.core_count())
            try:
                # dask's __init__ imports compute from dask.base without marking it re-exported
                dask.compute(stored, scheduler="threads", pool=pool)  # pyright: ignore[reportPrivateImportUsage]
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
        else:
            future = client.compute(stored)
            try:
                future.result()
            except BaseException:
                client.cancel(future)
                _wait_until_idle(client, set(stored.__dask_graph__()))
                raise
        expected = math.ceil(height / rows) * math.ceil(width / cols)
        found = sum(len(files) for _, _, files in os.walk(os.path.join(folder, "c")))
        if found != expected:
            raise ImageFileError(f"{path}: writing failed ({found} of {expected} chunks reached the disk)")


def _wait_until_idle(client, keys, *, timeout: float = 60.0) -> None:
    """Wait (up to ``timeout`` seconds) until no worker is running a task of ``keys``."""
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        running = {key for tasks in client.processing().values() for key in tasks}
        if not running & keys:
            return
        time.sleep(0.05)


__all__ = [
    "DEFAULT_TILE",
    "SEQUENTIAL_FORMATS",
    "TileSource",
    "check_tile",
    "encode_tile",
    "is_zarr_store",
    "read_tiles",
    "write_tiled_tiff",
    "write_zarr",
    "MAX_ZARR_CHUNKS",
    "MAX_ZARR_CHUNK_BYTES",
]
