"""The options every command that computes and writes files shares, declared once.

``--backend`` (OpenCL or NumPy), ``--overwrite`` (replace existing outputs) and ``-q``/``--quiet``
mean the same in every command; only what ``--overwrite`` replaces differs, so each command
says that in its own words.
"""

from __future__ import annotations

from normaltools.choices import BACKENDS


def add_common_options(parser, *, overwrite_help: str = "replace an existing OUT", quiet: bool = True) -> None:
    """Add ``--backend``, ``--overwrite`` and (unless ``quiet=False``) ``-q``/``--quiet`` to ``parser``.

    ``args.backend`` is None unless given: the runtime then reads ``$NORMALTOOLS_BACKEND``, else
    uses ``auto``.
    """
    parser.add_argument("--backend", choices=BACKENDS, default=None,
                        help="compute backend (default $NORMALTOOLS_BACKEND or auto: OpenCL, else NumPy)")
    parser.add_argument("--overwrite", action="store_true", help=overwrite_help)
    if quiet:
        parser.add_argument("-q", "--quiet", action="store_true", help="print only errors")
