"""GPU texture outputs (.dds, .ktx2) of the commands: the options, their checks against the format
registry (before any work), and the call of the library's writer (``write_normal_texture``,
``write_scalar_texture``: mip chain, encode, container, roughness beside it).

Not a command: ``height2normal`` and ``convert`` call it. Light at import (no NumPy).
"""

from __future__ import annotations

from pathlib import Path

from normaltools.choices import BITS, BORDERS

TEXTURE_EXTENSIONS = (".dds", ".ktx2")
#: Mirrors the registry, normaltools.blocks.TEXTURE_FORMATS (kept here so that --help needs no
#: NumPy); tests/test_convert.py checks they agree.
FORMAT_NAMES = (
    "bc5",
    "bc5s",
    "bc3n",
    "bc1",
    "bc7",
    "eac-rg11",
    "astc4x4",
    "bc4",
    "bc4s",
    "rgba8",
    "rg8",
    "rg16",
    "rgba16f",
    "r8",
)
QUALITY_NAMES = ("fast", "normal", "best")
MIP_FILTER_NAMES = ("box", "kaiser")
DEFAULT_FORMAT = "bc5"
#: The --bits a texel format's dtype implies (block formats fix the precision themselves).
_IMPLIED_BITS = {"uint8": "8", "uint16": "16", "float16": "half"}


def add_texture_options(parser, *, border: bool = False) -> None:
    """Add --format, --mips, --quality, --mip-filter, --dds-header and the roughness options."""
    group = parser.add_argument_group("GPU texture outputs (.dds, .ktx2)")
    group.add_argument(
        "--format",
        choices=FORMAT_NAMES,
        default=None,
        help=f"texture format of a .dds/.ktx2 output (default {DEFAULT_FORMAT}); bc5s is "
        "BC5 SNORM, bc3n DXT5nm; bc7, eac-rg11 and astc4x4 need the [formats] extra; "
        "bc4 (BC4 UNORM, [0, 1]), bc4s (SNORM, [-1, 1]) and r8 store one channel "
        "(heights, roughness, AO: convert only)",
    )
    group.add_argument(
        "--mips",
        action="store_true",
        help="write the full mip chain (averages of the unnormalized normals, each level renormalized and encoded)",
    )
    group.add_argument(
        "--quality",
        choices=QUALITY_NAMES,
        default="normal",
        help="block encoder effort (default normal; best takes about twice normal's time)",
    )
    group.add_argument("--mip-filter", choices=MIP_FILTER_NAMES, default="box", help="mip filter (default box)")
    if border:
        group.add_argument(
            "--border",
            choices=tuple(BORDERS),
            default="wrap",
            help="mip filter taps past the edge (default wrap: tileable)",
        )
    group.add_argument(
        "--dds-header",
        choices=("dx10", "legacy"),
        default="dx10",
        help="DDS header: dx10 (default) or the legacy FourCC (ATI2, DXT5, DXT1) for old readers",
    )
    group.add_argument(
        "--roughness",
        type=float,
        default=None,
        metavar="R",
        help="base GGX roughness (alpha): write a roughness mip chain from the normals' spread",
    )
    group.add_argument(
        "--roughness-map",
        metavar="FILE",
        default=None,
        help="base GGX roughness per texel (one-channel image, the normal map's size)",
    )
    group.add_argument(
        "--roughness-out",
        metavar="FILE",
        default=None,
        help="where the roughness chain goes (same container as OUT; default OUT_roughness.EXT)",
    )


def is_texture_path(path) -> bool:
    return Path(path).suffix.lower() in TEXTURE_EXTENSIONS


def roughness_path(args, output) -> Path:
    """Where the roughness chain of ``output`` goes: --roughness-out, else OUT_roughness.EXT."""
    from normaltools.io.textures import default_roughness_path

    return Path(args.roughness_out) if args.roughness_out else default_roughness_path(output)


