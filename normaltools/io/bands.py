"""Images by bands of rows: read an image a few rows at a time, write one a few rows at a time.

The streaming conversion (``normaltools.stream``) holds only a band of rows and its halo, never the
whole image, so an image larger than memory converts in a bounded amount of it. ``BandReader``
reads rows through OpenImageIO's scanline reads (striped TIFF, PNG, EXR, ...) or tile reads (tiled
TIFF, EXR; a tile row is kept for the next band). ``write_bands`` writes an iterable of bands into
a staged file (``normaltools.io.publish``): PNG through the package's PNG writer
(``normaltools.io.png.PngWriter``, the one ``write_image`` uses, fed a band at a time), other
formats through OpenImageIO's scanline writes, or through tifffile's tiled writer for a TIFF that
carries GeoTIFF tags (this OpenImageIO build neither reads nor writes them).

Sequential formats (PNG, JPEG) have no random access: reading rows before the last ones read makes
OpenImageIO start decoding again from the top. ``BandReader.sequential`` says so; the caller reads
the rows it needs out of order first (wrap needs the last rows for the first band), at the cost
of one extra decoding pass.

GeoTIFF: the georeferencing tags (ModelPixelScale, ModelTiepoint, ModelTransformation, the GeoKey
directory and its parameters, GDAL's metadata and nodata) are read with tifffile; ``nodata`` is
the GDAL_NODATA value as a float, or None.
"""

from __future__ import annotations

import contextlib
import math
import os

import numpy as np

from ..errors import ImageFileError, InvalidDataError
from ..native import captured_native_stderr, oiio_error
from .images import (
    DEFAULT_ATTRIBUTES,
    OIIO_TYPES,
    SIGNED_TYPES,
    check_output_path,
    oiio_module,
    openable_name,
    read_back,
    reads_back_exactly,
    signed_to_unit,
)
from .png import PngWriter, own_png_level
from .publish import publication

#: Pixels the streaming reader accepts (its own bound, not ``max_image_pixels()``, since it never
#: holds the image): 2^36, a 262144² heightfield. One band of rows must still fit in memory.
MAX_STREAM_PIXELS = 2**36

#: TIFF tags that georeference an image, by code: ModelPixelScale, ModelTiepoint,
#: ModelTransformation, GeoKeyDirectory, GeoDoubleParams, GeoAsciiParams, GDAL_METADATA,
#: GDAL_NODATA.
GEOTIFF_TAGS = {
    33550: "ModelPixelScaleTag",
    33922: "ModelTiepointTag",
    34264: "ModelTransformationTag",
    34735: "GeoKeyDirectoryTag",
    34736: "GeoDoubleParamsTag",
    34737: "GeoAsciiParamsTag",
    42112: "GDAL_METADATA",
    42113: "GDAL_NODATA",
}

_TIFF = (".tif", ".tiff")


