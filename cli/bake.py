"""``normaltools bake``: bake a detailed mesh's normals into a normal map of a simpler one.

For every texel of LOW's uv islands a ray runs from --front above LOW's surface inward to --rear
below it (or from the --cage mesh inward); the first hit on HIGH gives the normal, expressed in
LOW's per-pixel tangent frame (MikkTSpace by default: render the map with the same basis) or left
in object space. Texels whose rays miss HIGH hold the flat normal and are counted; --padding
texels around the islands copy their nearest covered texel. --height-out writes the signed hit
distance (float: .exr or .tif). Meshes: glTF (.glb, .gltf), OBJ, PLY.
"""

from __future__ import annotations

import argparse

from normaltools.choices import BAKE_SPACES, BAKE_TANGENTS, BITS, Y_CONVENTIONS

from .options import add_common_options, output_bits, positive_int


def add_options(parser):
    """The options ``bake`` and ``bake-torus`` share."""
    parser.add_argument(
        "--size", type=positive_int, default=1024, metavar="N", help="map width and height (default 1024)"
    )
    parser.add_argument(
        "--tangents",
        choices=tuple(BAKE_TANGENTS),
        default="mikktspace",
        help="tangent basis of the map (default mikktspace; render with the same)",
    )
    parser.add_argument(
        "--space", choices=tuple(BAKE_SPACES), default="tangent", help="tangent-space (default) or object-space normals"
    )
    parser.add_argument(
        "--supersample", type=positive_int, default=1, metavar="N", help="N×N rays per texel, averaged (default 1)"
    )
    parser.add_argument(
        "--padding",
        type=int,
        default=4,
        metavar="P",
        help="texels of dilation around the uv islands (default 4; 0 for none)",
    )
    parser.add_argument(
        "--y",
        choices=tuple(Y_CONVENTIONS),
        default="opengl",
        help="green convention of a tangent-space map (default opengl)",
    )
    parser.add_argument(
        "--bits",
        choices=tuple(BITS),
        default=None,
        help="storage of OUT (default 8 for PNG/JPEG, else what the format holds)",
    )
    parser.add_argument(
        "--height-out",
        metavar="H",
        default=None,
        help="also write the signed hit distance as a float image (.exr or .tif)",
    )
    add_common_options(parser, overwrite_help="replace existing outputs (without it an existing file is an error)")


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "bake",
        help="bake a high mesh's normals into a low mesh's normal map",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  normaltools bake low.glb high.glb normal.png --size 2048 --front 0.02 --rear 0.02\n"
        "  normaltools bake low.obj high.ply normal.exr --cage cage.obj --space object --bits float\n"
        "  normaltools bake low.glb high.glb normal.png --supersample 2 --height-out height.exr",
    )
    parser.add_argument(
        "low",
        metavar="LOW",
        help="the mesh the map is for (needs uv); without normals it gets smooth ones, area-weighted "
        "with the vertices at one position welded (so uv seams do not crack)",
    )
    parser.add_argument("high", metavar="HIGH", help="the detailed mesh (its normals, if missing, as LOW's)")
    parser.add_argument("output", metavar="OUT", help="the normal map")
    distance = parser.add_argument_group("ray distances (default: 2% of LOW's bounding-box diagonal each)")
    distance.add_argument("--front", type=float, default=None, metavar="D", help="rays start D above LOW")
    distance.add_argument("--rear", type=float, default=None, metavar="D", help="rays end D below LOW")
    distance.add_argument(
        "--cage",
        metavar="CAGE",
        default=None,
        help="rays start on this mesh (LOW's vertices pushed out; not with --front)",
    )
    add_options(parser)
    parser.set_defaults(run=run)
    return parser


