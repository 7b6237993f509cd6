"""``normaltools blend``: blend a detail normal map into a base normal map.

The result has the base's size and storage (or the output format's, if it cannot store that).
Methods: rnm (default), udn, whiteout, partial-derivative, linear (see docs/normalmaps.md).
"""

from __future__ import annotations

import argparse

from normaltools.choices import BLEND_METHODS, Y_CONVENTIONS

from .options import add_common_options, add_strict_option, naming, output_bits


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "blend",
        help="blend a detail normal map into a base",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  normaltools blend wall_n.png pores_n.png out.png --tile 4 4\n"
        "  normaltools blend base.png detail.png out.png --method whiteout --strength 0.5 --mask wear.png\n"
        "  normaltools blend base.png detail_dx.png out.png --detail-y directx",
    )
    parser.add_argument("base", metavar="BASE", help="base normal map (rgb)")
    parser.add_argument("detail", metavar="DETAIL", help="detail normal map (rgb), any size")
    parser.add_argument("output", metavar="OUT", help="output normal map")
    parser.add_argument("--method", choices=tuple(BLEND_METHODS), default="rnm", help="blend method (default rnm)")
    parser.add_argument(
        "--strength", type=float, default=1.0, metavar="K", help="scale of the detail's slopes (default 1)"
    )
    parser.add_argument("--mask", metavar="M", help="grey image scaling the strength per texel (resampled bilinearly)")
    parser.add_argument(
        "--tile",
        type=float,
        nargs=2,
        default=(1.0, 1.0),
        metavar=("X", "Y"),
        help="repeat the detail X × Y times across the base (default 1 1)",
    )
    parser.add_argument(
        "--y",
        choices=tuple(Y_CONVENTIONS),
        default="opengl",
        help="green convention of the base and the output (default opengl)",
    )
    parser.add_argument(
        "--detail-y",
        choices=tuple(Y_CONVENTIONS),
        default=None,
        help="the detail's convention when it differs from --y",
    )
    add_common_options(parser)
    add_strict_option(parser)
    parser.set_defaults(run=run)
    return parser


def run(args) -> int:
    import time

    from normaltools import blend_normals, encode_normals, read_image, write_image
    from normaltools.blend import check_blend_options
    from normaltools.fields import normals_from_image
    from normaltools.kinds import check_kind, check_normal_map_output

    check_blend_options(method=args.method, strength=args.strength, tile=args.tile, y=args.y, detail_y=args.detail_y)
    inputs = [args.base, args.detail] + ([args.mask] if args.mask else [])
    bits = output_bits(args.output, None, inputs=inputs, overwrite=args.overwrite)
    check_normal_map_output(args.output, strict=args.strict)
    started = time.perf_counter()
    base_image = read_image(args.base)
    detail_image = read_image(args.detail)
    for name, image in ((args.base, base_image), (args.detail, detail_image)):
        if image.ndim == 3 and image.shape[2] >= 3:  # fewer channels: refused as a height map below
            check_kind(image, "normal map", name=name, strict=args.strict)
    with naming(args.base):
        base = normals_from_image(base_image, backend=args.backend)
    with naming(args.detail):
        detail = normals_from_image(detail_image, backend=args.backend)
    mask = read_image(args.mask)[:, :, 0] if args.mask else None
    blended = blend_normals(
        base,
        detail,
        method=args.method,
        strength=args.strength,
        mask=mask,
        tile=args.tile,
        y=args.y,
        detail_y=args.detail_y,
        backend=args.backend,
    )
    bits = output_bits(args.output, base_image.dtype, inputs=inputs, overwrite=True)
    write_image(
        args.output, encode_normals(blended, bits=bits, backend=args.backend), inputs=inputs, overwrite=args.overwrite
    )  # an OUT that appeared meanwhile is kept
    if not args.quiet:
        print(
            f"{args.base} + {args.detail} → {args.output} ({blended.shape[1]}×{blended.shape[0]}, "
            f"{args.method}, strength {args.strength:g}, {time.perf_counter() - started:.2f} s)"
        )
    return 0
