"""Image files through OpenImageIO (PNGs written by the package's own encoder): pixels in, pixels
out, no colour conversion.

Pixel data is linear: nothing is converted for sRGB or gamma on the way in or out, and PNGs are
written with no ``sRGB``/``gAMA`` chunk that would invite a viewer or engine to convert them (by
the package's own PNG writer, ``normaltools.io.png``, or by OpenImageIO with its ``Raw`` colour
space when the attributes ask for what only OpenImageIO writes). Alpha is data too: it is read
and written unassociated, so colour channels are never multiplied or divided by it. Arrays are
``(H, W, C)``, channels last, row 0 = the top of the file.

Reading treats the file as untrusted: its size is checked from the header against ``max_pixels``
before any pixel is decoded, OpenImageIO's messages never raise, native libraries' own stderr
lines are folded into the error, and names that are not UTF-8 are read (docs/untrusted.md).

Every write is all or nothing (``normaltools.io.publish``): the pixels go to a temporary file in
the target folder, which is verified (every write's result and the size on disk; for files that
OpenImageIO writes by name, also the header and last scanline read back) and only then published,
so a failure never leaves a partial file or replaces a good one; an output that is one of the
inputs is refused before anything is computed.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

from ..errors import ImageFileError, InvalidDataError, UsageError
from ..native import captured_native_stderr, oiio_error, one_line
from . import png
from .files import check_input_file
from .publish import publication

__all__ = [
    "WRITABLE_DTYPES",
    "READABLE_EXTENSIONS",
    "DEFAULT_ATTRIBUTES",
    "read_image",
    "MAX_PIXELS",
    "MAX_PIXELS_VARIABLE",
    "WHOLE_IMAGE_BYTES_PER_PIXEL",
    "max_image_pixels",
    "available_memory",
    "check_output_path",
    "atomic_output",
    "write_image",
    "stage_image",
    "JPEG_QUALITY",
    "reads_back_exactly",
    "read_back",
    "same_file",
    "OIIO_TYPES",
    "SIGNED_TYPES",
    "signed_to_unit",
    "oiio_module",
    "openable_name",
]

#: What each extension can store, by NumPy dtype (first = the natural choice).
WRITABLE_DTYPES = {
    ".png": ("uint8", "uint16"),
    ".tif": ("uint8", "uint16", "float32"),
    ".tiff": ("uint8", "uint16", "float32"),
    ".exr": ("float16", "float32"),
    ".tga": ("uint8",),
    ".ppm": ("uint8", "uint16"),
    ".pgm": ("uint8", "uint16"),
    ".pnm": ("uint8", "uint16"),
    ".jpg": ("uint8",),
    ".jpeg": ("uint8",),
    ".hdr": ("float32",),
}

#: Extensions read through OpenImageIO (any format it knows is tried; these are the tested ones).
READABLE_EXTENSIONS = (
    ".png",
    ".tif",
    ".tiff",
    ".exr",
    ".tga",
    ".jpg",
    ".jpeg",
    ".hdr",
    ".dds",
    ".pnm",
    ".ppm",
    ".pgm",
)

#: Writer settings per extension, before the caller's attributes. PNG: zlib level 4 with the Paeth
#: filter on every row, what the package's writer (``normaltools.io.png``) does; OpenImageIO takes
#: the same settings when it writes a PNG (attributes the package's writer does not follow).
DEFAULT_ATTRIBUTES = {".png": {"png:compressionLevel": png.DEFAULT_LEVEL, "png:filter": png.PNG_FILTER_PAETH}}

#: NumPy dtype name → OpenImageIO pixel type, for the dtypes the writers take.
OIIO_TYPES = {"uint8": "uint8", "uint16": "uint16", "float16": "half", "float32": "float"}
#: OpenImageIO's signed integer pixel types, read as stored and then mapped to [0, 1] by
#: ``signed_to_unit`` (OpenImageIO's own float conversion gives x / max, in [−1, 1]).
SIGNED_TYPES = ("int8", "int16", "int")


def signed_to_unit(pixels) -> np.ndarray:
    """Signed integer pixels → float32 in [0, 1], the type's minimum at 0 and its maximum at 1:
    ``(x − min) / (max − min)`` (int16: ``(x + 32768) / 65535``), the dtype policy of
    ``normaltools.unit_heights`` for signed arrays, so a file reads as its array would convert."""
    from ..height import unit_heights

    return unit_heights(pixels)


def oiio_module():
    """The OpenImageIO module, imported on first use (``import normaltools.io`` stays fast)."""
    import OpenImageIO

    return OpenImageIO


def read_image(path, *, max_pixels=None) -> np.ndarray:
    """Read the first subimage of an image file.

    Parameters
    ----------
    path : str or os.PathLike
        Any format OpenImageIO reads (PNG, TIFF, EXR, TGA, JPEG, HDR, DDS, PNM, ...). Names that
        are not UTF-8 (bytes, or the surrogate-escaped ``str`` Python makes of them) are read too.
    max_pixels : int, optional
        Refuse, from the header and before any pixel is allocated, an image of more pixels than
        this (an image of more than 4 channels counts once per 4 channels). Default:
        ``max_image_pixels()`` ($NORMALTOOLS_MAX_PIXELS, else ``MAX_PIXELS``, else what the
        whole-image conversion can hold in the memory available). A streaming reader of tiles
        passes its own bound.

    Returns
    -------
    pixels : (H, W, C) ndarray
        In the file's own type when it is uint8, uint16, float16, float32 or float64; signed
        integers (int8, int16, int32) as float32 in [0, 1] from the type's minimum to its maximum
        (``signed_to_unit``: int16 ``(x + 32768) / 65535``), other integer types as float32
        ``x / max`` in [0, 1]; channels last, row 0 is the top row.

    Raises
    ------
    ImageFileError
        The file is missing, unreadable, not an image, truncated or larger than ``max_pixels``.
    InvalidDataError
        The image has no pixels.
    """
    oiio = oiio_module()
    path = check_input_file(path, what="image file")  # a FIFO or a device would block or never end
    limit = max_image_pixels() if max_pixels is None else int(max_pixels)
    if limit <= 0:
        raise UsageError(f"max_pixels must be a positive number of pixels, not {max_pixels!r}")
    # Alpha is data here (a height, an opaque normal map's fourth channel): ask for it as
    # stored, not premultiplied into the colour channels.
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    with openable_name(path) as name:
        chatter = None
        try:
            with captured_native_stderr() as chatter:
                image_input = oiio.ImageInput.open(name, config)
                if image_input is None:
                    message = _named(oiio_error(), name, path) or "unknown format"
                    raise ImageFileError(f"{path}: not a readable image ({message})")
                try:
                    pixels = _read_pixels(image_input, path, limit, explicit=max_pixels is not None)
                finally:
                    image_input.close()
                    oiio_error()  # drain, so OpenImageIO does not print a pending message at exit
        except ImageFileError as error:
            raise _with_chatter(error, _named(chatter.text, name, path) if chatter else "") from None
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, np.newaxis]
    if pixels.ndim == 4:  # volume images: the first slice
        pixels = pixels[0]
    return pixels


def _read_pixels(image_input, path, limit, *, explicit):
    spec = image_input.spec()
    if spec.width <= 0 or spec.height <= 0 or spec.nchannels <= 0:
        raise InvalidDataError(f"{path}: the image has no pixels ({spec.width}x{spec.height})")
    count = spec.width * spec.height * max(spec.depth, 1)
    # The per-pixel budget is for up to 4 channels; an image of more counts once per 4 of them.
    weight = -(-spec.nchannels // 4)
    if count * weight > limit:
        size = f"{spec.width}x{spec.height}" + (f"x{spec.depth}" if spec.depth > 1 else "")
        counted = f" of {spec.nchannels} channels counts as {count * weight:,}" if weight > 1 else ""
        raise ImageFileError(
            f"{path}: {size} is {count:,} pixels{counted}, more than the {limit:,} this whole-image "
            f"reader takes ({_limit_origin(explicit)}); raise the limit with --max-pixels N or "
            f"${MAX_PIXELS_VARIABLE}=N if the memory is there"
        )
    native = str(spec.format)
    requested = native if native in (*OIIO_TYPES.values(), "double", *SIGNED_TYPES) else "float"  # float64 stays
    try:
        pixels = image_input.read_image(0, 0, 0, spec.nchannels, requested)
    except MemoryError:
        raise ImageFileError(f"{path}: not enough memory to read {count:,} pixels") from None
    error = oiio_error(image_input)
    if pixels is None or error:
        raise ImageFileError(f"{path}: could not read the pixels ({error or 'truncated or corrupt'})")
    return signed_to_unit(pixels) if native in SIGNED_TYPES else pixels


@contextlib.contextmanager
def openable_name(path: str):
    """A name OpenImageIO can open for ``path``. OpenImageIO's Python API takes only UTF-8
    ``str``; a name that is not UTF-8 is opened here with ``os.open`` and handed over as
    ``/proc/self/fd/N`` (Linux), which OpenImageIO opens like any file, finding the format from
    the content since that name has no extension."""
    try:
        path.encode("utf-8")
    except UnicodeEncodeError:
        pass
    else:
        yield path
        return
    if not os.path.isdir("/proc/self/fd"):
        raise ImageFileError(
            f"{path}: the file name is not UTF-8, which OpenImageIO cannot open on this system; rename the file"
        )
    try:
        descriptor = os.open(path, os.O_RDONLY | getattr(os, "O_CLOEXEC", 0))
    except OSError as error:
        raise ImageFileError(f"{path}: cannot read ({error.strerror or error})") from None
    try:
        yield f"/proc/self/fd/{descriptor}"
    finally:
        os.close(descriptor)


def _named(message: str, name: str, path: str) -> str:
    """A native message with the name handed to the library replaced by the user's."""
    return message.replace(name, path) if name != path else message


