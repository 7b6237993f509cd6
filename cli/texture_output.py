"""GPU texture outputs (.dds, .ktx2) for the commands that write normal maps: the options, their
checks (before any work), and the write — mip chain, encode, container, roughness beside it.

Not a command: ``height2normal`` and ``convert`` call it. Light at import (no NumPy).
"""

from __future__ import annotations

from pathlib import Path

from normaltools.choices import BITS, BORDERS

TEXTURE_EXTENSIONS = (".dds", ".ktx2")
#: Mirrors normaltools.blocks (kept here so that --help needs no NumPy); test_cli checks they agree.
FORMAT_NAMES = ("bc5", "bc5s", "bc3n", "bc1", "bc7", "eac-rg11", "astc4x4", "rgba8", "rg8", "rg16", "rgba16f")
QUALITY_NAMES = ("fast", "normal", "best")
MIP_FILTER_NAMES = ("box", "kaiser")
DEFAULT_FORMAT = "bc5"
#: What --encoding and --bits a texel format implies (block formats fix the precision themselves).
_IMPLIED_BITS = {"rgba8": "8", "rg8": "8", "rg16": "16", "rgba16f": "half"}


def add_texture_options(parser, *, border: bool = False) -> None:
    """Add --format, --mips, --quality, --mip-filter, --dds-header and the roughness options."""
    group = parser.add_argument_group("GPU texture outputs (.dds, .ktx2)")
    group.add_argument("--format", choices=FORMAT_NAMES, default=None,
                       help=f"texture format of a .dds/.ktx2 output (default {DEFAULT_FORMAT}); bc5s is "
                       "BC5 SNORM, bc3n DXT5nm; bc7, eac-rg11 and astc4x4 need the [formats] extra")
    group.add_argument("--mips", action="store_true",
                       help="write the full mip chain (averages of the unnormalized normals, each level "
                       "renormalized and encoded)")
    group.add_argument("--quality", choices=QUALITY_NAMES, default="normal",
                       help="block encoder effort (default normal; best takes minutes at 4096²)")
    group.add_argument("--mip-filter", choices=MIP_FILTER_NAMES, default="box", help="mip filter (default box)")
    if border:
        group.add_argument("--border", choices=tuple(BORDERS), default="wrap",
                           help="mip filter taps past the edge (default wrap: tileable)")
    group.add_argument("--dds-header", choices=("dx10", "legacy"), default="dx10",
                       help="DDS header: dx10 (default) or the legacy FourCC (ATI2, DXT5, DXT1) for old readers")
    group.add_argument("--roughness", type=float, default=None, metavar="R",
                       help="base GGX roughness (alpha): write a roughness mip chain from the normals' spread")
    group.add_argument("--roughness-map", metavar="FILE", default=None,
                       help="base GGX roughness per texel (one-channel image, the normal map's size)")
    group.add_argument("--roughness-out", metavar="FILE", default=None,
                       help="where the roughness chain goes (same container as OUT; default OUT_roughness.EXT)")


def is_texture_path(path) -> bool:
    return Path(path).suffix.lower() in TEXTURE_EXTENSIONS


def roughness_path(args, output) -> Path:
    """Where the roughness chain of ``output`` goes: --roughness-out, else OUT_roughness.EXT."""
    out = Path(output)
    return Path(args.roughness_out) if args.roughness_out else out.with_name(f"{out.stem}_roughness{out.suffix}")