def resolve_texture_args(
    args, output, *, explicit_encoding, explicit_bits, inputs=(), batch=False, scalar=False
) -> None:
    """Check the texture options against OUT before any work; set ``args.format``.

    ``explicit_encoding`` / ``explicit_bits`` are what the user typed (None when not given): with a
    texture output they must agree with the format, or it is a usage error. ``scalar``: the
    command can write one-channel formats (convert); otherwise they are a usage error.
    """
    from normaltools.blocks import NORMAL_FORMATS, TEXTURE_FORMATS
    from normaltools.errors import UsageError
    from normaltools.io import check_output_path, check_texture_output

    roughness_wanted = args.roughness is not None or args.roughness_map is not None
    if not is_texture_path(output):
        given = [
            name
            for name, value in (
                ("--format", args.format),
                ("--mips", args.mips or None),
                ("--roughness", args.roughness),
                ("--roughness-map", args.roughness_map),
                ("--roughness-out", args.roughness_out),
            )
            if value is not None
        ]
        if given:
            verb = "applies" if len(given) == 1 else "apply"
            raise UsageError(f"{output}: {', '.join(given)} {verb} to .dds and .ktx2 outputs only")
        return
    args.format = args.format or DEFAULT_FORMAT
    spec = TEXTURE_FORMATS[args.format]
    if not spec.normals:
        if not scalar:
            raise UsageError(
                f"--format {args.format} stores one channel, not normals; this command writes normal "
                f"maps ({', '.join(NORMAL_FORMATS)}). To store the heights themselves: "
                f"normaltools convert HEIGHT OUT --format {args.format}"
            )
        typed = [
            name
            for name, value in (
                ("--encoding", explicit_encoding),
                ("--bits", explicit_bits),
                ("--roughness", args.roughness),
                ("--roughness-map", args.roughness_map),
                ("--roughness-out", args.roughness_out),
            )
            if value is not None
        ]
        if typed:
            raise UsageError(
                f"--format {args.format} stores one channel (heights, roughness, AO), not normals; "
                f"{', '.join(typed)} {'applies' if len(typed) == 1 else 'apply'} to normal maps only"
            )
    elif explicit_encoding is not None and explicit_encoding != spec.encoding:
        raise UsageError(
            f"--format {args.format} stores the {spec.encoding} encoding; "
            f"--encoding {explicit_encoding} contradicts it (drop --encoding)"
        )
    implied = None if spec.block else _IMPLIED_BITS[spec.dtype]
    if spec.normals and explicit_bits is not None and explicit_bits != implied:
        fixed = f"{implied} bits" if implied else "its own precision (a block format)"
        raise UsageError(f"--format {args.format} stores {fixed}; --bits {explicit_bits} contradicts it (drop --bits)")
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


def read_roughness_map(path):
    """The --roughness-map image's first channel as GGX α (integers scaled to [0, 1])."""
    import numpy as np

    from normaltools import read_image

    image = read_image(path)
    roughness_map = image[:, :, 0].astype(np.float64)
    if image.dtype.kind == "u":
        roughness_map /= np.iinfo(image.dtype).max
    return roughness_map


def write_texture_output(normals, output, args, *, border: str, inputs=(), backend=None, overwrite=True) -> str:
    """Write ``normals`` (H, W, 3 unit vectors) to ``output`` as the texture options say (and the
    roughness chain, published with it or not at all; ``write_normal_texture``); a summary.
    ``overwrite``: whether OUT and its roughness file may be replaced (the command's rule for OUT:
    a named OUT only with --overwrite; the roughness file beside it follows it)."""
    from normaltools.io import write_normal_texture

    roughness_map = read_roughness_map(args.roughness_map) if args.roughness_map is not None else None
    if args.roughness_wanted:
        inputs = [*inputs, *([args.roughness_map] if args.roughness_map else [])]
    written = write_normal_texture(
        output,
        normals,
        format=args.format,
        quality=args.quality,
        mips=args.mips,
        border=border,
        filter=args.mip_filter,
        legacy_dds=args.dds_header == "legacy",
        roughness=args.roughness,
        roughness_map=roughness_map,
        roughness_path=args.roughness_out,
        inputs=inputs,
        overwrite=overwrite,
        backend=backend,
    )
    return written.summary()


def write_scalar_output(values, output, args, *, inputs=(), backend=None, overwrite=True) -> str:
    """Write one channel ``values`` (H, W) to ``output`` (``write_scalar_texture``); a summary."""
    from normaltools.io import write_scalar_texture

    written = write_scalar_texture(
        output,
        values,
        format=args.format,
        quality=args.quality,
        mips=args.mips,
        border=args.border,
        filter=args.mip_filter,
        legacy_dds=args.dds_header == "legacy",
        inputs=inputs,
        overwrite=overwrite,
        backend=backend,
    )
    return written.summary()


__all__ = [
    "BITS",
    "FORMAT_NAMES",
    "add_texture_options",
    "is_texture_path",
    "read_roughness_map",
    "resolve_texture_args",
    "write_scalar_output",
    "write_texture_output",
]
