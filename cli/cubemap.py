"""``normaltools cubemap``: build a normalization cube map and write it as faces, a strip, a 3x2
sheet, a cross, DDS or KTX.

Give the face size, or the largest angular error the scene tolerates and let the command pick
the smallest face size and storage that meet it for the filter the shader will use.
"""

from __future__ import annotations

import argparse

from normaltools.choices import CUBEMAP_FILTERS, CUBEMAP_LAYOUTS, CUBEMAP_STORAGES

from .options import add_common_options

DEFAULT_SIZE = 64


class _DeprecatedEncoding(argparse.Action):
    """``--encoding``, the old name of ``--storage`` (kept for one release): stores the same
    value and marks the arguments, so that the command says once that it is deprecated."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        namespace.deprecated_encoding = True


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "cubemap",
        help="build a normalization cube map (sized by --size or by --max-error)",
        description=__doc__,
    )
    parser.add_argument(
        "output",
        metavar="OUT",
        help="output file; .dds, .ktx, .ktx2, .png (cross), .exr/.tif (strip) choose the layout, "
        "and for --layout faces NAME.EXT becomes NAME_posx.EXT ... NAME_negz.EXT",
    )
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--size", type=int, metavar="N", help=f"face size in texels (default {DEFAULT_SIZE})")
    size.add_argument(
        "--max-error",
        type=float,
        metavar="DEG",
        help="largest lookup error in degrees: picks the smallest face size and storage that meet it",
    )
    parser.add_argument(
        "--max-size",
        type=int,
        default=None,
        metavar="N",
        help="with --max-error: the largest face size to consider (default 2048)",
    )
    storage = parser.add_mutually_exclusive_group()
    storage.add_argument(
        "--storage",
        choices=tuple(CUBEMAP_STORAGES),
        help="texel storage (default with --size: unorm8, or the smallest the layout can hold, "
        "half for EXR; with --max-error the smallest storage that meets the target among those "
        "the layout can hold)",
    )
    storage.add_argument(
        "--encoding",
        dest="storage",
        choices=tuple(CUBEMAP_STORAGES),
        metavar="STORAGE",
        action=_DeprecatedEncoding,
        help="deprecated name of --storage (removed in the next release)",
    )
    parser.add_argument(
        "--filter",
        choices=tuple(CUBEMAP_FILTERS),
        default="bilinear",
        help="the filtering the shader will use, for --max-error and the reported error (default bilinear)",
    )
    parser.add_argument(
        "--no-seamless",
        dest="seamless",
        action="store_false",
        help="bilinear without seamless cube map filtering (clamped to each face's edge)",
    )
    parser.add_argument("--layout", choices=tuple(CUBEMAP_LAYOUTS), help="default: from OUT's extension")
    add_common_options(
        parser,
        quiet=False,
        overwrite_help="replace existing output files (without it an existing OUT, or face file, is an error)",
    )
    parser.set_defaults(run=run)
    return parser


def run(args) -> int:
    import sys

    import numpy as np

    from normaltools import cubemap
    from normaltools.io import cubemap as cubemap_files

    if getattr(args, "deprecated_encoding", False):
        print(
            "normaltools cubemap: warning: --encoding is deprecated and will be removed in the next "
            "release; use --storage (the same values)",
            file=sys.stderr,
        )
    if args.max_size is not None and args.max_error is None:
        raise_usage("--max-size applies only with --max-error (it bounds the size search)")
    layout = args.layout or cubemap_files.infer_layout(args.output)
    # An existing output is refused before any work (and again, atomically, when publishing).
    from normaltools.io import check_output_path

    for path in cubemap_files.face_paths(args.output) if layout == "faces" else [args.output]:
        check_output_path(path, overwrite=args.overwrite)
    storable = [
        name for name in cubemap.STORAGES if _storable(cubemap_files, args.output, layout, cubemap.storage_dtype(name))
    ]
    if args.storage is not None and args.storage not in storable:
        # Let the check say, in its own words, why this format cannot hold this storage.
        cubemap_files.check_cubemap_output(
            args.output, layout=layout, dtype=cubemap.storage_dtype(args.storage), size=1
        )

    if args.max_error is not None:
        if args.storage is not None:
            candidates = [args.storage]
        else:
            candidates = [name for name in cubemap.CHOICE_STORAGES if name in storable]
        if not candidates:
            raise_usage(
                f"{args.output}: the {layout} layout stores none of {', '.join(cubemap.CHOICE_STORAGES)}; "
                "name a --storage"
            )
        limits = {} if args.max_size is None else {"max_size": cubemap.check_face_size(args.max_size)}
        choice = cubemap.choose_cubemap(
            args.max_error,
            filter=args.filter,
            seamless=args.seamless,
            storages=candidates,
            backend=args.backend,
            **limits,
        )
        size, storage, error = choice.size, choice.storage, choice.error
        verdict = f"the smallest that meets {args.max_error:g}°"
    else:
        size = DEFAULT_SIZE if args.size is None else args.size
        # The default storage is unorm8 where the container holds it, else the smallest it holds
        # (half for EXR), as --max-error chooses.
        storage = args.storage or next((name for name in cubemap.CHOICE_STORAGES if name in storable), "unorm8")
        cubemap.check_face_size(size)
        error = None  # measured on the cube below
        verdict = "as asked"
    cubemap_files.check_cubemap_output(
        args.output,
        layout=layout,
        dtype=cubemap.storage_dtype(storage),
        size=size,
        overwrite=args.overwrite,
    )
    cube = cubemap.normalization_cubemap(size, storage=storage, backend=args.backend)
    if error is None:
        # The lattice makes the maximum exact; above 1024 it would cost more than the build.
        error = cubemap.cubemap_error(
            cube,
            filter=args.filter,
            seamless=args.seamless,
            lattice=size <= 1024,
            backend=args.backend,
        )

    paths = cubemap_files.write_cubemap(args.output, cube, layout=layout, overwrite=args.overwrite)
    filtering = (
        args.filter if args.filter == "nearest" else ("seamless bilinear" if args.seamless else "clamped bilinear")
    )
    where = "" if error.lattice_points else f" over {error.samples:,} random directions"
    written = paths[0] if len(paths) == 1 else f"{paths[0]} ... {paths[-1].name}"
    print(
        f"wrote {written} ({layout}): 6 faces of {size}x{size}, {storage}, "
        f"{np.dtype(cube.dtype).itemsize * 3 * 6 * size * size:,} bytes of texels ({verdict}); "
        f"measured {filtering} lookup error: max {error.max:.3g}°{where}, "
        f"p99 {error.p99:.3g}°, RMS {error.rms:.3g}°"
    )
    return 0


def _storable(cubemap_files, output, layout, dtype) -> bool:
    from normaltools.errors import UsageError

    try:
        cubemap_files.check_cubemap_output(output, layout=layout, dtype=dtype, size=1)
    except UsageError:
        return False
    return True


def raise_usage(message):
    from normaltools.errors import UsageError

    raise UsageError(message)
