"""Entry point: ``normaltools COMMAND ...`` (also ``python -m normaltools``).

Each command is a module of this package with ``add_parser(subparsers)`` and ``run(args) -> int``;
modules import their heavy dependencies inside ``run`` so that ``--help`` answers at once.
"""

from __future__ import annotations

import argparse
import codecs
import contextlib
import importlib
import os
import signal
import sys
import threading

#: Command name → module in this package, in the order ``--help`` lists them.
COMMANDS = (
    "height2normal",
    "convert",
    "normal2height",
    "blend",
    "curvature",
    "inspect",
    "cubemap",
    "torus",
    "render",
    "preview",
    "bake",
    "bake_torus",
    "studio",
    "bench",
    "info",
)

#: A command's name on the command line → its module (``bake-torus`` → ``bake_torus``).
_COMMAND_MODULES = {name.replace("_", "-"): name for name in COMMANDS}

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """A usage error is one line naming the command and where its usage is (argparse printed
    the whole usage block before each error); subcommands' parsers are of this class too."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (usage: {self.prog} --help)\n")


def build_parser(commands=COMMANDS) -> argparse.ArgumentParser:
    """The parser of ``normaltools`` with the subcommands ``commands`` (default all; ``main``
    builds only the one a command line names, which saves importing and declaring the others:
    about 35 ms of every command's start-up)."""
    from normaltools import __version__

    parser = _Parser(
        prog="normaltools",
        description="Texture baking and conversion for normal maps: height fields to normal maps, "
        "codecs and GPU block formats, cube maps, tangent frames, rendering, baking and normal-map "
        "tools, on OpenCL (PoCL) with NumPy references.",
    )
    parser.add_argument("--version", action="version", version=f"normaltools {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the full traceback when something fails")
    parser.add_argument(
        "--device",
        metavar="NAME",
        help="the OpenCL device: P:D as `normaltools info` lists them, or a platform's name (pocl, "
        "intel), optionally :D; accepted before or after the command. Precedence: --device, then "
        "the NORMALTOOLS_DEVICE environment variable, then pyopencl's PYOPENCL_CTX, then the first "
        "device the OpenCL loader finds by itself",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in commands:
        module = importlib.import_module(f".{name}", __package__)
        module.add_parser(subparsers)
    parser.set_defaults(command_parsers=subparsers.choices)
    return parser


def _refuse_unknown(parser, args, unknown) -> None:
    """A misspelt option is the command's usage error, with the nearest option suggested (the
    top-level parser would print its own usage and suggest nothing)."""
    import difflib

    command = getattr(args, "command_parsers", {}).get(args.command) if args.command else None
    target = command if command is not None else parser
    known = [option for action in target._actions for option in action.option_strings]
    hints = []
    for word in unknown:
        if word.startswith("-"):
            close = difflib.get_close_matches(word.split("=", 1)[0], known, n=1, cutoff=0.6)
            if close:
                hints.append(f"did you mean {close[0]}?")
    target.error(f"unrecognized arguments: {' '.join(unknown)}" + (f" ({'; '.join(hints)})" if hints else ""))


def _print_file_names(error):
    """Encoding error handler for printing: a file name that is not UTF-8 reaches Python as a
    surrogate-escaped ``str`` (argv, folder listings) and is printed back as the bytes it was;
    any other unencodable character is backslash-escaped. Printing never raises."""
    if isinstance(error, UnicodeEncodeError):
        chunk = error.object[error.start : error.end]
        if all(0xDC80 <= ord(c) <= 0xDCFF for c in chunk):
            return bytes(ord(c) - 0xDC00 for c in chunk), error.end
    return codecs.backslashreplace_errors(error)


def _tolerant_output():
    codecs.register_error("normaltools-file-names", _print_file_names)
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(AttributeError, ValueError, OSError):
            # a TextIOWrapper's (typed TextIO); a stream without it (replaced: AttributeError) keeps its errors
            stream.reconfigure(errors="normaltools-file-names")  # pyright: ignore[reportAttributeAccessIssue]


def main(argv=None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    _tolerant_output()
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv  # accepted before or after the command
    argv = [a for a in argv if a != "--debug"]
    device, argv = _take_device(argv)  # accepted before or after the command, too
    named = _COMMAND_MODULES.get(argv[0]) if argv else None
    parser = build_parser((named,) if named else COMMANDS)
    try:
        if device == "":
            parser.error("argument --device: expected one argument")
        args, unknown = parser.parse_known_args(argv)
        if unknown:
            _refuse_unknown(parser, args, unknown)
    except SystemExit as exit_:  # argparse exits 2 on usage errors, 0 on --help
        return int(exit_.code or 0)
    if args.command is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    args.debug = debug
    with _device_named(device):
        return _run(args)


def _take_device(argv):
    """``(NAME or None, argv without --device NAME / --device=NAME)``; NAME is "" when missing."""
    device, rest, arguments = None, [], iter(argv)
    for argument in arguments:
        if argument == "--device":
            device = next(arguments, "")
        elif argument.startswith("--device="):
            device = argument.partition("=")[2]
        else:
            rest.append(argument)
    return device, rest


@contextlib.contextmanager
def _device_named(device):
    """``--device`` for the command: the shared queue reads ``NORMALTOOLS_DEVICE`` (as a local
    cluster's workers, started meanwhile, do); restored afterwards, for callers of ``main``."""
    if device is None:
        yield
        return
    from normaltools.runtime import DEVICE_ENV

    saved = os.environ.get(DEVICE_ENV)
    os.environ[DEVICE_ENV] = device
    try:
        yield
    finally:
        if saved is None:
            os.environ.pop(DEVICE_ENV, None)
        else:
            os.environ[DEVICE_ENV] = saved


def _run(args) -> int:
    from normaltools.errors import NormaltoolsError, UsageError
    from normaltools.native import one_line

    try:
        with _terminate_as_exception(), _log_to_stderr(args.debug):
            return args.run(args)
    except _Terminated:
        print(f"normaltools {args.command}: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except NormaltoolsError as error:
        if args.debug:
            raise
        print(f"normaltools {args.command}: error: {error}", file=sys.stderr)
        return EXIT_USAGE if isinstance(error, UsageError) else EXIT_FAILURE
    except KeyboardInterrupt:
        print(f"normaltools {args.command}: interrupted", file=sys.stderr)
        return 130
    except OSError as error:  # the system refused (a name too long, no permission): not a bug
        if args.debug:
            raise
        where = f"{error.filename}: " if error.filename is not None else ""
        reason = error.strerror or one_line(error)
        print(f"normaltools {args.command}: error: {where}{reason[:1].lower()}{reason[1:]}", file=sys.stderr)
        return EXIT_FAILURE
    except Exception as error:  # a bug: one line unless --debug
        if args.debug:
            raise
        message = one_line(error)
        print(
            f"normaltools {args.command}: internal error: {type(error).__name__}: {message} "
            "(rerun with --debug for the traceback)",
            file=sys.stderr,
        )
        return EXIT_FAILURE


@contextlib.contextmanager
def _log_to_stderr(debug: bool):
    """The library's log records on standard error: warnings, one line each, and with
    ``--debug`` everything down to the device compiler's notes. Left alone where the caller
    configured the ``normaltools`` logger."""
    import logging

    from normaltools.native import exclusive_stderr

    class Handler(logging.StreamHandler):
        def emit(self, record):
            with exclusive_stderr():  # not captured by another thread's native-stderr capture
                super().emit(record)

    logger = logging.getLogger("normaltools")
    if logger.handlers:
        yield
        return
    handler = Handler(sys.stderr)
    handler.setLevel(logging.DEBUG if debug else logging.WARNING)
    level = logger.level
    if debug:
        logger.setLevel(logging.DEBUG)
    logger.addHandler(handler)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)


class _Terminated(BaseException):
    """SIGTERM, raised where Python runs next so that cleanups (a staged output's temporary
    file) run as they do for Ctrl-C."""


def _raise_terminated(signum, frame):
    raise _Terminated()


@contextlib.contextmanager
def _terminate_as_exception():
    """Turn SIGTERM into ``_Terminated`` for the block, where this process still has the default
    handler (an embedding program's own handler is left alone)."""
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
    ):
        yield
        return
    signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


if __name__ == "__main__":
    sys.exit(main())