class BandReader:
    """Rows of an image file, a band at a time.

    Parameters
    ----------
    path : str or os.PathLike
    max_pixels : int, optional
        Refuse an image of more pixels (default ``MAX_STREAM_PIXELS``).

    Attributes
    ----------
    width, height, channels : int
    dtype : numpy.dtype
        What ``read_rows`` returns (the file's type when it is uint8, uint16, float16, float32 or
        float64, else float32).
    sequential : bool
        Reading rows before the last ones read decodes the file again from the top (PNG, JPEG, …).
    geotiff : dict
        GeoTIFF tags by code (``GEOTIFF_TAGS``), for ``write_bands(..., geotiff=...)``; empty if none.
    nodata : float or None
        GDAL_NODATA, the value of missing heights.
    """

    def __init__(self, path, *, max_pixels=None):
        oiio = oiio_module()
        path = os.fsdecode(os.fspath(path))
        self.path = path
        if not os.path.isfile(path):
            raise ImageFileError(
                f"{path}: file not found" if not os.path.exists(path) else f"{path}: not a regular file"
            )
        limit = MAX_STREAM_PIXELS if max_pixels is None else int(max_pixels)
        config = oiio.ImageSpec()
        config.attribute("oiio:UnassociatedAlpha", 1)
        # A name that is not UTF-8 is read through a descriptor held as long as the reader (a
        # sequential format reopens it to decode again from the top).
        self._name = contextlib.ExitStack()
        name = self._name.enter_context(openable_name(path))
        with captured_native_stderr() as chatter:
            self._input = oiio.ImageInput.open(name, config)
        if self._input is None:
            self._name.close()
            raise ImageFileError(f"{path}: not a readable image ({oiio_error() or chatter.text or 'unknown format'})")
        spec = self._input.spec()
        self.width, self.height, self.channels = spec.width, spec.height, spec.nchannels
        if self.width <= 0 or self.height <= 0 or self.channels <= 0:
            self.close()
            raise InvalidDataError(f"{path}: the image has no pixels ({spec.width}x{spec.height})")
        if self.width * self.height > limit:
            self.close()
            raise ImageFileError(
                f"{path}: {self.width}x{self.height} is more than the {limit:,} pixels the streaming reader takes"
            )
        native = str(spec.format)
        self._format = native if native in (*OIIO_TYPES.values(), "double", *SIGNED_TYPES) else "float"
        self._signed = native in SIGNED_TYPES  # read as stored, returned as signed_to_unit's [0, 1]
        self.dtype = np.dtype(
            "float32"
            if self._signed
            else {"half": "float16", "float": "float32", "double": "float64"}.get(self._format, self._format)
        )
        self._tile_height = spec.tile_height if spec.tile_width > 0 else 0
        self._tiles = None  # (first row, rows) of the last tile row read
        self.sequential = self._input.format_name() in ("png", "jpeg", "gif", "pnm", "targa", "hdr")
        self.geotiff, self.nodata = ({}, None)
        if os.path.splitext(path)[1].lower() in _TIFF:
            self.geotiff = read_geotiff_tags(path)
            self.nodata = nodata_as_read(nodata_value(self.geotiff.get(42113)), native)

    def read_rows(self, begin: int, end: int) -> np.ndarray:
        """Rows ``begin`` to ``end`` (exclusive) as an ``(end − begin, W, C)`` array."""
        if not 0 <= begin < end <= self.height:
            raise ValueError(f"rows {begin}..{end} outside 0..{self.height}")
        if self._tile_height:
            return self._read_tiled(begin, end)
        assert self._input is not None, "read after close"
        with captured_native_stderr() as chatter:
            pixels = self._input.read_scanlines(0, 0, begin, end, 0, 0, self.channels, self._format)
        return self._checked(pixels, end - begin, chatter)

    def _read_tiled(self, begin, end):
        assert self._input is not None, "read after close"
        parts = []
        row = begin
        while row < end:
            if self._tiles is None or not self._tiles[0] <= row < self._tiles[0] + len(self._tiles[1]):
                first = row - row % self._tile_height
                last = min(self.height, first + self._tile_height)
                with captured_native_stderr() as chatter:
                    pixels = self._input.read_tiles(
                        0, 0, 0, self.width, first, last, 0, 1, 0, self.channels, self._format
                    )
                self._tiles = (first, self._checked(pixels, last - first, chatter))
            first, block = self._tiles
            stop = min(end, first + len(block))
            parts.append(block[row - first : stop - first])
            row = stop
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def _checked(self, pixels, rows, chatter):
        error = oiio_error(self._input)
        if pixels is None or error:
            detail = error or chatter.text or "truncated or corrupt"
            raise ImageFileError(f"{self.path}: could not read the pixels ({detail})")
        pixels = np.asarray(pixels)
        if pixels.ndim == 2:
            pixels = pixels[:, :, np.newaxis]
        if pixels.ndim == 4:
            pixels = pixels[0]
        pixels = pixels.reshape(rows, self.width, self.channels)
        return signed_to_unit(pixels) if self._signed else pixels

    def close(self):
        if self._input is not None:
            self._input.close()
            oiio_error()
            self._input = None
        self._name.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def image_size(path):
    """The size of an image from its file's header.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    (int, int) or None
        (width, height), or None if the file cannot be opened.
    """
    try:
        with BandReader(path, max_pixels=2**62) as reader:
            return reader.width, reader.height
    except Exception:  # the whole-image reader reports the problem in its own words
        return None


