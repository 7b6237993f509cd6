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


def run(args) -> int:
    import sys

    from normaltools.studio import Studio

    with Studio(args.files, port=args.port, max_upload=args.max_upload * 2**20, backend=args.backend) as studio:
        print(f"normaltools studio: {studio.url}", flush=True)
        print("press Ctrl-C to stop", file=sys.stderr, flush=True)
        if not args.no_browser:
            import webbrowser

            webbrowser.open(studio.url)
        try:
            studio.serve_forever()
        except KeyboardInterrupt:
            pass
    return 0
