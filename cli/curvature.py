"""``normaltools curvature``: a curvature (cavity / edge-wear) mask from a normal map.

Grey output 0.5 + 0.5·clip(G·κ, −1, 1): convex light, concave dark, flat mid-grey; float output
(.exr) keeps the raw κ in 1/texels. κ = ½·div(n.x, n.y) after a Gaussian of σ texels per --scales
value (several are averaged).
"""

from __future__ import annotations

import argparse

from normaltools.choices import CURVATURE_BITS, CURVATURE_BORDERS, ENCODINGS, Y_CONVENTIONS

from .options import add_common_options, naming, output_bits


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "curvature",
        help="curvature / cavity mask from a normal map",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  normaltools curvature wall_n.png wall_curvature.png --scales 1 4 --gain 8\n"
        "  normaltools curvature wall_n.png wall_curvature.exr   # raw curvature in 1/texels",
    )
    parser.add_argument("input", metavar="IN", help="normal map")
    parser.add_argument("output", metavar="OUT", help="grey mask (.png 8/16-bit) or raw curvature (.exr)")
    parser.add_argument(
        "--scales",
        type=float,
        nargs="+",
        default=[1.0],
        metavar="PX",
        help="Gaussian σ in texels before differentiating, averaged (default 1)",
    )
    parser.add_argument(
        "--gain", type=float, default=4.0, metavar="G", help="mask contrast: 0.5 + 0.5·clip(G·κ, −1, 1) (default 4)"
    )
    parser.add_argument("--y", choices=tuple(Y_CONVENTIONS), default="opengl", help="green convention (default opengl)")
    parser.add_argument("--border", choices=tuple(CURVATURE_BORDERS), default="wrap", help="wrap (default) or reflect")
    parser.add_argument(
        "--encoding", choices=tuple(ENCODINGS), default="rgb", help="how the map is stored (default rgb)"
    )
    parser.add_argument(
        "--bits",
        choices=tuple(CURVATURE_BITS),
        default=None,
        help="output storage (default float where the format has it, else its first: 8 for .png)",
    )
    add_common_options(parser)
    parser.set_defaults(run=run)
    return parser


def run(args) -> int:
    import numpy as np

    from normaltools import curvature_mask, normal_curvature, read_image, write_image
    from normaltools.curvature import check_curvature_options
    from normaltools.fields import finite_number, normals_from_image

    check_curvature_options(scales=args.scales, y=args.y, border=args.border)
    finite_number(args.gain, name="gain")
    dtype = {"8": np.uint8, "16": np.uint16, "float": np.float32}.get(args.bits)
    # by default float where the format has it (raw κ), else the format's first storage
    bits = output_bits(
        args.output, np.float32 if dtype is None else dtype, inputs=[args.input], overwrite=args.overwrite
    )
    if dtype is not None and bits != {"8": 8, "16": 16, "float": "float"}[args.bits]:
        from normaltools.errors import UsageError

        raise UsageError(f"{args.output}: this format cannot store --bits {args.bits}")
    image = read_image(args.input)
    with naming(args.input):
        normals = normals_from_image(image, encoding=args.encoding, backend=args.backend)
        curvature = normal_curvature(normals, scales=args.scales, y=args.y, border=args.border, backend=args.backend)
    if bits in ("float", "half"):
        pixels = curvature.astype(np.float32 if bits == "float" else np.float16)
    else:
        largest = 255 if bits == 8 else 65535
        pixels = np.rint(curvature_mask(curvature, gain=args.gain) * largest).astype(
            np.uint8 if bits == 8 else np.uint16
        )
    write_image(args.output, pixels, inputs=[args.input], overwrite=args.overwrite)
    if not args.quiet:
        print(
            f"{args.input} → {args.output} ({curvature.shape[1]}×{curvature.shape[0]}, curvature "
            f"{float(curvature.min()):.4g} … {float(curvature.max()):.4g} per texel)"
        )
    return 0
