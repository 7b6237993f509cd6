"""``normaltools studio [FILES...]``: the toolkit in a browser page, with a live lit 3D view.

Starts a server on 127.0.0.1 (a free port unless --port says) and opens the page in the default
browser (--no-browser prints the address only). FILES (height maps, normal maps, glTF/OBJ/PLY
meshes) are opened in the page; more can be dropped onto it. The address carries the session's
token: only a page opened from it is answered. Ctrl-C stops the server and removes everything it
kept (uploads, downloads). docs/studio.md shows the page and states the security rules.
"""

from __future__ import annotations

import argparse

from normaltools.choices import BACKENDS

from .options import positive_int


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "studio",
        help="open the toolkit in a browser page: live height → normal, inspection, blending, a lit 3D view, export",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  normaltools studio samples/brick.png\n"
        "  normaltools studio rock_h.exr model.glb --port 8765 --no-browser",
    )
    parser.add_argument("files", metavar="FILES", nargs="*", help="height maps, normal maps or meshes to open")
    parser.add_argument("--port", type=int, default=0, metavar="N", help="the port (default: a free one)")
    parser.add_argument("--no-browser", action="store_true", help="print the address; do not open a browser")
    parser.add_argument(
        "--max-upload",
        type=positive_int,
        default=256,
        metavar="MB",
        help="largest file the page may upload, in MiB (default 256)",
    )
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default=None,
        help="compute backend (default $NORMALTOOLS_BACKEND or auto: OpenCL, else NumPy)",
    )
    parser.set_defaults(run=run)
    return parser


class _Stop(BaseException):
    """SIGTERM while serving: leave ``serve_forever`` as Ctrl-C does."""


def _stop(signum, frame):
    raise _Stop()


def run(args) -> int:
    """Serve until Ctrl-C or SIGTERM; either closes the server and removes the private folder,
    then exits 0. A bad FILE or a port in use is an error before anything is served."""
    import signal
    import sys
    import threading

    from normaltools import studio as studio_package

    studio = studio_package.Studio(args.files, port=args.port, max_upload=args.max_upload * 2**20, backend=args.backend)
    main = threading.current_thread() is threading.main_thread()
    interrupt = None
    saved = signal.signal(signal.SIGTERM, _stop) if main else None
    try:
        print(f"normaltools studio: {studio.url}", flush=True)
        print("press Ctrl-C to stop", file=sys.stderr, flush=True)
        if not args.no_browser:
            import webbrowser

            webbrowser.open(studio.url)
        studio.serve_forever()
    except (KeyboardInterrupt, _Stop):
        pass
    finally:
        if main:  # a second Ctrl-C or SIGTERM does not cut the clean-up short
            interrupt = signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
        studio.close()
        if main:
            signal.signal(signal.SIGINT, interrupt if interrupt is not None else signal.default_int_handler)
            signal.signal(signal.SIGTERM, saved)
    print("normaltools studio: stopped; the uploads and downloads it kept are removed", file=sys.stderr, flush=True)
    return 0
