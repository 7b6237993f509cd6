"""``normaltools preview MAP [OUT]``: a normal map lit on a plane, a sphere and a torus, one picture.

By default the picture has two columns, the map read as OpenGL (green up, left) and as DirectX
(green down, right), each captioned so in its top corner, with the plane, the sphere and the
torus from top to bottom: the
reading whose bumps look raised under the light (upper right) is the map's convention.
``--y`` shows one reading. A one-channel image is taken as a height map and converted on the fly
(``--height`` forces that reading of any image). OUT defaults to MAP_preview.png (replaced if it
exists). ``--light-orbit N`` writes N frames OUT_0000.png … with the light turning once around
the view axis; with ``--apng`` the N frames go into OUT itself, one animated PNG (APNG, played
in a loop, ``--frame-ms`` each).
"""

from __future__ import annotations

import argparse

from normaltools.choices import PREVIEW_READINGS

from .options import add_common_options, add_strict_option


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "preview",
        help="look at a normal map lit on a plane, a sphere and a torus (OpenGL and DirectX readings)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  normaltools preview brick_normal.png\n"
        "  normaltools preview rock_normal.png rock_check.png --y directx\n"
        "  normaltools preview samples/brick.png --height --strength 4 --light-orbit 24\n"
        "  normaltools preview brick_normal.png orbit.png --light-orbit 36 --apng",
    )
    parser.add_argument("map", metavar="MAP", help="normal map (or height map) image")
    parser.add_argument("out", metavar="OUT", nargs="?", help="output PNG (default MAP_preview.png)")
    parser.add_argument(
        "--y",
        choices=tuple(PREVIEW_READINGS),
        default="both",
        help="which reading of the green channel to show (default both, side by side)",
    )
    parser.add_argument("--height", action="store_true", help="read MAP as a height map")
    parser.add_argument(
        "--strength",
        type=float,
        default=2.0,
        help="height-map strength for the conversion (default 2; see height2normal)",
    )
    parser.add_argument("--size", type=int, default=192, metavar="S", help="size of each object's panel (default 192)")
    parser.add_argument("--light-orbit", type=int, default=0, metavar="N", help="write N frames, the light orbiting")
    parser.add_argument(
        "--apng",
        action="store_true",
        help="with --light-orbit: write the frames as one animated PNG OUT (not OUT_0000.png …)",
    )
    parser.add_argument(
        "--frame-ms",
        type=int,
        default=80,
        metavar="MS",
        help="with --apng: how long each frame shows, in milliseconds (default 80)",
    )
    add_common_options(parser, overwrite_help="replace an existing OUT named on the command line")
    add_strict_option(parser)
    parser.set_defaults(run=run)
    return parser


#: The caption of each reading's column in a picture of both.
READING_CAPTIONS = {"opengl": "OpenGL (green up)", "directx": "DirectX (green down)"}


