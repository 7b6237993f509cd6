"""What every reader checks before it opens a file it was named: that it exists, is a regular
file (a FIFO or a device such as ``/dev/zero`` or ``/dev/urandom``, or a link to one, would block
or never end) and is readable (docs/untrusted.md). Each failure is an ``ImageFileError`` that
starts with the file's name."""

from __future__ import annotations

import os

from ..errors import ImageFileError

__all__ = ["check_input_file"]


def check_input_file(path, *, what: str = "file") -> str:
    """``path`` as a ``str`` (names that are not UTF-8 surrogate-escaped), or ``ImageFileError``:
    missing, a folder ("is a folder, not a ``what``"), not a regular file, not readable."""
    path = os.fsdecode(os.fspath(path))
    if not os.path.lexists(path):
        raise ImageFileError(f"{path}: file not found")
    if not os.path.exists(path):
        raise ImageFileError(f"{path}: a symbolic link to nothing")
    if os.path.isdir(path):
        if any(os.path.isfile(os.path.join(path, name)) for name in ("zarr.json", ".zarray")):
            raise ImageFileError(
                f"{path}: is a zarr store, which only the tiled conversion reads (height2normal "
                "to a .tif, .tiff or .zarr OUT)"
            )
        article = "an" if what[:1] in "aeiou" else "a"
        raise ImageFileError(f"{path}: is a folder, not {article} {what}")
    if not os.path.isfile(path):  # a FIFO or a device could block or never end
        raise ImageFileError(f"{path}: not a regular file")
    if not os.access(path, os.R_OK):
        raise ImageFileError(f"{path}: not readable (check its permissions)")
    return path
