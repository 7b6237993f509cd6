"""``normaltools torus``: a tessellated torus with normals, tangents and uv, optionally displaced by
a height map, written as glTF 2.0 (.glb, .gltf), OBJ or PLY.

With ``--tolerance`` (the default, 0.001) it chooses the fewest segments keeping the mesh within
that distance of the true surface, and prints the segment counts, the measured largest distance
and the vertex count. ``--height H --displace K`` moves the vertices by K·h along the normal;
``--bump-out`` writes the undisplaced twin carrying the same height map as a normal map.
"""

from __future__ import annotations

import argparse

from normaltools.choices import CHANNELS, TANGENT_FRAMES, TORUS_NORMALS

from .options import add_common_options, positive_int


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "torus",
        help="write a tessellated (optionally displaced) torus with tangent frames",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  normaltools torus torus.glb --tolerance 0.0005\n"
        "  normaltools torus torus.obj --major 2 --minor 0.5 --segments 64 32 --uv-scale 4 1\n"
        "  normaltools torus rock.glb --height rock.png --displace 0.02 --uv-scale 4 1 --bump-out rock_bump.glb",
    )
    parser.add_argument("out", metavar="OUT", help="output mesh: .glb, .gltf, .obj or .ply")
    parser.add_argument(
        "--major",
        type=float,
        default=1.0,
        metavar="M",
        help="distance from the centre of the hole to the centre of the tube (default 1)",
    )
    parser.add_argument("--minor", type=float, default=0.25, metavar="N", help="tube radius (default 0.25)")
    size = parser.add_mutually_exclusive_group()
    size.add_argument(
        "--tolerance",
        type=float,
        default=None,
        metavar="EPS",
        help="largest distance from the mesh to the true torus (default 0.001)",
    )
    size.add_argument(
        "--segments",
        type=int,
        nargs=2,
        default=None,
        metavar=("NS", "NT"),
        help="segments around the ring and around the tube",
    )
    parser.add_argument(
        "--uv-scale",
        type=float,
        nargs=2,
        default=(1.0, 1.0),
        metavar=("A", "B"),
        help="uv = (A·s, B·t): the texture repeats A times around, B times across (default 1 1; negative mirrors)",
    )
    parser.add_argument("--height", metavar="H", help="height map to displace the surface with")
    parser.add_argument(
        "--displace",
        type=float,
        default=None,
        metavar="K",
        help="displacement of height 1 along the normal, in mesh units (needs --height)",
    )
    parser.add_argument(
        "--channel",
        choices=tuple(CHANNELS),
        default="luminance",
        help="which channel of a colour height map is the height (default luminance)",
    )
    parser.add_argument(
        "--no-prefilter", action="store_true", help="sample the height map without blurring it to the vertex spacing"
    )
    parser.add_argument(
        "--normals",
        choices=tuple(TORUS_NORMALS),
        default="exact",
        help="displaced normals: the closed form (default) or face averages",
    )
    parser.add_argument("--normal-map", metavar="NM", help="PNG/JPEG normal map to attach (glTF normalTexture)")
    parser.add_argument(
        "--bump-out",
        metavar="BUMP",
        help="also write the undisplaced torus with the height map as a normal map "
        "(glTF; needs --height and --displace)",
    )
    parser.add_argument(
        "--tangents",
        choices=tuple(TANGENT_FRAMES),
        default="analytic",
        help="analytic frame of the (displaced) torus (default), Lengyel's method "
        "on the mesh, welded across the seams, or MikkTSpace (vertices split where "
        "corners get different tangents)",
    )
    parser.add_argument(
        "--max-pixels",
        type=positive_int,
        default=None,
        metavar="N",
        help="refuse a --height or --normal-map image of more than N pixels (default: "
        "what the memory available holds, or $NORMALTOOLS_MAX_PIXELS)",
    )
    add_common_options(
        parser, overwrite_help="replace an existing OUT or BUMP (without it an existing file is an error)"
    )
    parser.set_defaults(run=run)
    return parser


