"""Native libraries' side channels: what they print on file descriptor 2, and their error strings.

libpng, libjpeg, OpenEXR and others print their own lines (``libpng error: IDAT: ...``) on the
process's standard error before OpenImageIO reports the failure, so a user would see two lines
for one error, one of them not naming the file. ``captured_native_stderr`` redirects file
descriptor 2 to a temporary file around a native call; the caller folds the captured text into
its own message when the call fails and drops it when the call succeeds.

OpenImageIO's ``geterror()`` decodes the library's message as UTF-8 and raises
``UnicodeDecodeError`` when the message quotes bytes of a corrupt file; ``oiio_error`` returns
the message with such bytes escaped instead.

A module of the package, not of ``normaltools.io``: the OpenCL runtime captures the compiler's
stderr with it, and importing it must not run ``io/__init__`` (which imports the runtime).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import threading

__all__ = [
    "CapturedText",
    "captured_native_stderr",
    "exclusive_stderr",
    "oiio_error",
    "one_line",
]

# File descriptor 2 belongs to the whole process, so one capture at a time: a re-entrant lock
# (a capture nested in the same thread reads its own part of the shared file), one temporary
# file for the whole process, reused and emptied by the outermost capture.
_lock = threading.RLock()
_depth = 0
_capture_descriptor = None  # an unlinked temporary file, opened once


def _forget_capture_file():  # a forked child opens its own (the offset is shared with the parent)
    global _capture_descriptor, _depth
    _capture_descriptor, _depth = None, 0


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_capture_file)


class CapturedText:
    """What native code wrote to file descriptor 2 inside a ``captured_native_stderr`` block."""

    text = ""

    def __str__(self) -> str:
        return self.text


@contextlib.contextmanager
def captured_native_stderr():
    """Redirect file descriptor 2 to a temporary file for the block; yields a ``CapturedText``
    whose ``text`` (one line, whitespace folded) is set when the block ends.

    Thread-safe (captures are serialized); cheap (a few system calls, no thread, no pipe that
    a chatty library could fill). If the redirection cannot be set up (no descriptor 2), the
    block runs uncaptured.
    """
    global _depth, _capture_descriptor
    captured = CapturedText()
    with _lock:
        saved = -1  # fd 2's copy, made and restored by the outermost capture
        if _depth == 0:
            try:
                if _capture_descriptor is None:
                    descriptor, name = tempfile.mkstemp(prefix="normaltools-stderr-")
                    os.unlink(name)
                    _capture_descriptor = descriptor
                with contextlib.suppress(Exception):
                    sys.stderr.flush()  # Python's own buffered text goes out first, uncaptured
                saved = os.dup(2)
            except OSError:
                yield captured
                return
            os.dup2(_capture_descriptor, 2)
        descriptor = _capture_descriptor
        assert descriptor is not None  # made by the outermost capture
        start = os.lseek(descriptor, 0, os.SEEK_END)
        _depth += 1
        try:
            yield captured
        finally:
            _depth -= 1
            with contextlib.suppress(Exception):
                sys.stderr.flush()
            end = os.lseek(descriptor, 0, os.SEEK_END)
            data = os.pread(descriptor, end - start, start) if end > start else b""
            if _depth == 0:
                os.dup2(saved, 2)
                os.close(saved)
                os.ftruncate(descriptor, 0)
                os.lseek(descriptor, 0, os.SEEK_SET)
            captured.text = one_line(data.decode("utf-8", "backslashreplace"))


@contextlib.contextmanager
def exclusive_stderr():
    """Hold off every capture while the block writes to standard error.

    A thread that prints while another thread's ``captured_native_stderr`` block runs would have
    its line captured (and dropped) instead of shown; front ends that convert in threads print
    their error lines, progress bars and log records inside this block.

    Yields
    ------
    None
    """
    with _lock:
        yield


def oiio_error(source=None) -> str:
    """OpenImageIO's pending error message, as one line, never raising.

    ``source`` is an ``ImageInput`` or ``ImageOutput`` (its own message), or None for the global
    one (``OpenImageIO.geterror``). Bytes that are not UTF-8 come back backslash-escaped.
    """
    try:
        if source is None:
            import OpenImageIO

            message = OpenImageIO.geterror()
        else:
            message = source.geterror()
    except UnicodeDecodeError as error:  # the message quotes a corrupt file's bytes
        message = bytes(error.object).decode("utf-8", "backslashreplace")
    return one_line(message)


def one_line(message) -> str:
    """``message`` with every run of whitespace (newlines included) folded to one space."""
    return " ".join(str(message or "").split())