def resolve_texture_args(args, output, *, explicit_encoding, explicit_bits, inputs=(), batch=False) -> None:
    """Check the texture options against OUT before any work; set ``args.format``.

    ``explicit_encoding`` / ``explicit_bits`` are what the user typed (None when not given): with a
    texture output they must agree with the format, or it is a usage error.
    """
    from normaltools.blocks import TEXTURE_FORMATS
    from normaltools.errors import UsageError
    from normaltools.io import check_output_path, check_texture_output

    roughness_wanted = args.roughness is not None or args.roughness_map is not None
    if not is_texture_path(output):
        given = [name for name, value in (("--format", args.format), ("--mips", args.mips or None),
                                          ("--roughness", args.roughness), ("--roughness-map", args.roughness_map),
                                          ("--roughness-out", args.roughness_out)) if value is not None]
        if given:
            verb = "applies" if len(given) == 1 else "apply"
            raise UsageError(f"{output}: {', '.join(given)} {verb} to .dds and .ktx2 outputs only")
        return
    args.format = args.format or DEFAULT_FORMAT
    spec = TEXTURE_FORMATS[args.format]
    if explicit_encoding is not None and explicit_encoding != spec.encoding:
        raise UsageError(f"--format {args.format} stores the {spec.encoding} encoding; "
                         f"--encoding {explicit_encoding} contradicts it (drop --encoding)")
    if explicit_bits is not None and explicit_bits != _IMPLIED_BITS.get(args.format):
        fixed = (f"{_IMPLIED_BITS[args.format]} bits" if args.format in _IMPLIED_BITS
                 else "its own precision (a block format)")
        raise UsageError(f"--format {args.format} stores {fixed}; --bits {explicit_bits} contradicts it "
                         "(drop --bits)")
    legacy = args.dds_header == "legacy"
    check_texture_output(output, format=args.format, legacy_dds=legacy)
    check_output_path(output, inputs=inputs)
    if args.roughness is not None and args.roughness_map is not None:
        raise UsageError("give --roughness or --roughness-map, not both")
    if args.roughness is not None and not 0 <= args.roughness <= 1:
        raise UsageError(f"--roughness {args.roughness:g}: GGX roughness lies in [0, 1]")
    if args.roughness_out is not None and not roughness_wanted:
        raise UsageError("--roughness-out needs --roughness R or --roughness-map FILE")
    if roughness_wanted:
        if batch and args.roughness_out is not None:
            raise UsageError("--roughness-out names one file; a batch writes NAME_roughness.EXT beside each output")
        out = Path(output)
        target = roughness_path(args, output)
        if target.suffix.lower() != out.suffix.lower():
            raise UsageError(f"{target}: the roughness chain goes in the same container as {output} ({out.suffix})")
        check_texture_output(target, format="r8", legacy_dds=False)
        if target.resolve() == out.resolve():
            raise UsageError(f"{target}: the roughness chain cannot replace the normal map")
        check_output_path(target, inputs=[*inputs, *([args.roughness_map] if args.roughness_map else [])])
        if args.roughness_out is not None and target.exists() and not args.overwrite:
            raise UsageError(f"{target} exists; add --overwrite to replace it")
    args.roughness_wanted = roughness_wanted


def write_texture_output(normals, output, args, *, border: str, inputs=(), backend=None, overwrite=True) -> str:
    """Encode ``normals`` (H, W, 3 unit vectors) to ``output`` (and the roughness chain, published
    with it or not at all); a summary. ``overwrite``: whether a named OUT may be replaced (a
    default-named roughness file may be, as default outputs are)."""
    from normaltools import read_image, write_texture
    from normaltools.io import publication
    from normaltools.blocks import encode_mip_chain
    from normaltools.io import Texture
    from normaltools.roughness import encode_roughness, roughness_mip_chain

    roughness_map = None
    if args.roughness_map is not None:
        image = read_image(args.roughness_map)
        import numpy as np

        roughness_map = image[:, :, 0].astype(np.float64)
        if image.dtype.kind == "u":
            roughness_map /= np.iinfo(image.dtype).max
    levels, chain = encode_mip_chain(normals, format=args.format, quality=args.quality, mips=args.mips,
                                     border=border, filter=args.mip_filter, backend=backend)
    output = Path(output)
    height, width = normals.shape[:2]
    legacy = args.dds_header == "legacy"
    # The roughness chain is computed (and so validated) before anything is written.
    roughness = None
    target = roughness_path(args, output) if args.roughness_wanted else None
    if target is not None:
        roughness = roughness_mip_chain(chain, roughness=args.roughness or 0.0, roughness_map=roughness_map,
                                        border=border, filter=args.mip_filter, backend=backend)
    summary = f"{args.format}, {len(levels)} level{'s' if len(levels) > 1 else ''}"
    with publication() as transaction:
        write_texture(output, Texture(args.format, height, width, levels),
                      legacy_dds=legacy and output.suffix.lower() == ".dds", inputs=inputs, overwrite=overwrite,
                      transaction=transaction)
        if roughness is not None:
            inputs = [*inputs, *([args.roughness_map] if args.roughness_map else [])]
            write_texture(target, Texture("r8", height, width, encode_roughness(roughness)), inputs=[*inputs, output],
                          overwrite=overwrite or args.roughness_out is None, transaction=transaction)
            summary += f"; roughness → {target}"
    return summary


__all__ = ["BITS", "FORMAT_NAMES", "add_texture_options", "is_texture_path", "resolve_texture_args",
           "write_texture_output"]
