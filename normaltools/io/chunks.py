"""Byte-level file access of the containers built from bytes (DDS, KTX2, KTX 1.1 cube maps).

``write_chunks`` streams byte strings into a file published all or nothing (``publish``);
``read_bytes`` reads a whole file with the project's one-line error. The container modules import
these and nothing above them, so that ``textures`` (which picks the container) imports them in turn.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import ImageFileError
from .images import check_output_path
from .publish import publication


def write_chunks(path, chunks, *, inputs=(), overwrite=True, transaction=None) -> Path:
    """Stream byte strings one after another into ``path``, published all or nothing (the one
    writer of every container built from bytes: DDS, KTX2, KTX 1.1 cube maps)."""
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
    try:
        return Path(path).read_bytes()
    except OSError as error:
        raise ImageFileError(f"{path}: cannot read ({error.strerror or error})") from error


__all__ = ["read_bytes", "write_chunks"]
