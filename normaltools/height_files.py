"""Height map files → normal map files: one file converted whole, by bands of rows, or by tiles.

``convert_height_file`` is what ``normaltools height2normal`` does with each file, and it owns the
choice of how (``conversion_mode``):

- **tiles** (``normaltools.dask.convert_tiled``): a zarr store in or out, or a TIFF output when
  the work goes to a dask cluster (``distributed``); each task reads, computes and encodes its
  own tile;
- **bands** (``normaltools.stream.stream_height_to_normal_map``): when asked, for GeoTIFFs (a
  TIFF output keeps their georeferencing; nodata counts as non-finite), and for images of more
  pixels than ``STREAM_ABOVE_PIXELS`` or than the whole-image reader takes in the memory
  available, unless a pixel limit was set (``max_pixels``, ``$NORMALTOOLS_MAX_PIXELS``): larger
  images are then refused from their header, not streamed;
- **whole** otherwise, and always for the global spectral filter.

The three give bit-identical maps. GPU textures (.dds, .ktx2) are written from
``height_to_normal``'s float normals by the texture writer, not here.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import NamedTuple

from .errors import ImageFileError, NormaltoolsError, UsageError
from .height import HeightOptions
from .height_filters import height_filter
from .native import one_line

__all__ = [
    "STREAM_ABOVE_PIXELS",
    "CONVERSION_MODES",
    "TEXTURE_EXTENSIONS",
    "HeightFileConversion",
    "conversion_mode",
    "converts_by_tiles",
    "convert_height_file",
    "file_errors",
    "KIND_SAMPLE_ROWS",
    "KIND_SAMPLE_COLUMNS",
]

#: Images of more pixels than this stream by bands unless a pixel limit is given (8192²: the
#: whole-image path's peak memory passes ≈ 0.5 GB there).
STREAM_ABOVE_PIXELS = 8192 * 8192

#: How ``convert_height_file`` converts a file.
CONVERSION_MODES = {
    "whole": "read the image, convert it, write the map",
    "bands": "by bands of rows, never holding the image (normaltools.stream)",
    "tiles": "by tiles, each read, computed and encoded by a task (normaltools.dask)",
}

#: Extensions of GPU texture outputs, which ``convert_height_file`` leaves to the texture writer.
TEXTURE_EXTENSIONS = (".dds", ".ktx2")


class HeightFileConversion(NamedTuple):
    """What ``convert_height_file`` did."""

    shape: tuple  #: (H, W, C) of the written map
    mode: str  #: "whole", "bands" or "tiles" (``CONVERSION_MODES``)


def conversion_mode(
    source,
    target,
    *,
    filter: str = "sobel3",
    stream: bool = False,
    max_pixels=None,
    distributed: bool = False,
    tiles: bool = True,
) -> str:
    """How ``convert_height_file`` converts ``source`` into ``target``: "tiles", "bands" or
    "whole" (the rules are the module docstring's).

    Parameters
    ----------
    stream : bool
        Ask for bands of rows (a local filter's; the spectral filter converts whole).
    max_pixels : int, optional
        A pixel limit: an image above it is refused, not streamed.
    distributed : bool
        The work goes to a dask cluster: a TIFF output then goes by tiles too.
    tiles : bool
        False: never by tiles (the files of a batch each convert in one task).

    Returns
    -------
    {"tiles", "bands", "whole"}
    """
    if height_filter(filter).is_global:
        return "whole"
    if tiles and converts_by_tiles(source, target, filter=filter, distributed=distributed):
        return "tiles"
    return "bands" if stream or _large_or_georeferenced(source, max_pixels) else "whole"


def converts_by_tiles(source, target, *, filter: str = "sobel3", distributed: bool = False) -> bool:
    """Whether ``conversion_mode`` says "tiles": a local filter, not a GPU texture, and a zarr
    store in or out or (``distributed``) a TIFF output. Reads no image.

    Parameters
    ----------
    source, target : str or os.PathLike
        The height file and the output.
    filter : str
        One of ``FILTERS``.
    distributed : bool
        The work goes to a dask cluster.

    Returns
    -------
    bool
    """
    from .io.tiles import is_zarr_store

    suffix = Path(target).suffix.lower()
    if height_filter(filter).is_global or suffix in TEXTURE_EXTENSIONS:
        return False
    return is_zarr_store(source) or suffix == ".zarr" or (distributed and suffix in (".tif", ".tiff"))


def _large_or_georeferenced(source, max_pixels) -> bool:
    from .io import images, max_image_pixels
    from .io.bands import image_size, read_geotiff_tags

    if Path(source).suffix.lower() in (".tif", ".tiff") and read_geotiff_tags(source):
        return True
    if max_pixels is not None or os.environ.get(images.MAX_PIXELS_VARIABLE) or images.MAX_PIXELS is not None:
        return False
    size = image_size(source)
    return size is not None and size[0] * size[1] > min(STREAM_ABOVE_PIXELS, max_image_pixels())


def convert_height_file(
    source,
    target,
    *,
    options: HeightOptions | None = None,
    encoding: str = "rgb",
    bits=8,
    blue_channel: bool = True,
    mode: str | None = None,
    stream: bool = False,
    client=None,
    max_pixels=None,
    attributes=None,
    overwrite: bool = False,
    strict: bool = False,
    backend: str | None = None,
) -> HeightFileConversion:
    """Convert the height map file ``source`` into the normal map file ``target``.

    Parameters
    ----------
    source, target : path
        A file ``read_image`` reads (or a zarr store); an image file ``write_image`` writes for
        ``bits`` (or a zarr store). Not a GPU texture (.dds, .ktx2): see the module docstring.
    options : HeightOptions, optional
        Strength, filter, border, y, channel, invert_height, replace_nonfinite (default
        ``HeightOptions()``).
    encoding : str
        As ``height_to_normal_map``.
    bits : {8, 16, "half", "float"}
    blue_channel : bool
        Write two-channel encodings (xy, oct) as R, G with B = 0 (default, as the command does).
    mode : {"whole", "bands", "tiles"}, optional
        Default: ``conversion_mode(source, target, stream=stream, max_pixels=max_pixels,
        distributed=client is not None)``.
    client : distributed.Client, optional
        Where the tiles are computed (default: this process's threads).
    max_pixels : int, optional
        Refuse larger images.
    attributes : dict, optional
        Writer settings (``{"png:compressionLevel": 1}``); whole and bands only.
    overwrite : bool
        Replace an existing ``target``; without it a file of that name, even one that appears
        meanwhile, is kept and the conversion fails.
    strict : bool
        An image that looks like a colour picture or a normal map (``kinds.check_kind``: of the
        whole image, of its top ``KIND_SAMPLE_ROWS`` rows by bands, of its top-left
        ``KIND_SAMPLE_ROWS`` × ``KIND_SAMPLE_COLUMNS`` texels by tiles) is an error, not a warning.

    Returns
    -------
    HeightFileConversion
        The written map's shape and the mode used.

    Notes
    -----
    Errors name ``source``; what the system refuses (memory, a file operation) is an
    ``ImageFileError``.
    """
    options = HeightOptions() if options is None else options
    if not isinstance(options, HeightOptions):
        raise UsageError(f"options must be a HeightOptions, not {type(options).__name__}")
    if Path(target).suffix.lower() in TEXTURE_EXTENSIONS:
        if mode == "bands" or stream:
            from .stream import check_stream_target

            check_stream_target(target)  # says why a texture cannot stream
        raise UsageError(
            f"{target}: GPU textures are written from height_to_normal's normals by the texture "
            "writer, not by convert_height_file"
        )
    if mode is None:
        mode = conversion_mode(
            source, target, filter=options.filter, stream=stream, max_pixels=max_pixels, distributed=client is not None
        )
    if mode not in CONVERSION_MODES:
        raise UsageError(f"mode must be one of {', '.join(CONVERSION_MODES)}, not {mode!r}")
    convert = {"whole": _convert_whole, "bands": _convert_bands, "tiles": _convert_tiles}[mode]
    with file_errors(source):
        shape = convert(
            source,
            target,
            options=options,
            encoding=encoding,
            bits=bits,
            blue_channel=blue_channel,
            client=client,
            max_pixels=max_pixels,
            attributes=attributes,
            overwrite=overwrite,
            strict=strict,
            backend=backend,
        )
    return HeightFileConversion(tuple(shape), mode)


@contextlib.contextmanager
def _named(source, *, unless=()):
    """Errors of the computation get ``source``'s name in front (unless they start with one of
    ``unless``: they name their file already)."""
    try:
        yield
    except NormaltoolsError as error:
        message = str(error)
        named = bool(unless) and message.startswith(tuple(str(path) for path in unless))
        raise type(error)(message if named else f"{source}: {message}") from None


@contextlib.contextmanager
def file_errors(source):
    """What the system refuses while ``source`` converts (memory, a file operation) becomes an
    ``ImageFileError`` naming it; the library's own errors pass as they are.

    Parameters
    ----------
    source : str or os.PathLike
        The file named in the message.

    Yields
    ------
    None
    """
    try:
        yield
    except NormaltoolsError:
        raise
    except MemoryError:
        raise ImageFileError(
            f"{source}: not enough memory to convert it (try --max-pixels to refuse such sizes up front)"
        ) from None
    except OSError as error:
        raise ImageFileError(f"{source}: {one_line(error.strerror or error)}") from None


def _convert_whole(
    source,
    target,
    *,
    options,
    encoding,
    bits,
    blue_channel,
    max_pixels,
    attributes,
    overwrite,
    backend,
    client,
    strict=False,
):
    import numpy as np

    from .codec import STORAGE
    from .height import height_to_normal_map
    from .io import check_output_path, read_image, write_image
    from .kinds import check_kind

    check_output_path(target, inputs=[source], dtype=STORAGE[bits][0], overwrite=overwrite)
    image = read_image(source, max_pixels=max_pixels)
    check_kind(image, "height", name=source, strict=strict)
    with _named(source):
        encoded = height_to_normal_map(image, encoding=encoding, bits=bits, backend=backend, **options.keywords())
    if blue_channel and encoded.shape[2] == 2:  # two-channel encodings go in R and G, B = 0
        encoded = np.concatenate([encoded, np.zeros_like(encoded[:, :, :1])], axis=2)
    write_image(target, encoded, inputs=[source], attributes=attributes, overwrite=overwrite)
    return encoded.shape


#: Rows a streamed conversion reads first to tell the image's kind (``kinds.check_kind``).
KIND_SAMPLE_ROWS = 256
#: Columns of those rows a tiled conversion reads (its first tiles: a wide store is not read
#: across its whole width just to tell its kind).
KIND_SAMPLE_COLUMNS = 1024


def _convert_bands(
    source,
    target,
    *,
    options,
    encoding,
    bits,
    blue_channel,
    max_pixels,
    attributes,
    overwrite,
    backend,
    client,
    strict=False,
):
    from .codec import STORAGE
    from .io import check_output_path
    from .io.bands import BandReader
    from .kinds import check_kind
    from .stream import check_stream_target, stream_height_to_normal_map

    check_stream_target(target)
    check_output_path(target, inputs=[source], dtype=STORAGE[bits][0], overwrite=overwrite)
    with BandReader(source, max_pixels=max_pixels) as reader:  # the kind, from the top rows
        top = reader.read_rows(0, min(reader.height, KIND_SAMPLE_ROWS))
    check_kind(top, "height", name=source, strict=strict)
    with _named(source, unless=(source,)):
        return stream_height_to_normal_map(
            source,
            target,
            encoding=encoding,
            bits=bits,
            blue_channel=blue_channel,
            max_pixels=max_pixels,
            backend=backend,
            attributes=attributes,
            overwrite=overwrite,
            **options.keywords(),
        )


def _convert_tiles(
    source,
    target,
    *,
    options,
    encoding,
    bits,
    blue_channel,
    max_pixels,
    attributes,
    overwrite,
    backend,
    client,
    strict=False,
):
    try:
        from .dask import convert_tiled
    except ImportError as error:  # the [dask] extra, named in the message
        raise UsageError(f"{source}: converting by tiles {error.msg.removeprefix('normaltools.dask ')}") from None
    from .io.tiles import read_tiles
    from .kinds import check_kind

    try:
        with _named(source, unless=(source, target)):
            # the kind, from the top-left tiles only, read here (not on the workers) before any task
            heights = read_tiles(source, max_pixels=max_pixels).array
            top_left = heights[:KIND_SAMPLE_ROWS, :KIND_SAMPLE_COLUMNS].compute(scheduler="synchronous")
            check_kind(top_left, "height", name=source, strict=strict)
            return convert_tiled(
                source,
                target,
                client=client,
                encoding=encoding,
                bits=bits,
                blue_channel=blue_channel,
                max_pixels=max_pixels,
                backend=backend,
                overwrite=overwrite,
                **options.keywords(),
            )
    except MemoryError:
        raise ImageFileError(f"{source}: not enough memory for a tile (give the workers more memory)") from None
