"""``normaltools render SCENE OUT``: render a sample scene (or a mesh file) lit in tangent space.

Scenes: wall, two-planes, torus, bump-vs-displaced, mirrored (``--list`` describes them), or a
.glb/.gltf/.obj/.ply file. A PNG is an sRGB picture (tagged so); an EXR holds the linear colours.
For the torus, ``--segments auto`` (the default) chooses the coarsest tessellation whose chord
error stays below half a pixel, prints it and checks it against the exact ray cast;
``--segments NS NT`` fixes it and ``--segments exact`` ray-casts the analytic torus.
Camera and shading conventions: docs/render.md.
"""

from __future__ import annotations

import argparse

from normaltools.choices import LIGHTING_SPACES, NORMALIZATIONS, SCENES, TANGENT_FRAMES

from .options import add_common_options, field_of_view

RENDER_FORMATS = (".png", ".exr")


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "render",
        help="render a sample scene or a mesh with a normal map (ray cast, tangent-space shading)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  normaltools render torus torus.png --size 512 512 --shadows\n"
        "  normaltools render two-planes planes.png --normal-map brick_normal.png\n"
        "  normaltools render bump-vs-displaced pair.png --height samples/brick.png --displace 0.25 --shadows\n"
        "  normaltools render model.glb model.exr --normal-map model_normal.png --eye 0 1 3",
    )
    parser.add_argument("scene", metavar="SCENE", nargs="?", help="a scene name or a mesh file")
    parser.add_argument("out", metavar="OUT", nargs="?", help="output picture: .png (sRGB) or .exr (linear)")
    parser.add_argument("--list", action="store_true", help="list the scenes and exit")
    parser.add_argument(
        "--size",
        type=int,
        nargs=2,
        default=(512, 512),
        metavar=("W", "H"),
        help="image size in pixels (default 512 512; side-by-side scenes are W wide each)",
    )
    parser.add_argument("--eye", type=float, nargs=3, metavar=("X", "Y", "Z"), help="camera position")
    parser.add_argument("--target", type=float, nargs=3, metavar=("X", "Y", "Z"), help="point looked at")
    parser.add_argument("--up", type=float, nargs=3, metavar=("X", "Y", "Z"), help="up direction")
    parser.add_argument(
        "--fov", type=field_of_view, metavar="DEG", help="vertical field of view in degrees, between 0 and 180"
    )
    parser.add_argument(
        "--light",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="point light position (or, with --directional, the direction towards the light)",
    )
    parser.add_argument("--directional", action="store_true", help="the light is directional")
    parser.add_argument("--normal-map", metavar="F", help="tangent-space normal map (OpenGL reading, v up)")
    parser.add_argument("--height", metavar="F", help="height map: displaces the torus (with --displace)")
    parser.add_argument("--displace", type=float, metavar="K", help="displacement of height 1 (with --height)")
    parser.add_argument("--ambient", type=float, default=0.1, help="ambient weight (default 0.1)")
    parser.add_argument("--diffuse", type=float, default=0.8, help="diffuse weight (default 0.8)")
    parser.add_argument("--specular", type=float, default=0.5, help="specular weight (default 0.5)")
    parser.add_argument("--shininess", type=float, default=32.0, metavar="K", help="Blinn exponent (default 32)")
    parser.add_argument(
        "--tangents", choices=tuple(TANGENT_FRAMES), default="analytic", help="torus vertex frames (default analytic)"
    )
    parser.add_argument(
        "--normalize",
        choices=tuple(NORMALIZATIONS),
        default="math",
        help="normalize l and h by normalize() (default) or a 64² normalization cube map",
    )
    parser.add_argument(
        "--lighting",
        choices=tuple(LIGHTING_SPACES),
        default="world",
        help="light in world space (default, exact) or in tangent space (the notes' way)",
    )
    parser.add_argument("--supersample", type=int, default=1, metavar="N", help="N×N samples per pixel")
    parser.add_argument("--shadows", action="store_true", help="cast shadow rays")
    parser.add_argument(
        "--segments",
        nargs="+",
        default=["auto"],
        metavar="auto|exact|NS NT",
        help="torus tessellation: auto (default), exact (analytic ray cast) or NS NT",
    )
    add_common_options(parser)
    parser.set_defaults(run=run)
    return parser


def _segments(values):
    from normaltools.errors import UsageError

    if len(values) == 1 and values[0] in ("auto", "exact"):
        return values[0]
    try:
        segments = tuple(int(v) for v in values)
    except ValueError:
        segments = ()
    if len(segments) != 2:
        raise UsageError(f"--segments takes auto, exact or two whole numbers NS NT, not {' '.join(values)}")
    return segments


def read_normal_map(path, **compute):
    """A normal map file → decoded (H, W, 3) float32 vectors (first three channels)."""
    from normaltools.codec import decode_normals
    from normaltools.errors import InvalidDataError
    from normaltools.io import read_image

    from .options import naming

    pixels = read_image(path)
    if pixels.shape[2] < 3:
        raise InvalidDataError(f"{path}: a normal map needs three channels, this image has {pixels.shape[2]}")
    with naming(path):
        return decode_normals(pixels[:, :, :3], **compute)