def read_geotiff_tags(path) -> dict:
    """GeoTIFF tags (``GEOTIFF_TAGS``) of a TIFF file.

    tifffile's own log lines (a GDAL_NODATA that is no number: "parsing GDAL_NODATA tag raised
    ValueError") stay off the terminal; such a nodata is ignored (``nodata_value``).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    dict
        Tag code → (dtype code, count, value); empty for a file without them.
    """
    import logging

    quiet = logging.getLogger("tifffile")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)
    try:
        return _geotiff_tags(path)
    finally:
        quiet.setLevel(level)


def _geotiff_tags(path) -> dict:
    try:
        import tifffile

        with tifffile.TiffFile(path) as tiff:
            # the first page is a TiffPage, never a TiffFrame (typed as either)
            tags = tiff.pages[0].tags  # pyright: ignore[reportAttributeAccessIssue]
            found = {}
            for code in GEOTIFF_TAGS:
                tag = tags.get(code)
                if tag is not None:
                    found[code] = (tag.dtype, tag.count, tag.value)
            return found
    except Exception:  # not a TIFF tifffile can parse: no georeferencing to keep
        return {}


#: OpenImageIO's signed integer types → NumPy's (the readers map them with ``signed_to_unit``).
_SIGNED_DTYPES = {"int8": np.int8, "int16": np.int16, "int": np.int32}


def nodata_as_read(nodata, native: str):
    """GDAL's nodata (a stored value) as the readers return it from a file of ``native`` type:
    the stored value itself, except for signed integers, which the readers map to [0, 1]
    (``images.signed_to_unit``: an int16 DEM's nodata −9999 is ``float32(22769 / 65535)``); a
    nodata the type cannot hold matches no texel (None)."""
    if nodata is None or native not in _SIGNED_DTYPES:
        return nodata
    info = np.iinfo(_SIGNED_DTYPES[native])
    if nodata != math.floor(nodata) or not info.min <= nodata <= info.max:
        return None
    return float(signed_to_unit(np.array([nodata]).astype(_SIGNED_DTYPES[native]))[0])


def nodata_value(entry):
    """The finite nodata value of a GDAL_NODATA TIFF tag (42113) entry, else None (no tag, not
    a number, or NaN, which is non-finite already)."""
    if entry is None:
        return None
    try:
        value = float(str(entry[2]).strip().strip("\x00"))
    except ValueError:
        return None
    return value if math.isfinite(value) else None  # nan nodata is already non-finite


def write_bands(
    path,
    bands,
    *,
    width: int,
    height: int,
    channels: int,
    dtype,
    inputs=(),
    geotiff=None,
    attributes=None,
    overwrite=True,
) -> None:
    """Write ``bands`` (an iterable of ``(rows, width, channels)`` arrays, top to bottom) as one
    image, all or nothing: staged in ``path``'s folder, verified (the size on disk; for files
    written by a library, the header and the last row read back) and published once the last row
    is written (``normaltools.io.publish``; ``overwrite`` as for ``write_image``). ``geotiff``
    (tags from ``BandReader.geotiff``) is kept in TIFF outputs, ignored by formats that cannot
    hold it. ``attributes`` override the writer's settings, as in ``write_image`` (a PNG is
    written by OpenImageIO only when they ask for what the package's PNG writer does not do).
    """
    dtype = np.dtype(dtype)
    path = check_output_path(path, inputs=inputs, dtype=dtype)
    extension = path.suffix.lower()
    level = own_png_level({**DEFAULT_ATTRIBUTES[".png"], **(attributes or {})}) if extension == ".png" else None
    with publication() as transaction:
        staged = transaction.stage(path, overwrite=overwrite)
        if level is not None:
            _write_png_bands(staged, bands, width, height, channels, dtype, level)
            return
        if geotiff and extension in _TIFF:
            last_row = _write_tiff_bands(staged.path, bands, width, height, channels, dtype, geotiff)
        else:
            last_row = _write_oiio_bands(staged, bands, width, height, channels, dtype, extension, attributes)
        lossless = reads_back_exactly(extension, attributes)
        staged.written_by_name(lambda s: read_back(s, (height, width, channels), dtype, last_row if lossless else None))


