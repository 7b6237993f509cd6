"""The options every command that computes and writes files shares, declared once, and the
argument checks several commands share (``positive_int``, ``field_of_view``, ``output_bits``).

``--backend`` (OpenCL or NumPy), ``--overwrite`` (replace existing outputs) and ``-q``/``--quiet``
mean the same in every command; only what ``--overwrite`` replaces differs, so each command
says that in its own words.
"""

from __future__ import annotations

import argparse
import contextlib

from normaltools.choices import BACKENDS


def add_common_options(parser, *, overwrite_help: str = "replace an existing OUT", quiet: bool = True) -> None:
    """Add ``--backend``, ``--overwrite`` and (unless ``quiet=False``) ``-q``/``--quiet`` to ``parser``.

    ``args.backend`` is None unless given: the runtime then reads ``$NORMALTOOLS_BACKEND``, else
    uses ``auto``.
    """
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default=None,
        help="compute backend (default $NORMALTOOLS_BACKEND or auto: OpenCL, else NumPy)",
    )
    parser.add_argument("--overwrite", action="store_true", help=overwrite_help)
    if quiet:
        parser.add_argument("-q", "--quiet", action="store_true", help="print only errors")


@contextlib.contextmanager
def naming(path):
    """An ``InvalidDataError`` raised in the block (the library's functions take arrays, not
    files) starts with ``path``, the file the data came from, unless it names it already."""
    from normaltools.errors import InvalidDataError

    try:
        yield
    except InvalidDataError as error:
        message = str(error)
        if message.startswith(f"{path}:"):
            raise
        raise InvalidDataError(f"{path}: {message}") from None


def add_strict_option(parser) -> None:
    """``--strict``: an input or output of the wrong kind (a colour image as a height map, a
    normal map written as JPEG) is an error, not a warning (``normaltools.kinds``)."""
    parser.add_argument(
        "--strict",
        action="store_true",
        help="refuse inputs and outputs of the wrong kind (a colour or normal map as "
        "a height map, a lossy JPEG normal map) instead of warning",
    )


def positive_int(text: str) -> int:
    """argparse type: a whole number > 0."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value <= 0:
        raise argparse.ArgumentTypeError(f"give a positive whole number, not {text!r}")
    return value


def field_of_view(text: str) -> float:
    """argparse type: an angle in degrees strictly between 0 and 180 (a camera's field of view)."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 < value < 180.0:
        raise argparse.ArgumentTypeError(f"give a field of view between 0 and 180 degrees (exclusive), not {text!r}")
    return value


_BITS_BY_DTYPE = {"uint8": 8, "uint16": 16, "float16": "half", "float32": "float"}


def output_bits(path, like_dtype, *, inputs, overwrite):
    """The storage to write ``path`` in: ``like_dtype``'s when the format stores it, else the
    format's first; refuses an existing OUT without ``overwrite`` and an OUT that is an input."""
    from pathlib import Path

    import numpy as np

    from normaltools.errors import UsageError
    from normaltools.io import WRITABLE_DTYPES, check_output_path

    path = Path(path)
    allowed = WRITABLE_DTYPES.get(path.suffix.lower())
    if allowed is None:
        raise UsageError(
            f"{path}: cannot write {path.suffix or 'files without an extension'}; "
            f"use one of {', '.join(sorted(WRITABLE_DTYPES))}"
        )
    from normaltools.io import same_file

    for source in inputs:
        if same_file(path, source):
            raise UsageError(f"{path}: the output would overwrite the input; choose another name")
    if path.is_file() and not overwrite:
        raise UsageError(f"{path} exists; add --overwrite to replace it")
    name = np.dtype(like_dtype).name if like_dtype is not None else allowed[0]
    name = name if name in allowed else allowed[0]
    check_output_path(path, inputs=inputs, dtype=name)
    return _BITS_BY_DTYPE[name]