def write_picture(path, image, *, inputs=(), overwrite=True, transaction=None):
    """PNG: sRGB 8-bit, tagged; EXR: linear float (``overwrite``, ``transaction`` as for
    ``write_image``)."""
    import numpy as np

    from normaltools.io import write_image
    from normaltools.render import encode_srgb

    if str(path).lower().endswith(".png"):
        return write_image(
            path,
            encode_srgb(image),
            inputs=inputs,
            attributes={"oiio:ColorSpace": "sRGB"},
            overwrite=overwrite,
            transaction=transaction,
        )
    return write_image(path, np.asarray(image, np.float32), inputs=inputs, overwrite=overwrite, transaction=transaction)


def run(args) -> int:
    from pathlib import Path

    from normaltools.errors import UsageError

    if args.list:
        from normaltools.render import SCENES as listed  # with the line for mesh files

        for name, text in listed.items():
            print(f"{name:20s} {text}")
        return 0
    if args.scene is None or args.out is None:
        raise UsageError("give SCENE and OUT (or --list)")
    out = Path(args.out)
    if out.suffix.lower() not in RENDER_FORMATS:
        raise UsageError(f"{out}: renders are written as {' or '.join(RENDER_FORMATS)}")
    from normaltools.io.mesh import MESH_FORMATS

    mesh_file = Path(args.scene).suffix.lower() in MESH_FORMATS
    if not mesh_file and args.scene not in SCENES:
        raise UsageError(
            f"unknown scene {args.scene!r}; choose one of {', '.join(SCENES)} or a mesh file (--list describes them)"
        )
    if (args.height is None) != (args.displace is None):
        raise UsageError("--height and --displace go together: give both, or neither")
    if args.height is not None and args.scene not in ("torus", "bump-vs-displaced"):
        raise UsageError("--height/--displace apply to the torus and bump-vs-displaced scenes")
    if args.supersample < 1 or args.supersample > 16:
        raise UsageError(f"--supersample must lie in 1..16, not {args.supersample}")
    segments = _segments(args.segments)
    inputs = [p for p in (args.normal_map, args.height, args.scene if mesh_file else None) if p is not None]
    from normaltools.io import check_output_path

    check_output_path(out, inputs=inputs)
    if out.is_file() and not args.overwrite:
        raise UsageError(f"{out} exists; add --overwrite to replace it")

    from normaltools.render import build_scene, render, side_by_side
    from normaltools.shading import Material

    compute = {"backend": args.backend}
    if segments == "exact" and args.height is not None and args.scene == "torus":
        raise UsageError("--segments exact draws the undisplaced analytic torus; give NS NT or auto")
    material = Material(ambient=args.ambient, diffuse=args.diffuse, specular=args.specular, shininess=args.shininess)
    normal_map = read_normal_map(args.normal_map, **compute) if args.normal_map else None
    height = None
    if args.height is not None:
        from normaltools.height import height_from_image
        from normaltools.io import read_image

        height = height_from_image(read_image(args.height))
    built = build_scene(
        args.scene,
        size=tuple(args.size),
        material=material,
        normal_map=normal_map,
        eye=args.eye,
        target=args.target,
        up=args.up,
        fov=args.fov,
        light=args.light,
        directional=args.directional,
        tangents=args.tangents,
        segments=segments,
        height=height,
        displace=args.displace,
        **compute,
    )
    scenes = built.scenes
    report = []
    if built.folded_vertices is not None:
        report.append(f"displaced by {args.displace:g}·h ({built.folded_vertices} folded vertices)")
    if built.tessellation is not None:
        chosen, epsilon, fine, check = built.tessellation
        report.append(
            f"segments auto: {chosen[0]} × {chosen[1]} ({2 * chosen[0] * chosen[1]:,} triangles, chord error "
            f"≤ {epsilon:.3g} = ½ pixel; {2 * fine[0] * fine[1] / (2 * chosen[0] * chosen[1]):.0f}× fewer than "
            f"{2 * fine[0] * fine[1]:,} at tolerance 0.001); checked against the exact torus: "
            f"≤ {check.max_pixels:.2f} px off, {check.off_silhouette} pixels differ away from the silhouette"
        )

    renders = [
        render(
            s,
            supersample=args.supersample,
            lighting=args.lighting,
            normalize=args.normalize,
            shadows=args.shadows,
            **compute,
        )
        for s in scenes
    ]
    image = side_by_side([r.image for r in renders])
    write_picture(out, image, inputs=inputs, overwrite=args.overwrite)  # checked again when publishing
    if not args.quiet:
        triangles = sum(s.triangle_count for s in scenes)
        report.append(
            f"{image.shape[1]}×{image.shape[0]}, {triangles:,} triangles"
            + (" (exact torus)" if segments == "exact" and args.scene == "torus" else "")
        )
        for line in report:
            print(line)
        print(f"wrote {out}")
    return 0
