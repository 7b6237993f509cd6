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

from .options import add_common_options, field_of_view

SCENE_NAMES = ("wall", "two-planes", "torus", "bump-vs-displaced", "mirrored")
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
    parser.add_argument("--size", type=int, nargs=2, default=(512, 512), metavar=("W", "H"),
                        help="image size in pixels (default 512 512; side-by-side scenes are W wide each)")
    parser.add_argument("--eye", type=float, nargs=3, metavar=("X", "Y", "Z"), help="camera position")
    parser.add_argument("--target", type=float, nargs=3, metavar=("X", "Y", "Z"), help="point looked at")
    parser.add_argument("--up", type=float, nargs=3, metavar=("X", "Y", "Z"), help="up direction")
    parser.add_argument("--fov", type=field_of_view, metavar="DEG",
                        help="vertical field of view in degrees, between 0 and 180")
    parser.add_argument("--light", type=float, nargs=3, metavar=("X", "Y", "Z"),
                        help="point light position (or, with --directional, the direction towards the light)")
    parser.add_argument("--directional", action="store_true", help="the light is directional")
    parser.add_argument("--normal-map", metavar="F", help="tangent-space normal map (OpenGL reading, v up)")
    parser.add_argument("--height", metavar="F", help="height map: displaces the torus (with --displace)")
    parser.add_argument("--displace", type=float, metavar="K", help="displacement of height 1 (with --height)")
    parser.add_argument("--ambient", type=float, default=0.1, help="ambient weight (default 0.1)")
    parser.add_argument("--diffuse", type=float, default=0.8, help="diffuse weight (default 0.8)")
    parser.add_argument("--specular", type=float, default=0.5, help="specular weight (default 0.5)")
    parser.add_argument("--shininess", type=float, default=32.0, metavar="K", help="Blinn exponent (default 32)")
    parser.add_argument("--tangents", choices=("analytic", "lengyel", "mikktspace"), default="analytic",
                        help="torus vertex frames (default analytic)")
    parser.add_argument("--normalize", choices=("math", "cubemap"), default="math",
                        help="normalize l and h by normalize() (default) or a 64² normalization cube map")
    parser.add_argument("--lighting", choices=("world", "tangent"), default="world",
                        help="light in world space (default, exact) or in tangent space (the notes' way)")
    parser.add_argument("--supersample", type=int, default=1, metavar="N", help="N×N samples per pixel")
    parser.add_argument("--shadows", action="store_true", help="cast shadow rays")
    parser.add_argument("--segments", nargs="+", default=["auto"], metavar="auto|exact|NS NT",
                        help="torus tessellation: auto (default), exact (analytic ray cast) or NS NT")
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
        return write_image(path, encode_srgb(image), inputs=inputs, attributes={"oiio:ColorSpace": "sRGB"},
                           overwrite=overwrite, transaction=transaction)
    return write_image(path, np.asarray(image, np.float32), inputs=inputs, overwrite=overwrite,
                       transaction=transaction)