def _with_chatter(error, text: str):
    """``error`` with what the native library printed appended, unless the message has it."""
    message = str(error)
    if text and text.partition(": ")[2] not in message and text not in message:
        message = f"{message} [{text}]"
    return type(error)(message)


#: Pixels ``read_image`` takes by default; None: from the memory available (see
#: ``max_image_pixels``). $NORMALTOOLS_MAX_PIXELS overrides it, the ``max_pixels`` argument both.
MAX_PIXELS = None
MAX_PIXELS_VARIABLE = "NORMALTOOLS_MAX_PIXELS"
#: Bytes per pixel the whole-image conversion holds at its peak: the decoded image, its float32
#: height, the normals and the encoded output. ``height2normal`` of a 3000² RGBA image (16-bit PNG
#: or float EXR) to float output peaked ≈ 45-50 B per pixel above the interpreter on OpenCL and
#: ≈ 103 B on the NumPy backend (``/usr/bin/time -f %M``); the default covers the NumPy peak.
WHOLE_IMAGE_BYTES_PER_PIXEL = 112


def max_image_pixels() -> int:
    """The pixel count ``read_image`` accepts by default.

    Returns
    -------
    int
        $NORMALTOOLS_MAX_PIXELS if set, else ``MAX_PIXELS`` if set, else the memory available
        (``available_memory``) divided by ``WHOLE_IMAGE_BYTES_PER_PIXEL``.
    """
    value = os.environ.get(MAX_PIXELS_VARIABLE)
    if value:
        try:
            limit = int(value)
        except ValueError:
            limit = 0
        if limit <= 0:
            raise UsageError(f"${MAX_PIXELS_VARIABLE}={value!r}: give a positive whole number of pixels")
        return limit
    if MAX_PIXELS is not None:
        return int(MAX_PIXELS)
    return max(1, available_memory() // WHOLE_IMAGE_BYTES_PER_PIXEL)


def _limit_origin(explicit: bool) -> str:
    if explicit:
        return "the limit asked for"
    if os.environ.get(MAX_PIXELS_VARIABLE):
        return f"${MAX_PIXELS_VARIABLE}"
    if MAX_PIXELS is not None:
        return "normaltools.io.images.MAX_PIXELS"
    return f"{available_memory() / 2**30:.1f} GiB of memory available at {WHOLE_IMAGE_BYTES_PER_PIXEL} bytes per pixel"


def available_memory() -> int:
    """Bytes this process can still allocate: MemAvailable of /proc/meminfo (else the free
    physical pages), lowered to what a cgroup v2 memory limit leaves."""
    available = None
    with contextlib.suppress(OSError, ValueError):
        with open("/proc/meminfo", encoding="ascii") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    available = int(line.split()[1]) * 1024
                    break
    if available is None:
        try:
            available = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            available = 8 * 2**30  # no way to ask (not Linux or macOS): assume a small machine
    with contextlib.suppress(OSError, ValueError):
        with open("/sys/fs/cgroup/memory.max", encoding="ascii") as limit_file:
            limit = limit_file.read().strip()
        with open("/sys/fs/cgroup/memory.current", encoding="ascii") as current_file:
            current = int(current_file.read().strip())
        if limit != "max":
            available = min(available, max(0, int(limit) - current))
    return available


def check_output_path(path, *, inputs=(), dtype=None, overwrite=True) -> Path:
    """Refuse an output before any work is done: wrong extension for the data, missing folder,
    a folder in the way, the output being one of the inputs, or (with ``overwrite=False``) an
    existing file. Publication checks existence again, atomically (``normaltools.io.publish``).

    Parameters
    ----------
    path : str or os.PathLike
        The output.
    inputs : sequence of paths
        Files the output must not be.
    dtype : numpy.dtype, optional
        The data to be written, checked against the extension (``WRITABLE_DTYPES``).
    overwrite : bool
        Whether an existing ``path`` may be replaced.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path = Path(path)
    extension = path.suffix.lower()
    if dtype is not None:
        allowed = WRITABLE_DTYPES.get(extension)
        if allowed is None:
            known = ", ".join(sorted(WRITABLE_DTYPES))
            raise UsageError(f"{path}: cannot write {extension or 'files without an extension'}; use one of {known}")
        if np.dtype(dtype).name not in allowed:
            raise UsageError(
                f"{path}: {extension} cannot store {_describe_dtype(dtype)}; "
                f"it stores {', '.join(_describe_dtype(d) for d in allowed)}"
            )
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ImageFileError(f"{path}: the output folder {folder} does not exist; create it first")
    if path.is_dir():
        raise ImageFileError(f"{path}: is a folder; give a file name for the output")
    for source in inputs:
        if same_file(path, source):
            raise UsageError(f"{path}: the output would overwrite the input; choose another name")
    if not overwrite and os.path.lexists(path):
        raise UsageError(f"{path} exists; add --overwrite to replace it")
    return path


@contextlib.contextmanager
def atomic_output(path, *, inputs=(), overwrite=True):
    """Yield a temporary path for ``path``; once the block ends it is published (see
    ``normaltools.io.publish``), and on any exception nothing is.

    For writers that open a file by name; the package's own writers stage through
    ``publication`` directly so that their bytes are counted and verified. Operating system
    errors (no space, no permission) become ``ImageFileError``.

    Parameters
    ----------
    path : str or os.PathLike
        The file to publish.
    inputs : sequence of paths
        Files the output must not overwrite.
    overwrite : bool
        Replace an existing ``path`` (default); with False an existing one is left as it is.

    Yields
    ------
    pathlib.Path
        The temporary file to write, in ``path``'s folder.
    """
    path = check_output_path(path, inputs=inputs, overwrite=overwrite)
    with publication() as transaction:
        staged = transaction.stage(path, overwrite=overwrite)
        staged.written_by_name(None)
        yield Path(staged.path)


def write_image(path, pixels, *, inputs=(), attributes=None, overwrite=True, transaction=None) -> Path:
    """Write ``pixels`` in the format named by ``path``'s extension, all or nothing.

    The image is staged in ``path``'s folder, checked (write results, size on disk, and for
    the files OpenImageIO writes the header and last scanline read back, since its PNG writer
    does not report a full disk) and only then published (``normaltools.io.publish``). PNG is
    encoded by the package (``normaltools.io.png``: the Paeth filter on the OpenCL device,
    deflate on every core) unless ``attributes`` ask for something only OpenImageIO writes. JPEG
    is encoded in memory by OpenCV, whose errors come back as values (libjpeg's default handler
    would end the process).

    Parameters
    ----------
    path : str or os.PathLike
        The target; its extension chooses the format (see ``WRITABLE_DTYPES``).
    pixels : (H, W) or (H, W, C) ndarray
        uint8, uint16, float16 or float32, stored as they are (no colour conversion); any byte
        order.
    inputs : sequence of paths
        Files the output must not overwrite.
    attributes : dict, optional
        Extra metadata and writer settings, e.g. ``{"compression": "zip"}`` or
        ``{"png:compressionLevel": 9}``; they override ``DEFAULT_ATTRIBUTES``. JPEG takes only
        ``CompressionQuality`` (default 98). PNG: the package's writer follows
        ``png:compressionLevel`` (0 stored, to 9; default 4) and ``png:filter`` 128 (Paeth); any
        other attribute (metadata, ``oiio:ColorSpace`` ``sRGB``, another filter) has OpenImageIO
        write the file instead, slower, as it did before.
    overwrite : bool
        Replace an existing ``path`` (default); with False a file of that name, even one that
        appears while the image is written, is left as it is and ``OutputExistsError`` raised.
    transaction : normaltools.io.publish.Transaction, optional
        Stage the image in this transaction, published when its owner commits it.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, np.newaxis]
    if pixels.ndim != 3 or 0 in pixels.shape:
        raise InvalidDataError(f"{path}: nothing to write (array shape {pixels.shape})")
    if not pixels.dtype.isnative:  # OpenImageIO and OpenCV take native byte order only
        pixels = pixels.astype(pixels.dtype.newbyteorder("="))
    path = check_output_path(path, inputs=inputs, dtype=pixels.dtype)
    with publication(transaction) as joined:
        staged = joined.stage(path, overwrite=overwrite)
        try:
            stage_image(staged, pixels, attributes=attributes)
            if transaction is not None:  # one of many outputs: checked now, its descriptor closed
                staged.park()
        except ImageFileError:
            raise
        except OSError as error:
            raise ImageFileError(f"{path}: writing failed ({error.strerror or error})") from error
    return path


