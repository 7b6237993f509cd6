"""``normaltools bake-torus``: bake the sample displaced torus onto the plain one, in one command.

The high mesh is the torus displaced by K·h along its normal (``normaltools torus --height H
--displace K``, exact normals), tessellated at about one vertex per height texel (at most
--max-high-segments each way); the low mesh is the plain torus with --segments. Both
tessellations and the ray distances (the largest displacement plus the low mesh's chord error,
with a margin) are printed.
"""

from __future__ import annotations

import argparse

from normaltools.choices import CHANNELS

from .bake import add_options


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "bake-torus",
        help="bake the displaced sample torus onto the plain one",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  normaltools bake-torus torus_normal.png --height rock.png --displace 0.02\n"
        "  normaltools bake-torus n.png --height rock.png --displace 0.02 --uv-scale 4 1 --size 2048",
    )
    parser.add_argument("output", metavar="OUT", help="the normal map")
    parser.add_argument("--height", metavar="H", required=True, help="height map the high torus is displaced by")
    parser.add_argument(
        "--displace",
        type=float,
        required=True,
        metavar="K",
        help="displacement of height 1 along the normal, in mesh units",
    )
    parser.add_argument(
        "--channel",
        choices=tuple(CHANNELS),
        default="luminance",
        help="which channel of a colour height map is the height (default luminance)",
    )
    parser.add_argument("--major", type=float, default=1.0, metavar="M", help="ring radius (default 1)")
    parser.add_argument("--minor", type=float, default=0.25, metavar="N", help="tube radius (default 0.25)")
    parser.add_argument(
        "--uv-scale",
        type=float,
        nargs=2,
        default=(1.0, 1.0),
        metavar=("A", "B"),
        help="uv = (A·s, B·t) on both meshes (default 1 1; whole numbers tile)",
    )
    parser.add_argument(
        "--segments",
        type=int,
        nargs=2,
        default=(64, 40),
        metavar=("NS", "NT"),
        help="the low torus's segments (default 64 40: 5,120 triangles)",
    )
    parser.add_argument(
        "--max-high-segments",
        type=int,
        nargs=2,
        default=(1024, 512),
        metavar=("NS", "NT"),
        help="cap of the high torus's segments (default 1024 512: 1M triangles)",
    )
    add_options(parser)
    parser.set_defaults(run=run)
    return parser


def run(args) -> int:
    import numpy as np

    from normaltools.displacement import displace_torus
    from normaltools.errors import UsageError
    from normaltools.height import height_from_image
    from normaltools.io import read_image
    from normaltools.torus import measure_torus_error, tessellate_torus

    from .bake import bake_and_write, check_outputs

    if not np.isfinite(args.displace):
        raise UsageError(f"--displace must be finite, not {args.displace}")
    for name, pair in (("--segments", args.segments), ("--max-high-segments", args.max_high_segments)):
        if min(pair) < 3:
            raise UsageError(f"{name} needs at least 3 segments each way, not {pair[0]} {pair[1]}")
    inputs = [args.height]
    bits = check_outputs(args, inputs)
    from .options import naming

    image = read_image(args.height)
    with naming(args.height):
        height = height_from_image(image, channel=args.channel)
    compute = {"backend": args.backend}
    low = tessellate_torus(
        args.major, args.minor, segments=tuple(args.segments), uv_scale=tuple(args.uv_scale), **compute
    )
    rows, cols = height.shape
    a, b = (abs(x) for x in args.uv_scale)
    high_segments = (
        int(min(args.max_high_segments[0], max(args.segments[0], round(cols * max(a, 1))))),
        int(min(args.max_high_segments[1], max(args.segments[1], round(rows * max(b, 1))))),
    )
    plain = tessellate_torus(args.major, args.minor, segments=high_segments, uv_scale=tuple(args.uv_scale), **compute)
    from normaltools.bake import MAX_COORDINATE

    peak = float(np.max(np.abs(height))) if height.dtype.kind == "f" else 1.0  # integers map to [0, 1]
    if abs(args.displace) * peak > MAX_COORDINATE:  # before the displacement, which would warn of folds
        raise UsageError(
            f"--displace {args.displace:g}: the displaced torus would reach beyond "
            f"±{MAX_COORDINATE:g}, which overflows the bake's float32 arithmetic"
        )
    with naming(args.height):
        displaced = displace_torus(plain, height, scale=args.displace, **compute)
    chord = float(measure_torus_error(low).max_distance)
    outward = max(float(displaced.displacement.max()), 0.0)
    inward = max(float(-displaced.displacement.min()), 0.0)
    margin = 0.1 * max(outward + inward, chord) + 1e-6
    front = outward + margin
    rear = inward + chord + margin
    report = [
        f"low {low.segments[0]} × {low.segments[1]} ({low.triangle_count:,} triangles)",
        f"high {high_segments[0]} × {high_segments[1]} ({displaced.mesh.triangle_count:,} triangles, "
        f"{displaced.folded_count} folded vertices)",
        f"front {front:.4g}, rear {rear:.4g}",
    ]
    return bake_and_write(args, low, displaced.mesh, front=front, rear=rear, inputs=inputs, bits=bits, report=report)