def check_outputs(args, inputs):
    """Every output checked before any work: formats, bits, existing files, inputs untouched."""
    from pathlib import Path

    import numpy as np

    from normaltools.errors import UsageError
    from normaltools.io import WRITABLE_DTYPES, check_output_path, same_file

    if args.padding < 0:
        raise UsageError(f"--padding must be 0 or more, not {args.padding}")
    if args.space == "object" and args.y != "opengl":
        raise UsageError("--y applies to tangent-space maps; an object-space map has no green convention")
    allowed = WRITABLE_DTYPES.get(Path(args.output).suffix.lower(), ())
    wanted = {"8": np.uint8, "16": np.uint16, "half": np.float16, "float": np.float32}[args.bits or "8"]
    if args.bits is not None and allowed and np.dtype(wanted).name not in allowed:
        raise UsageError(f"{args.output}: this format cannot store --bits {args.bits}; it holds {', '.join(allowed)}")
    bits = output_bits(args.output, wanted, inputs=inputs, overwrite=args.overwrite)
    if args.height_out is not None:
        height_allowed = WRITABLE_DTYPES.get(Path(args.height_out).suffix.lower(), ())
        if "float32" not in height_allowed:
            raise UsageError(f"{args.height_out}: --height-out is written as float; use .exr or .tif")
        if same_file(args.height_out, args.output) or Path(args.height_out).resolve() == Path(args.output).resolve():
            raise UsageError(f"{args.height_out}: --height-out is the same file as OUT")
        check_output_path(args.height_out, inputs=inputs + [args.output], overwrite=args.overwrite, dtype="float32")
    return bits


def progress_bar(args, total_texels):
    """A tqdm progress callback on a terminal for bakes of a million rays or more, else None."""
    import sys

    if args.quiet or not sys.stderr.isatty() or total_texels < (1 << 20):
        return None, None
    from tqdm import tqdm

    bar = tqdm(total=total_texels, unit="ray", unit_scale=True, file=sys.stderr, leave=False)

    def update(done, total):
        bar.total = total
        bar.update(done - bar.n)

    return update, bar


def bake_and_write(args, low, high, *, cage=None, front=None, rear=None, inputs, bits, report):
    """Bake, encode and write OUT (and --height-out) in one publication transaction."""
    import numpy as np

    from normaltools.bake import bake_normals
    from normaltools.codec import encode_normals
    from normaltools.io import publication, write_image

    update, bar = progress_bar(args, (args.size * args.supersample) ** 2)
    try:
        result = bake_normals(
            low,
            high,
            args.size,
            tangents=args.tangents,
            front=front,
            rear=rear,
            cage=cage,
            space=args.space,
            supersample=args.supersample,
            padding=args.padding,
            progress=update,
            backend=args.backend,
        )
    finally:
        if bar is not None:
            bar.close()
    normals = result.normals
    if args.space == "tangent" and args.y == "directx":
        normals = normals * np.array([1, -1, 1], np.float32)
    pixels = encode_normals(normals, encoding="rgb", bits=bits, backend=args.backend)
    written = [str(args.output)]
    with publication() as transaction:
        write_image(args.output, pixels, inputs=inputs, overwrite=args.overwrite, transaction=transaction)
        if args.height_out is not None:
            write_image(
                args.height_out,
                result.height,
                inputs=inputs + [args.output],
                overwrite=args.overwrite,
                transaction=transaction,
            )
            written.append(f"{args.height_out} (hit distance)")
    if not args.quiet:
        covered = int(result.covered.sum())
        report.append(
            f"{args.size}×{args.size} {args.space}-space ({args.tangents}), "
            f"{covered:,} covered texels, {result.missed_count:,} missed"
        )
        print("; ".join(report))
        print("wrote " + ", ".join(written))
    return 0


def run(args) -> int:
    from normaltools.errors import UsageError
    from normaltools.io import read_mesh

    if args.cage is not None and args.front is not None:
        raise UsageError("give --cage or --front, not both (--rear applies to both)")
    inputs = [path for path in (args.low, args.high, args.cage) if path is not None]
    bits = check_outputs(args, inputs)
    from normaltools.bake import check_bake_mesh

    from .options import naming

    meshes = {}
    for role, path in (("low", args.low), ("high", args.high), ("cage", args.cage)):
        if path is not None:
            meshes[role] = read_mesh(path).mesh
            with naming(path):  # what makes a mesh unbakeable, said with its file's name
                check_bake_mesh(meshes[role], role)
    low, high, cage = meshes["low"], meshes["high"], meshes.get("cage")
    report = [f"low {low.triangle_count:,} triangles, high {high.triangle_count:,} triangles"]
    return bake_and_write(
        args, low, high, cage=cage, front=args.front, rear=args.rear, inputs=inputs, bits=bits, report=report
    )
