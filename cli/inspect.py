"""``normaltools inspect``: what is this normal map? Green convention (OpenGL or DirectX), sRGB
damage, encoding (rgb, xy, oct or not a normal map), tiling and statistics, each with a
confidence. ``--json`` prints the report (schema in docs/normalmaps.md); ``--fix OUT`` writes a
repaired map (sRGB undone, green flipped to --fix-y, renormalized).
"""

from __future__ import annotations

import argparse

from normaltools.choices import Y_CONVENTIONS

from .options import add_common_options, naming, output_bits


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "inspect",
        help="tell what a normal map is (convention, sRGB, encoding, tiling)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  normaltools inspect rock_n.png\n"
        "  normaltools inspect rock_n.png --json > report.json\n"
        "  normaltools inspect rock_n.png --fix rock_n_fixed.png",
    )
    parser.add_argument("map", metavar="MAP", help="normal map to inspect")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--fix", metavar="OUT", help="write a repaired map to OUT")
    parser.add_argument(
        "--fix-y",
        choices=tuple(Y_CONVENTIONS),
        default="opengl",
        help="convention of the repaired map (default opengl)",
    )
    add_common_options(parser, overwrite_help="replace an existing --fix OUT", quiet=False)
    parser.set_defaults(run=run)
    return parser


def run(args) -> int:
    from normaltools import inspect_normal_map, read_image, repair_normal_map, write_image

    if args.fix:
        output_bits(args.fix, None, inputs=[args.map], overwrite=args.overwrite)
    image = read_image(args.map)
    with naming(args.map):
        report = inspect_normal_map(image, backend=args.backend)
    if args.fix:
        bits = output_bits(args.fix, image.dtype, inputs=[args.map], overwrite=True)
        with naming(args.map):
            repaired = repair_normal_map(image, report, y=args.fix_y, bits=bits, backend=args.backend)
        write_image(args.fix, repaired, inputs=[args.map], overwrite=args.overwrite)
    if args.json:
        print(report.to_json(indent=2))
    else:
        print(f"{args.map}:")
        print(report.summary())
        if args.fix:
            print(f"repaired map written to {args.fix}")
    return 0
