"""The exceptions normaltools raises.

Every message says what is wrong and what to do about it; the command line prints the message as
one line and maps the class to an exit status (``UsageError`` → 2, any other ``NormaltoolsError``
→ 1).
"""

__all__ = [
    "NormaltoolsError",
    "UsageError",
    "InvalidDataError",
    "ImageFileError",
    "OpenCLUnavailableError",
    "KernelUnavailableError",
]


class NormaltoolsError(Exception):
    """Base class: a failure the user can act on, reported without a traceback by the CLI."""


class UsageError(NormaltoolsError, ValueError):
    """An argument or option has a value the function cannot accept (exit status 2)."""


class InvalidDataError(NormaltoolsError, ValueError):
    """The data itself is unusable: empty, non-finite, missing a channel (exit status 1)."""


class ImageFileError(NormaltoolsError, OSError):
    """A file could not be read or written (exit status 1)."""


class OpenCLUnavailableError(NormaltoolsError, RuntimeError):
    """No OpenCL device could be created and the OpenCL backend was required."""


class KernelUnavailableError(NormaltoolsError, RuntimeError):
    """A kernel program does not build or run on the device (its proof in a child process
    failed: the device compiler crashed, ran too long or refused the program). ``auto`` backends
    use the NumPy reference instead; an explicit ``backend="opencl"`` raises this."""

    def __init__(self, message: str, *, program: str = "", reasons: tuple[str, ...] = ()):
        super().__init__(message)
        self.program = program
        self.reasons = reasons