def preview_picture(normal_map, *, readings, size, light=None, **compute):
    """The linear preview image: one column per reading, plane / sphere / torus from the top;
    with both readings each column is captioned with its own."""
    import numpy as np

    from normaltools.render import preview_scenes, render
    from normaltools.render.captions import caption

    columns = []
    for reading in readings:
        flipped = normal_map * np.array([1, -1, 1], np.float32) if reading == "directx" else normal_map
        scenes = preview_scenes(flipped, size=size, light=light)
        column = np.concatenate([render(s, **compute).image for s in scenes], axis=0)
        columns.append(caption(column[:size], READING_CAPTIONS[reading]) if len(readings) > 1 else column[:size])
        columns[-1] = np.concatenate([columns[-1], column[size:]], axis=0)
    gap = np.full((columns[0].shape[0], max(2, size // 48), 3), 0.25, np.float32)
    parts = []
    for index, column in enumerate(columns):
        if index:
            parts.append(gap)
        parts.append(column)
    return np.concatenate(parts, axis=1)


def run(args) -> int:
    import sys
    from pathlib import Path

    import numpy as np

    from normaltools.errors import UsageError
    from normaltools.io import check_output_path, publication, read_image

    source = Path(args.map)
    explicit = args.out is not None
    out = Path(args.out) if explicit else source.with_name(f"{source.stem}_preview.png")
    if out.suffix.lower() != ".png":
        raise UsageError(f"{out}: the preview is a PNG picture")
    if not 16 <= args.size <= 4096:
        raise UsageError(f"--size must lie in 16..4096, not {args.size}")
    if args.light_orbit < 0 or args.light_orbit > 3600:
        raise UsageError(f"--light-orbit must lie in 0..3600, not {args.light_orbit}")
    if args.apng and args.light_orbit < 1:
        raise UsageError("--apng animates --light-orbit N frames; give --light-orbit")
    if not 1 <= args.frame_ms <= 65535:
        raise UsageError(f"--frame-ms must lie in 1..65535, not {args.frame_ms}")
    count = max(1, args.light_orbit)
    frames = (
        [out]
        if args.light_orbit == 0 or args.apng
        else [out.with_name(f"{out.stem}_{k:04d}{out.suffix}") for k in range(count)]
    )
    for frame in frames:
        check_output_path(frame, inputs=[source])
        if explicit and frame.is_file() and not args.overwrite:
            raise UsageError(f"{frame} exists; add --overwrite to replace it")
    compute = {"backend": args.backend}
    pixels = read_image(source)
    if args.height or pixels.shape[2] == 1:
        from normaltools.height import height_from_image, height_to_normal

        normal_map = height_to_normal(height_from_image(pixels), strength=args.strength, border="wrap", **compute)
        what = "height map"
    else:
        from normaltools.kinds import check_kind

        from .render import read_normal_map

        check_kind(pixels, "normal map", name=source, strict=args.strict)
        normal_map = read_normal_map(source, **compute)
        what = "normal map"
    readings = ("opengl", "directx") if args.y == "both" else (args.y,)
    progress = None
    if sys.stderr.isatty() and not args.quiet and count > 1:
        from tqdm import tqdm

        progress = tqdm(total=count, unit="frame", file=sys.stderr, leave=False)
    base = np.array([2.5, -4.0, 3.0])
    # The frames are one transaction: all of them appear, or none (a full disk, Ctrl-C).
    with publication() as transaction:
        if args.apng:
            _write_animation(
                out, count, normal_map, readings, base, args, compute, source, explicit, transaction, progress
            )
        else:
            _write_frames(frames, normal_map, readings, base, args, compute, source, explicit, transaction, progress)
    if progress is not None:
        progress.close()
    if not args.quiet:
        shown = " and ".join(readings)
        print(
            f"{source} read as a {what}, shown as {shown}; wrote "
            + (
                f"{out} ({count} frames, animated PNG)"
                if args.apng
                else str(out)
                if len(frames) == 1
                else f"{len(frames)} frames {frames[0]} … {frames[-1]}"
            )
        )
    return 0


def _orbit_light(base, k, count):
    """The light of frame k of count, turned about the view axis (-y) through the origin; None for a still."""
    import math

    from normaltools.shading import Light

    if count <= 1:
        return None
    angle = 2 * math.pi * k / count
    c, s = math.cos(angle), math.sin(angle)
    return Light((base[0] * c - base[2] * s, base[1], base[0] * s + base[2] * c))


def _write_animation(out, count, normal_map, readings, base, args, compute, source, explicit, transaction, progress):
    """Render the orbit's frames and stage them as one animated PNG."""
    from normaltools.io import write_apng
    from normaltools.render import encode_srgb

    pictures = []
    for k in range(count):
        image = preview_picture(
            normal_map, readings=readings, size=args.size, light=_orbit_light(base, k, count), **compute
        )
        pictures.append(encode_srgb(image))
        if progress is not None:
            progress.update()
    write_apng(
        out,
        pictures,
        duration_ms=args.frame_ms,
        inputs=[source],
        overwrite=args.overwrite or not explicit,
        transaction=transaction,
    )


def _write_frames(frames, normal_map, readings, base, args, compute, source, explicit, transaction, progress):
    """Render and stage each frame of the preview (the light turned about the view axis)."""
    from .render import write_picture

    for k, frame in enumerate(frames):
        light = _orbit_light(base, k, len(frames))
        image = preview_picture(normal_map, readings=readings, size=args.size, light=light, **compute)
        # A named OUT is replaced only with --overwrite (checked again when publishing); the
        # default name MAP_preview.png is replaced, as default outputs are.
        write_picture(frame, image, inputs=[source], overwrite=args.overwrite or not explicit, transaction=transaction)
        if progress is not None:
            progress.update()