def run(args) -> int:
    from pathlib import Path

    from normaltools.errors import UsageError
    from normaltools.io import check_output_path, publication, read_image
    from normaltools.io.mesh import MESH_FORMATS, write_mesh
    from normaltools.torus import measure_torus_error, tessellate_torus

    out = Path(args.out)
    if out.suffix.lower() not in MESH_FORMATS:
        raise UsageError(f"{out}: the output must end in one of {', '.join(MESH_FORMATS)}")
    if (args.height is None) != (args.displace is None):
        raise UsageError("--height and --displace go together: give both, or neither")
    if args.bump_out is not None:
        if args.height is None:
            raise UsageError("--bump-out needs --height and --displace")
        if Path(args.bump_out).suffix.lower() not in (".glb", ".gltf"):
            raise UsageError(f"{args.bump_out}: --bump-out must be glTF (.glb or .gltf) to carry the normal map")
    inputs = [path for path in (args.height, args.normal_map) if path is not None]
    # Both outputs are checked before any work, so that a command that fails writes nothing.
    check_output_path(out, inputs=inputs, overwrite=args.overwrite)
    if args.bump_out is not None:
        if Path(args.bump_out).resolve() == out.resolve():
            raise UsageError(
                f"{args.bump_out}: --bump-out is the same file as OUT; give the undisplaced twin another name"
            )
        check_output_path(args.bump_out, inputs=inputs + [out], overwrite=args.overwrite)
    tolerance = args.tolerance if args.segments is None and args.tolerance is not None else None
    if args.segments is None and tolerance is None:
        tolerance = 0.001
    compute = {"backend": args.backend}

    mesh = tessellate_torus(
        args.major, args.minor, tolerance=tolerance, segments=args.segments, uv_scale=args.uv_scale, **compute
    )
    error = measure_torus_error(mesh)
    report = [
        f"segments {mesh.segments[0]} × {mesh.segments[1]} (around the ring × around the tube)",
        f"max distance to the torus {error.max_distance:.3g}" + _against(error.max_distance, tolerance),
        f"{mesh.vertex_count:,} vertices, {mesh.triangle_count:,} triangles",
    ]
    output_mesh = mesh
    pair = None
    if args.height is not None:
        from normaltools.displacement import bump_and_displacement, displace_torus
        from normaltools.height import height_from_image

        height = height_from_image(read_image(args.height, max_pixels=args.max_pixels), channel=args.channel)
        if args.bump_out is not None:
            pair = bump_and_displacement(mesh, height, scale=args.displace, prefilter=not args.no_prefilter, **compute)
            displaced = pair.displaced
        else:
            displaced = displace_torus(mesh, height, scale=args.displace, prefilter=not args.no_prefilter, **compute)
        output_mesh = displaced.mesh
        if args.normals == "averaged":
            from normaltools.frames import orthogonalize_tangents

            tangents, _ = orthogonalize_tangents(output_mesh.tangents, displaced.averaged_normals)
            output_mesh = output_mesh.replace(normals=displaced.averaged_normals, tangents=tangents)
        report.append(
            f"displaced by {args.displace:g}·h: |k·h| up to {abs(displaced.displacement).max():.3g}, "
            f"{displaced.folded_count} folded vertices"
        )
    if args.tangents == "lengyel":
        output_mesh, frames = output_mesh.with_lengyel_tangents(weld=output_mesh.weld, **compute)
        report.append(
            f"Lengyel tangents: {frames.fallback_count} fallback frames, {frames.mirrored_count} mirrored-uv vertices"
        )
    elif args.tangents == "mikktspace":
        from normaltools.mikktspace import mikktspace_mesh

        before = output_mesh.vertex_count
        output_mesh, _, frames = mikktspace_mesh(output_mesh, **compute)
        report.append(
            f"MikkTSpace tangents: {output_mesh.vertex_count - before} vertices split, "
            f"{frames.count(1)} corners without contribution"
        )

    written = [str(out)]
    # Both outputs are one transaction: published together once both are written and verified.
    with publication() as transaction:
        write_mesh(
            out,
            output_mesh,
            normal_texture=args.normal_map,
            inputs=inputs,
            max_pixels=args.max_pixels,
            overwrite=args.overwrite,
            transaction=transaction,
        )
        if pair is not None:
            from normaltools.codec import encode_normals

            encoded = encode_normals(pair.normal_map, encoding="rgb", bits=8, **compute)
            write_mesh(
                args.bump_out,
                pair.bump_mesh,
                normal_texture=encoded,
                inputs=inputs + [out],
                overwrite=args.overwrite,
                transaction=transaction,
            )
            written.append(f"{args.bump_out} (undisplaced, with the height map as its normal map)")
    if not args.quiet:
        print("; ".join(report))
        print("wrote " + ", ".join(written))
    return 0


def _against(distance, tolerance) -> str:
    """The tolerance beside the measured distance, saying honestly whether it was met."""
    if tolerance is None:
        return ""
    if distance <= tolerance:
        return f" (tolerance {tolerance:g})"
    return f" (ABOVE the tolerance {tolerance:g}: float32 positions round by that much)"
