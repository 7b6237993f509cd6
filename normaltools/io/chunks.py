"""Byte-level file access of the containers built from bytes (DDS, KTX2, KTX 1.1 cube maps, APNG).

``write_chunks`` streams byte strings into a file published all or nothing (``publish``);
``read_head`` reads a header, ``check_texture_pixels`` refuses a texture larger than the image
pixel limit (``max_image_pixels``, ``--max-pixels``) from it before anything is allocated, and
``read_bytes`` reads a whole file, each with the project's one-line errors. The container modules
import these and nothing above them, so that ``textures`` (which picks the container) imports them.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import ImageFileError, UsageError
from .files import check_input_file
from .images import MAX_PIXELS_VARIABLE, check_output_path, max_image_pixels
from .publish import publication


def write_chunks(path, chunks, *, inputs=(), overwrite=True, transaction=None) -> Path:
    """Stream byte strings one after another into ``path``, published all or nothing (the one
    writer of every container built from bytes: DDS, KTX2, KTX 1.1 cube maps, animated PNG)."""
    path = check_output_path(path, inputs=inputs)  # an existing name: found when publishing
    with publication(transaction) as joined:
        staged = joined.stage(path, overwrite=overwrite)
        try:
            for chunk in chunks:
                staged.write(chunk)
        except ImageFileError:
            raise
        except OSError as error:
            raise ImageFileError(f"{path}: writing failed ({error.strerror or error})") from error
    return path


def read_bytes(path) -> bytes:
    """The whole file at ``path``; an `OSError` becomes an `ImageFileError` naming it."""
    path = check_input_file(path)  # a FIFO or a device (a link to /dev/zero) would block or never end
    try:
        return Path(path).read_bytes()
    except OSError as error:
        raise ImageFileError(f"{path}: cannot read ({error.strerror or error})") from error


def read_head(path, count: int) -> bytes:
    """The first ``count`` bytes of ``path`` (fewer if the file is shorter)."""
    path = check_input_file(path)  # a FIFO would block the open, a device never end
    try:
        with open(path, "rb") as file:
            return file.read(count)
    except OSError as error:
        raise ImageFileError(f"{path}: cannot read ({error.strerror or error})") from error


def check_texture_pixels(path, width: int, height: int, faces: int = 1, *, max_pixels=None) -> None:
    """Refuse a texture whose header promises more level-0 texels (all faces) than ``max_pixels``
    (default ``max_image_pixels()``: $NORMALTOOLS_MAX_PIXELS, else what the memory holds), before
    any of it is read or allocated; the whole-image readers' rule for images."""
    limit = max_image_pixels() if max_pixels is None else int(max_pixels)
    if limit <= 0:
        raise UsageError(f"max_pixels must be a positive number of pixels, not {max_pixels!r}")
    count = int(width) * int(height) * int(faces)
    if count > limit:
        size = f"{width}x{height}" + (f", {faces} faces" if faces > 1 else "")
        origin = (
            "the limit asked for"
            if max_pixels is not None
            else f"${MAX_PIXELS_VARIABLE}"
            if os.environ.get(MAX_PIXELS_VARIABLE)
            else "the default, from the memory available"
        )
        raise ImageFileError(
            f"{path}: the header says {size}, {count:,} texels, more than the {limit:,} this reader "
            f"takes ({origin}); raise the limit with --max-pixels N or ${MAX_PIXELS_VARIABLE}=N "
            "if the memory is there"
        )


def check_finite_levels(path, texture) -> None:
    """Refuse float texels that are NaN or infinite (no NaN or infinity leaves the library:
    docs/numbers.md), naming the file and the level."""
    import numpy as np

    for k, level in enumerate(texture.levels):
        level = np.asarray(level)
        if level.dtype.kind == "f" and not np.isfinite(level).all():
            raise ImageFileError(f"{path}: level {k} of the {texture.format} texture holds NaN or infinite texels")


__all__ = ["check_finite_levels", "check_texture_pixels", "read_bytes", "read_head", "write_chunks"]