def stage_image(staged, pixels, *, attributes=None) -> None:
    """Write ``pixels`` (H, W, C, native order) into a staged file, in the format of its target.

    Errors name ``staged.target``, the user's file, never the temporary.
    """
    path = staged.target
    extension = path.suffix.lower()
    if extension in (".jpg", ".jpeg"):
        staged.write(_jpeg_bytes(path, pixels, attributes or {}))
        return
    settings = {**DEFAULT_ATTRIBUTES.get(extension, {}), **(attributes or {})}
    level = png.own_png_level(settings) if extension == ".png" else None
    if level is not None:  # every byte through staged.write: counted, and a full disk raises
        for data in png.png_chunks(pixels, level=level):
            staged.write(data)
        return
    oiio = oiio_module()
    height, width, channels = pixels.shape
    spec = oiio.ImageSpec(width, height, channels, OIIO_TYPES[pixels.dtype.name])
    spec.attribute("oiio:ColorSpace", "Raw")
    spec.attribute("oiio:UnassociatedAlpha", 1)  # alpha is stored as given, colour untouched
    for key, value in settings.items():
        spec.attribute(key, value)
    # Not inside captured_native_stderr: its lock would serialize the encodes of a threaded batch
    # (--jobs); the writers report through OpenImageIO, and the read-back below is captured.
    # The name only picks the format plugin: the extension says it, and any target name
    # (one that is not UTF-8 too, which OpenImageIO's Python API cannot take) is written.
    image_output = oiio.ImageOutput.create(f"output{extension}")
    if image_output is None:
        raise ImageFileError(f"{path}: no writer for this format ({oiio_error()})")
    ok = image_output.open(staged.path, spec)
    ok = ok and image_output.write_image(np.ascontiguousarray(pixels))
    # OpenImageIO reports some write errors (a full disk) here while returning True. After
    # close() its TIFF writer reports a spurious Exif error on good files, so only a failed
    # close() counts there; the read-back catches what close() does not report.
    error = oiio_error(image_output)
    if not image_output.close():
        ok = False
        error = error or oiio_error(image_output)
    error = error or (oiio_error() if not ok else "")
    if not ok or error:
        raise ImageFileError(f"{path}: writing failed ({staged.reason(error)})")
    lossless = reads_back_exactly(extension, settings)
    staged.written_by_name(lambda s: read_back(s, pixels.shape, pixels.dtype, pixels[-1] if lossless else None))


