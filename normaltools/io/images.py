"""Image files through OpenImageIO: pixels in, pixels out, no colour conversion.

Pixel data is linear: nothing is converted for sRGB or gamma on the way in or out, and PNGs are
written with OpenImageIO's ``Raw`` colour space so that no ``sRGB``/``gAMA`` chunk invites a viewer
or engine to convert them. Alpha is data too: it is read and written unassociated, so colour
channels are never multiplied or divided by it. Arrays are ``(H, W, C)``, channels last, row 0 = the top of the file.

Every write is all or nothing (``normaltools.io.publish``): the pixels go to a temporary file in
the target folder, which is verified (write results, size, the header and last scanline read back)
and only then published, so a failure never leaves a partial file or replaces a good one; an
output that is one of the inputs is refused before anything is computed.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

from ..errors import ImageFileError, InvalidDataError, UsageError
from .publish import publication, quiet_stderr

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
    ".png", ".tif", ".tiff", ".exr", ".tga", ".jpg", ".jpeg", ".hdr", ".dds", ".pnm", ".ppm", ".pgm",
)

#: Writer settings per extension, before the caller's attributes. PNG: zlib level 4 with the Paeth
#: filter writes a 4096² normal map in ≈ 1.3 s instead of ≈ 5.3 s at OpenImageIO's default (level
#: 6, adaptive filters), for a file ≈ 4% larger (measured with benchmarks/bench_height.py's data).
DEFAULT_ATTRIBUTES = {".png": {"png:compressionLevel": 4, "png:filter": 128}}

_OIIO_TYPES = {"uint8": "uint8", "uint16": "uint16", "float16": "half", "float32": "float"}

def _oiio():
    import OpenImageIO

    return OpenImageIO


def read_image(path) -> np.ndarray:
    """Read the first subimage of an image file.

    Parameters
    ----------
    path : str or os.PathLike
        Any format OpenImageIO reads (PNG, TIFF, EXR, TGA, JPEG, HDR, DDS, PNM, ...).

    Returns
    -------
    pixels : (H, W, C) ndarray
        In the file's own type when it is uint8, uint16, float16 or float32 (other integer types
        are read as float32 in [0, 1]); channels last, row 0 is the top row.

    Raises
    ------
    ImageFileError
        The file is missing, unreadable, not an image or truncated.
    InvalidDataError
        The image has no pixels.
    """
    oiio = _oiio()
    path = os.fspath(path)
    if not os.path.exists(path):
        raise ImageFileError(f"{path}: file not found")
    if os.path.isdir(path):
        raise ImageFileError(f"{path}: is a folder, not an image file")
    if not os.access(path, os.R_OK):
        raise ImageFileError(f"{path}: not readable (check its permissions)")
    # Alpha is data here (a height, an opaque normal map's fourth channel): ask for it as
    # stored, not premultiplied into the colour channels.
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    image_input = oiio.ImageInput.open(path, config)
    if image_input is None:
        message = oiio.geterror() or "unknown format"
        raise ImageFileError(f"{path}: not a readable image ({_one_line(message)})")
    try:
        spec = image_input.spec()
        if spec.width <= 0 or spec.height <= 0 or spec.nchannels <= 0:
            raise InvalidDataError(f"{path}: the image has no pixels ({spec.width}x{spec.height})")
        native = str(spec.format)
        requested = native if native in _OIIO_TYPES.values() else "float"
        pixels = image_input.read_image(0, 0, 0, spec.nchannels, requested)
        error = image_input.geterror()
        if pixels is None or error:
            raise ImageFileError(
                f"{path}: could not read the pixels ({_one_line(error) or 'truncated or corrupt'})"
            )
    finally:
        image_input.close()
        oiio.geterror()  # drain, so OpenImageIO does not print a pending message at exit
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, np.newaxis]
    if pixels.ndim == 4:  # volume images: the first slice
        pixels = pixels[0]
    return pixels


def check_output_path(path, *, inputs=(), dtype=None, overwrite=True) -> Path:
    """Refuse an output before any work is done: wrong extension for the data, missing folder,
    a folder in the way, the output being one of the inputs, or (with ``overwrite=False``) an
    existing file. Publication checks existence again, atomically (``normaltools.io.publish``).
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
    """
    path = check_output_path(path, inputs=inputs, overwrite=overwrite)
    with publication() as transaction:
        staged = transaction.stage(path, overwrite=overwrite)
        staged.written_by_name(None)
        yield Path(staged.path)


def write_image(path, pixels, *, inputs=(), attributes=None, overwrite=True, transaction=None) -> Path:
    """Write ``pixels`` in the format named by ``path``'s extension, all or nothing.

    The image is staged in ``path``'s folder, checked (write results, size on disk, and the
    header and last scanline read back, since OpenImageIO's PNG writer does not report a full
    disk) and only then published (``normaltools.io.publish``). JPEG is encoded in memory by
    OpenCV, whose errors come back as values (libjpeg's default handler would end the process).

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
        ``CompressionQuality`` (default 98).
    overwrite : bool
        Replace an existing ``path`` (default); with False a file of that name, even one that
        appears while the image is written, is left as it is and ``OutputExistsError`` raised.
    transaction : normaltools.io.publish.Transaction, optional
        Stage the image in this transaction, published when its owner commits it.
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
    oiio = _oiio()
    height, width, channels = pixels.shape
    spec = oiio.ImageSpec(width, height, channels, _OIIO_TYPES[pixels.dtype.name])
    spec.attribute("oiio:ColorSpace", "Raw")
    spec.attribute("oiio:UnassociatedAlpha", 1)  # alpha is stored as given, colour untouched
    settings = {**DEFAULT_ATTRIBUTES.get(extension, {}), **(attributes or {})}
    for key, value in settings.items():
        spec.attribute(key, value)
    image_output = oiio.ImageOutput.create(str(path))
    if image_output is None:
        raise ImageFileError(f"{path}: no writer for this format ({_one_line(oiio.geterror())})")
    ok = image_output.open(staged.path, spec)
    ok = ok and image_output.write_image(np.ascontiguousarray(pixels))
    # OpenImageIO reports some write errors (a full disk) here while returning True. After
    # close() its TIFF writer reports a spurious Exif error on good files, so only a failed
    # close() counts there; the read-back catches what close() does not report.
    error = image_output.geterror()
    if not image_output.close():
        ok = False
        error = error or image_output.geterror()
    error = error or (oiio.geterror() if not ok else "")
    if not ok or error:
        raise ImageFileError(f"{path}: writing failed ({staged.reason(error)})")
    lossless = extension not in (".hdr",) and "compression" not in {k.lower() for k in settings}
    staged.written_by_name(lambda s: _read_back(s, pixels, compare=lossless))


#: JPEG quality when the caller names none (OpenImageIO's own default).
JPEG_QUALITY = 98


def _jpeg_bytes(path, pixels, attributes) -> bytes:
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
        raise ImageFileError(f"{path}: JPEG encoding failed ({_one_line(str(error))})") from None
    if not ok:
        raise ImageFileError(f"{path}: JPEG encoding failed")
    return encoded


def _read_back(staged, pixels, *, compare: bool) -> None:
    """Reopen a staged image: the header must match and the last scanline decode (and, for
    lossless formats, equal the last row given)."""
    oiio = _oiio()
    path = staged.target
    height, width, channels = pixels.shape
    with quiet_stderr():
        config = oiio.ImageSpec()
        config.attribute("oiio:UnassociatedAlpha", 1)  # as read_image reads it
        image_input = oiio.ImageInput.open(staged.path, config)
        if image_input is None:
            oiio.geterror()
            raise ImageFileError(f"{path}: writing failed (the file written cannot be read back)")
        try:
            spec = image_input.spec()
            if (spec.width, spec.height, spec.nchannels) != (width, height, channels):
                raise ImageFileError(
                    f"{path}: writing failed (read back as {spec.width}x{spec.height}x{spec.nchannels})"
                )
            last = image_input.read_scanline(height - 1, 0, _OIIO_TYPES[pixels.dtype.name])
            failed = last is None or bool(image_input.geterror())
        finally:
            image_input.close()
            oiio.geterror()
    if failed:
        raise ImageFileError(f"{path}: writing failed ({staged.reason('the file written is incomplete')})")
    if compare and not np.array_equal(np.asarray(last).reshape(width, channels), pixels[-1], equal_nan=True):
        raise ImageFileError(f"{path}: writing failed (the last row read back differs)")


def same_file(a, b) -> bool:
    """Whether two paths name the same file: the same resolved path (even if it does not exist
    yet), or the same existing file by another name (a hard or symbolic link)."""
    a, b = Path(a), Path(b)
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))
    except OSError:
        return False


def _describe_dtype(dtype) -> str:
    return {"uint8": "8-bit", "uint16": "16-bit", "float16": "half", "float32": "float"}.get(
        np.dtype(dtype).name, np.dtype(dtype).name
    )


def _one_line(message: str | None) -> str:
    return " ".join((message or "").split())