def _write_png_bands(staged, bands, width, height, channels, dtype, level):
    """The package's PNG writer, fed band by band; every byte goes through ``staged.write``
    (counted and size-checked on publication, a full disk raises), so nothing is read back."""
    writer = PngWriter(width, height, channels, dtype, level=level)
    for band in bands:
        for data in writer.write(band):
            staged.write(data)
    if not writer.complete:
        raise ImageFileError(f"{staged.target}: writing failed ({writer.rows_written} of {height} rows)")


def _write_oiio_bands(staged, bands, width, height, channels, dtype, extension, attributes):
    """Scanline writes through OpenImageIO into the staged file; returns the last row written."""
    path = staged.target
    oiio = oiio_module()
    spec = oiio.ImageSpec(width, height, channels, OIIO_TYPES[dtype.name])
    spec.attribute("oiio:ColorSpace", "Raw")
    spec.attribute("oiio:UnassociatedAlpha", 1)
    for key, value in {**DEFAULT_ATTRIBUTES.get(extension, {}), **(attributes or {})}.items():
        spec.attribute(key, value)
    last_row = None
    # Each native call is captured on its own: the bands come from a reading thread whose reads
    # take the same capture, so it must not be held while waiting for the next band.
    with captured_native_stderr():
        output = oiio.ImageOutput.create(f"output{extension}")  # the extension picks the plugin
        if output is None:
            raise ImageFileError(f"{path}: no writer for this format ({oiio_error()})")
        ok = output.open(staged.path, spec)
    row = 0
    error = ""
    try:
        for band in bands:
            if not ok:
                break
            band = np.ascontiguousarray(band)
            with captured_native_stderr():
                ok = output.write_scanlines(row, row + len(band), 0, band)
            row += len(band)
            last_row = band[-1].copy() if len(band) else last_row
    finally:
        with captured_native_stderr():
            error = oiio_error(output)
            ok = output.close() and ok
    if not ok or row != height:
        reason = staged.reason(error or oiio_error()) if error or not ok else f"{row} of {height} rows"
        raise ImageFileError(f"{path}: writing failed ({reason})")
    return last_row


def _write_tiff_bands(temporary, bands, width, height, channels, dtype, geotiff):
    """A tiled, deflate-compressed TIFF with the GeoTIFF tags, through tifffile; returns the last
    row written (for the read-back)."""
    import tifffile

    last = []

    tile = 16  # tile rows; bands are cut into rows of tiles of 16 × TILE_WIDTH
    tile_width = 256

    def tiles():
        pending = np.empty((0, width, channels), dtype)
        for band in bands:
            if len(band):
                last[:] = [np.array(band[-1])]
            pending = np.concatenate([pending, band]) if len(pending) else np.asarray(band)
            while len(pending) >= tile:
                yield from _row_of_tiles(pending[:tile])
                pending = pending[tile:]
        if len(pending):
            yield from _row_of_tiles(pending)

    def _row_of_tiles(rows):
        for x in range(0, width, tile_width):
            yield rows[:, x : x + tile_width]

    extratags = [(code, dtype_code, count, value, True) for code, (dtype_code, count, value) in sorted(geotiff.items())]
    # Through an open file: tifffile resolves a name, and the staged file's /proc/self/fd name
    # resolves to "#inode (deleted)", a new file beside it.
    with open(temporary, "r+b") as file:
        tifffile.imwrite(
            file,
            data=tiles(),
            shape=(height, width, channels),
            dtype=dtype,
            tile=(tile, tile_width),
            compression="zlib",
            photometric="rgb" if channels >= 3 else "minisblack",
            extratags=extratags,
            metadata=None,
        )
    return last[0] if last else None


__all__ = [
    "BandReader",
    "GEOTIFF_TAGS",
    "MAX_STREAM_PIXELS",
    "image_size",
    "read_geotiff_tags",
    "write_bands",
    "nodata_value",
    "nodata_as_read",
]