#: JPEG quality when the caller names none (OpenImageIO's own default).
JPEG_QUALITY = 98


def _jpeg_bytes(path, pixels, attributes) -> np.ndarray:  # uint8, the file's bytes
    import cv2

    unknown = set(attributes) - {"CompressionQuality"}
    if unknown:
        raise UsageError(f"{path}: JPEG takes only the CompressionQuality attribute, not {', '.join(sorted(unknown))}")
    channels = pixels.shape[2]
    if channels == 3 or channels == 4:  # JPEG has no alpha: it is dropped, as OpenImageIO did
        pixels = np.ascontiguousarray(pixels[:, :, 2::-1])  # OpenCV encodes BGR
    elif channels != 1:
        raise UsageError(f"{path}: JPEG stores 1 or 3 channels, not {channels}")
    quality = int(attributes.get("CompressionQuality", JPEG_QUALITY))
    try:
        ok, encoded = cv2.imencode(".jpg", pixels, [cv2.IMWRITE_JPEG_QUALITY, quality])
    except cv2.error as error:
        raise ImageFileError(f"{path}: JPEG encoding failed ({one_line(str(error))})") from None
    if not ok:
        raise ImageFileError(f"{path}: JPEG encoding failed")
    return encoded


#: Formats whose pixels come back changed by design (lossy coding, a shared exponent).
_LOSSY = (".hdr", ".jpg", ".jpeg")


