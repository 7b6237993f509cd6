"""Image files through OpenImageIO: pixels in, pixels out, no colour conversion.

Pixel data is linear: nothing is converted for sRGB or gamma on the way in or out, and PNGs are
written with OpenImageIO's ``Raw`` colour space so that no ``sRGB``/``gAMA`` chunk invites a viewer
or engine to convert them. Alpha is data too: it is read and written unassociated, so colour
channels are never multiplied or divided by it. Arrays are ``(H, W, C)``, channels last, row 0 = the top of the file.

Every write is atomic: the pixels go to a temporary file in the target folder, which is renamed
over the target only once it is complete, so a failure never leaves a partial file; an output that
is one of the inputs is refused before anything is computed.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import ImageFileError, InvalidDataError, NormaltoolsError, UsageError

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

_umask = os.umask(0)
os.umask(_umask)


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
        In the file's own type when it is uint8, uint16, float16, float32 or float64 (other
        integer types are read as float32 in [0, 1]); channels last, row 0 is the top row.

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
        requested = native if native in (*_OIIO_TYPES.values(), "double") else "float"  # float64 stays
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


def check_output_path(path, *, inputs=(), dtype=None) -> Path:
    """Refuse an output before any work is done: wrong extension for the data, missing folder,
    a folder in the way, or the output being one of the inputs.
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
    return path


@contextlib.contextmanager
def atomic_output(path, *, inputs=()):
    """Yield a temporary path next to ``path``; on success it is renamed over ``path``.

    On any exception the temporary file is removed and ``path`` is left as it was; operating
    system errors (no space, no permission) become ``ImageFileError``. Writers of formats other
    than images (cube map containers, meshes) use this too.
    """
    path = check_output_path(path, inputs=inputs)
    try:
        descriptor, temporary = tempfile.mkstemp(
            dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}"
        )
        os.close(descriptor)
    except OSError as error:  # read-only folder, no space, /proc ...: the user's to fix
        raise ImageFileError(f"{path}: cannot write ({error.strerror or error})") from error
    try:
        yield Path(temporary)
        os.chmod(temporary, 0o666 & ~_umask)
        os.replace(temporary, path)
    except BaseException as error:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        if isinstance(error, OSError) and not isinstance(error, NormaltoolsError):
            raise ImageFileError(f"{path}: cannot write ({error.strerror or error})") from error
        raise


def write_image(path, pixels, *, inputs=(), attributes=None) -> Path:
    """Write ``pixels`` atomically in the format named by ``path``'s extension.

    Parameters
    ----------
    path : str or os.PathLike
        The target; its extension chooses the format (see ``WRITABLE_DTYPES``).
    pixels : (H, W) or (H, W, C) ndarray
        uint8, uint16, float16 or float32, stored as they are (no colour conversion).
    inputs : sequence of paths
        Files the output must not overwrite.
    attributes : dict, optional
        Extra metadata and writer settings, e.g. ``{"compression": "zip"}`` or
        ``{"png:compressionLevel": 9}``; they override ``DEFAULT_ATTRIBUTES``.
    """
    oiio = _oiio()
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, np.newaxis]
    if pixels.ndim != 3 or 0 in pixels.shape:
        raise InvalidDataError(f"{path}: nothing to write (array shape {pixels.shape})")
    path = check_output_path(path, inputs=inputs, dtype=pixels.dtype)
    height, width, channels = pixels.shape
    spec = oiio.ImageSpec(width, height, channels, _OIIO_TYPES[pixels.dtype.name])
    spec.attribute("oiio:ColorSpace", "Raw")
    spec.attribute("oiio:UnassociatedAlpha", 1)  # alpha is stored as given, colour untouched
    settings = {**DEFAULT_ATTRIBUTES.get(path.suffix.lower(), {}), **(attributes or {})}
    for key, value in settings.items():
        spec.attribute(key, value)
    with atomic_output(path, inputs=inputs) as temporary:
        image_output = oiio.ImageOutput.create(str(path))
        if image_output is None:
            raise ImageFileError(f"{path}: no writer for this format ({_one_line(oiio.geterror())})")
        ok = image_output.open(str(temporary), spec)
        ok = ok and image_output.write_image(np.ascontiguousarray(pixels))
        error = image_output.geterror()
        ok = image_output.close() and ok
        if not ok:
            raise ImageFileError(f"{path}: writing failed ({_one_line(error or oiio.geterror())})")
    return path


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
