"""Entry point: ``normaltools COMMAND ...`` (also ``python -m normaltools``).

Each command is a module of this package with ``add_parser(subparsers)`` and ``run(args) -> int``;
modules import their heavy dependencies inside ``run`` so that ``--help`` answers at once.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: Command name → module in this package, in the order ``--help`` lists them.
COMMANDS = ("height2normal", "cubemap", "torus", "bench", "info")

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2


def build_parser() -> argparse.ArgumentParser:
    from normaltools import __version__

    parser = argparse.ArgumentParser(
        prog="normaltools",
        description="Height fields to tangent-space normal maps, normal codecs, normalization "
        "cube maps and tangent frames, on OpenCL (PoCL) with NumPy references.",
    )
    parser.add_argument("--version", action="version", version=f"normaltools {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show the full traceback when something fails"
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(f".{name}", __package__)
        module.add_parser(subparsers)
    return parser


def main(argv=None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv  # accepted before or after the command
    argv = [a for a in argv if a != "--debug"]
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # argparse exits 2 on usage errors, 0 on --help
        return int(exit_.code or 0)
    if args.command is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    args.debug = debug
    from normaltools.errors import NormaltoolsError, UsageError

    try:
        return args.run(args)
    except NormaltoolsError as error:
        if args.debug:
            raise
        print(f"normaltools {args.command}: error: {error}", file=sys.stderr)
        return EXIT_USAGE if isinstance(error, UsageError) else EXIT_FAILURE
    except KeyboardInterrupt:
        print(f"normaltools {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as error:  # a bug: one line unless --debug
        if args.debug:
            raise
        message = " ".join(str(error).split())
        print(
            f"normaltools {args.command}: internal error: {type(error).__name__}: {message} "
            "(rerun with --debug for the traceback)",
            file=sys.stderr,
        )
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