def reads_back_exactly(extension: str, attributes=None) -> bool:
    """Whether a file written as ``extension`` with ``attributes`` returns its pixels bit for bit,
    so that the read-back can compare its last row: not JPEG or HDR, and not under a chosen
    compression (some of OpenEXR's are lossy)."""
    return extension.lower() not in _LOSSY and "compression" not in {k.lower() for k in (attributes or {})}


def read_back(staged, shape, dtype, last_row=None) -> None:
    """Reopen a staged image written by OpenImageIO (whose PNG writer reports no full disk): its
    header must say ``shape`` (H, W, C) and its last scanline decode, and equal ``last_row``
    when given (lossless formats). Used by ``write_image`` and the band writer."""
    oiio = oiio_module()
    path = staged.target
    height, width, channels = shape
    with captured_native_stderr():
        config = oiio.ImageSpec()
        config.attribute("oiio:UnassociatedAlpha", 1)  # as read_image reads it
        image_input = oiio.ImageInput.open(staged.path, config)
        if image_input is None:
            oiio_error()
            raise ImageFileError(f"{path}: writing failed (the file written cannot be read back)")
        try:
            spec = image_input.spec()
            if (spec.width, spec.height, spec.nchannels) != (width, height, channels):
                raise ImageFileError(
                    f"{path}: writing failed (read back as {spec.width}x{spec.height}x{spec.nchannels})"
                )
            kind = OIIO_TYPES[np.dtype(dtype).name]
            if spec.tile_width > 0:  # tiled (a GeoTIFF of the band writer): the last row of tiles
                first = (height - 1) // spec.tile_height * spec.tile_height
                last = image_input.read_tiles(0, 0, 0, width, first, height, 0, 1, 0, channels, kind)
                last = None if last is None else np.asarray(last)[-1]
            else:
                last = image_input.read_scanline(height - 1, 0, kind)
            failed = last is None or bool(oiio_error(image_input))
        finally:
            image_input.close()
            oiio_error()
    if failed:
        raise ImageFileError(f"{path}: writing failed ({staged.reason('the file written is incomplete')})")
    if last_row is not None and not np.array_equal(np.asarray(last).reshape(width, channels), last_row, equal_nan=True):
        raise ImageFileError(f"{path}: writing failed (the last row read back differs)")


def same_file(a, b) -> bool:
    """Whether two paths name the same file: the same resolved path (even if it does not exist
    yet), or the same existing file by another name (a hard or symbolic link).

    Parameters
    ----------
    a, b : str or os.PathLike

    Returns
    -------
    bool
    """
    a, b = Path(a), Path(b)
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))
    except OSError:
        return False


def _describe_dtype(dtype) -> str:
    return {"uint8": "8-bit", "uint16": "16-bit", "float16": "half", "float32": "float"}.get(
        np.dtype(dtype).name, np.dtype(dtype).name
    )