def run(args) -> int:
    from pathlib import Path

    from normaltools.errors import UsageError

    if args.list:
        from normaltools.render import SCENES

        for name, text in SCENES.items():
            print(f"{name:20s} {text}")
        return 0
    if args.scene is None or args.out is None:
        raise UsageError("give SCENE and OUT (or --list)")
    out = Path(args.out)
    if out.suffix.lower() not in RENDER_FORMATS:
        raise UsageError(f"{out}: renders are written as {' or '.join(RENDER_FORMATS)}")
    from normaltools.io.mesh import MESH_FORMATS

    mesh_file = Path(args.scene).suffix.lower() in MESH_FORMATS
    if not mesh_file and args.scene not in SCENE_NAMES:
        raise UsageError(f"unknown scene {args.scene!r}; choose one of {', '.join(SCENE_NAMES)} or a mesh file "
                         "(--list describes them)")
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

    from normaltools.raycast import Camera
    from normaltools.render import scenes as library
    from normaltools.render import render, side_by_side
    from normaltools.shading import Light, Material

    compute = {"backend": args.backend}
    size = tuple(args.size)
    material = Material(ambient=args.ambient, diffuse=args.diffuse, specular=args.specular, shininess=args.shininess)
    normal_map = read_normal_map(args.normal_map, **compute) if args.normal_map else None
    report = []
    kwargs = {"size": size, "material": material}

    def camera_for(default: Camera) -> Camera:
        return Camera(eye=args.eye or default.eye, target=args.target or default.target, up=args.up or default.up,
                      fov=default.fov if args.fov is None else args.fov, width=size[0], height=size[1])

    if args.scene == "wall":
        scenes = [library.wall_scene(normal_map=normal_map, **kwargs)]
    elif args.scene == "two-planes":
        scenes = list(library.two_planes_scenes(normal_map=normal_map, **kwargs))
    elif args.scene == "mirrored":
        scenes = list(library.mirrored_scenes(normal_map=normal_map, **kwargs))
    elif args.scene == "torus":
        camera = camera_for(library.torus_camera(size))
        scene = library.torus_scene(segments=segments, tangents=args.tangents, normal_map=normal_map,
                                    camera=camera, **kwargs, **compute)
        if args.height is not None:
            from normaltools.displacement import displace_torus
            from normaltools.height import height_from_image
            from normaltools.io import read_image

            if segments == "exact":
                raise UsageError("--segments exact draws the undisplaced analytic torus; give NS NT or auto")
            displaced = displace_torus(scene.surface, height_from_image(read_image(args.height)),
                                       scale=args.displace, **compute)
            scene = scene.replace(surface=displaced.mesh)
            report.append(f"displaced by {args.displace:g}·h ({displaced.folded_count} folded vertices)")
        if segments == "auto":
            from normaltools.torus import torus_segments_for_tolerance

            chosen, epsilon = library.torus_segments_for_camera(camera, library.TORUS["major"], library.TORUS["minor"])
            fine = torus_segments_for_tolerance(library.TORUS["major"], library.TORUS["minor"], 0.001)
            check = library.verify_torus_tessellation(library.torus_mesh(chosen, **compute), camera, **compute)
            report.append(
                f"segments auto: {chosen[0]} × {chosen[1]} ({2 * chosen[0] * chosen[1]:,} triangles, chord error "
                f"≤ {epsilon:.3g} = ½ pixel; {2 * fine[0] * fine[1] / (2 * chosen[0] * chosen[1]):.0f}× fewer than "
                f"{2 * fine[0] * fine[1]:,} at tolerance 0.001); checked against the exact torus: "
                f"≤ {check.max_pixels:.2f} px off, {check.off_silhouette} pixels differ away from the silhouette")
        scenes = [scene]
    elif args.scene == "bump-vs-displaced":
        height = None
        if args.height is not None:
            from normaltools.height import height_from_image
            from normaltools.io import read_image

            height = height_from_image(read_image(args.height))
        extra = {} if segments in ("auto", "exact") else {"segments": segments}
        scenes = list(library.bump_vs_displaced_scenes(height=height, scale=args.displace or 0.25,
                                                       camera=camera_for(library.torus_camera(size)),
                                                       **extra, **kwargs, **compute))
    else:
        from normaltools.io import read_mesh

        from normaltools.errors import InvalidDataError

        mesh = read_mesh(args.scene).mesh
        try:
            scene = library.mesh_scene(mesh, normal_map=normal_map, **kwargs, **compute)
        except InvalidDataError as error:  # name the file the problem is in
            raise InvalidDataError(f"{args.scene}: {error}") from None
        scenes = [scene.replace(camera=camera_for(scene.camera))]
    if args.light is not None:
        light = Light(tuple(args.light), directional=args.directional)
        scenes = [s.replace(light=light) for s in scenes]
    elif args.directional:
        scenes = [s.replace(light=Light(s.light.position, directional=True)) for s in scenes]
    if args.scene != "torus" and not mesh_file and args.scene != "bump-vs-displaced":
        scenes = [s.replace(camera=camera_for(s.camera)) for s in scenes]

    renders = [render(s, supersample=args.supersample, lighting=args.lighting, normalize=args.normalize,
                      shadows=args.shadows, **compute) for s in scenes]
    image = side_by_side([r.image for r in renders])
    write_picture(out, image, inputs=inputs, overwrite=args.overwrite)  # checked again when publishing
    if not args.quiet:
        triangles = sum(s.triangle_count for s in scenes)
        report.append(f"{image.shape[1]}×{image.shape[0]}, {triangles:,} triangles"
                      + (" (exact torus)" if segments == "exact" and args.scene == "torus" else ""))
        for line in report:
            print(line)
        print(f"wrote {out}")
    return 0
