"""``normaltools normal2height``: integrate a normal map back to a height map.

Least squares (Frankot–Chellappa): wrap for maps that tile, reflect for maps that do not. Name the
--filter that made the map to invert it exactly. Float output keeps the heights (mean 0, in the
units of --strength); 16-bit output maps the minimum to 0 and the maximum to 65535 and prints the
scale and offset that restore the units (also stored in the file's metadata: PNG text, TIFF
ImageDescription). 8 bits are not offered: integrated heights band.
"""

from __future__ import annotations

import argparse

from normaltools.choices import ENCODINGS, FILTERS, HEIGHT_BITS, INTEGRATION_BORDERS, Y_CONVENTIONS

from .options import add_common_options, naming, output_bits


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "normal2height",
        help="integrate a normal map back to a height map",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  normaltools normal2height brick_normal.png brick_height.exr\n"
        "  normaltools normal2height rock_n.png rock_h.png --bits 16 --filter sobel3 --border reflect",
    )
    parser.add_argument("input", metavar="IN", help="normal map")
    parser.add_argument("output", metavar="OUT", help="height map (.exr/.tif float, .png 16-bit)")
    parser.add_argument(
        "--strength",
        type=float,
        default=8.0,
        metavar="S",
        help="texels of height per unit of the result, as height2normal's (default 8)",
    )
    parser.add_argument("--y", choices=tuple(Y_CONVENTIONS), default="opengl", help="green convention (default opengl)")
    parser.add_argument(
        "--border",
        choices=tuple(INTEGRATION_BORDERS),
        default="wrap",
        help="wrap (the map tiles, default) or reflect (it does not)",
    )
    parser.add_argument(
        "--filter",
        choices=tuple(FILTERS),
        default=None,
        help="the derivative filter that made the map (default: the ideal derivative)",
    )
    parser.add_argument(
        "--encoding", choices=tuple(ENCODINGS), default="rgb", help="how the map is stored (default rgb)"
    )
    parser.add_argument(
        "--bits",
        choices=tuple(HEIGHT_BITS),
        default=None,
        help="output storage (default float where the format has it, else 16)",
    )
    add_common_options(parser)
    parser.set_defaults(run=run)
    return parser


def run(args) -> int:
    from pathlib import Path

    import numpy as np

    from normaltools import normal_to_height, read_image, write_image
    from normaltools.errors import UsageError
    from normaltools.fields import normals_from_image
    from normaltools.integrate import check_integration_options, quantize_height
    from normaltools.io import WRITABLE_DTYPES

    check_integration_options(strength=args.strength, y=args.y, border=args.border, filter=args.filter)
    allowed = WRITABLE_DTYPES.get(Path(args.output).suffix.lower(), ())
    bits = args.bits or ("float" if "float32" in allowed else "16")
    dtype = np.float32 if bits == "float" else np.uint16
    if np.dtype(dtype).name not in allowed and allowed:
        stored = "float" if bits == "float" else f"{bits}-bit"
        raise UsageError(
            f"{args.output}: this format cannot store {stored} heights; use .exr or .tif for float, .png or .tif for 16"
        )
    output_bits(args.output, dtype, inputs=[args.input], overwrite=args.overwrite)
    image = read_image(args.input)
    with naming(args.input):
        normals = normals_from_image(image, encoding=args.encoding, backend=args.backend)
        height, report = normal_to_height(
            normals,
            strength=args.strength,
            y=args.y,
            border=args.border,
            filter=args.filter,
            return_report=True,
            backend=args.backend,
        )
    attributes = {"normaltools:residual": float(report.residual)}
    note = ""
    if bits == "float":
        pixels = height
    else:
        quantized = quantize_height(height)
        pixels = quantized.codes
        attributes.update(quantized.attributes())
        note = f"; h = {quantized.offset:.6g} + {quantized.scale:.6g} × code/65535"
    write_image(args.output, pixels, inputs=[args.input], attributes=attributes, overwrite=args.overwrite)
    if not args.quiet:
        print(
            f"{args.input} → {args.output} ({height.shape[1]}×{height.shape[0]}, {args.border}, "
            f"residual {report.residual:.4f}, {report.invalid_texels} texels without a slope, "
            f"{report.undetermined_frequencies} undetermined frequencies{note})"
        )
    return 0
