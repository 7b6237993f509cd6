"""``normaltools convert``: an existing normal map → another encoding, or a GPU texture; or one
channel (heights, roughness, AO) → a one-channel GPU texture (bc4, bc4s, r8).

IN is any image the toolkit reads (PNG, TIFF, EXR, TGA, ...) or a DDS/KTX2 file as this toolkit
writes them (BC5 and the other block formats included: level 0 is read). OUT's extension picks
the container: an image (--encoding, --bits describe it, as height2normal's), or .dds / .ktx2
(--format, --mips, --quality; the encoding is implied by the format). --input-encoding says how IN
stores the normals (default rgb; DDS/KTX2 inputs know their own). --flip-y converts between the
OpenGL (green up) and DirectX (green down) conventions.

With --format bc4, bc4s or r8, IN is one channel, not a normal map: a grey image (RGB: its
luminance), integers scaled to [0, 1] as heights are, floats as they are (bc4 and r8 store [0, 1],
bc4s [-1, 1]; values outside are refused). Nothing is renormalized and each mip level is the
plain average of the level above.
"""

from __future__ import annotations

import argparse
import time

from normaltools.choices import BITS, ENCODINGS

from .options import add_common_options, positive_int
from .texture_output import (
    add_texture_options,
    is_texture_path,
    resolve_texture_args,
    roughness_path,
    write_scalar_output,
    write_texture_output,
)


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "convert",
        help="convert a normal map between encodings, or to a BC5/BC7/ASTC... texture (.dds, .ktx2)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  normaltools convert brick_normal.png brick.dds --mips            # BC5 UNORM, full chain\n"
        "  normaltools convert brick_normal.png brick.ktx2 --format bc5s --quality best\n"
        "  normaltools convert brick_height.png brick_height.dds --format bc4 --mips   # one channel\n"
        "  normaltools convert old.dds new.png --encoding rgb --bits 16\n"
        "  normaltools convert unreal_n.png gl_n.png --flip-y",
    )
    parser.add_argument("input", metavar="IN", help="normal map: an image, or a .dds/.ktx2 this toolkit wrote")
    parser.add_argument("output", metavar="OUT", help="output: an image, or .dds / .ktx2")
    parser.add_argument(
        "--encoding",
        choices=tuple(ENCODINGS),
        default=None,
        help="image outputs: rgb (default), xy or oct; texture outputs: implied by --format",
    )
    parser.add_argument("--bits", choices=tuple(BITS), default=None, help="image outputs: storage (default 8)")
    parser.add_argument(
        "--input-encoding",
        choices=tuple(ENCODINGS),
        default=None,
        help="how IN stores the normals when it is an image (default rgb)",
    )
    parser.add_argument("--flip-y", action="store_true", help="negate y: OpenGL ↔ DirectX convention")
    parser.add_argument(
        "--max-pixels",
        type=positive_int,
        default=None,
        metavar="N",
        help="refuse inputs (images, or DDS/KTX2 by their header) of more than N pixels "
        "(default: what the memory available holds, or $NORMALTOOLS_MAX_PIXELS)",
    )
    parser.add_argument(
        "--renormalize",
        action="store_true",
        help="rescale the decoded input vectors to unit length (texture outputs always do)",
    )
    add_texture_options(parser, border=True)
    add_common_options(parser)
    parser.set_defaults(run=run)
    return parser


def run(args) -> int:
    from pathlib import Path

    from normaltools.errors import UsageError
    from normaltools.io import check_output_path, same_file

    source, target = Path(args.input), Path(args.output)
    if same_file(source, target):
        raise UsageError(f"{target}: the output would overwrite the input; choose another name")
    if target.exists() and not args.overwrite:
        raise UsageError(f"{target} exists; add --overwrite to replace it")
    texture_out = is_texture_path(target)
    resolve_texture_args(
        args, target, explicit_encoding=args.encoding, explicit_bits=args.bits, inputs=[source], scalar=True
    )
    if texture_out and args.roughness_wanted and not args.overwrite:
        beside = roughness_path(args, target)  # OUT_roughness.EXT is as much an output as OUT
        if beside.exists():
            raise UsageError(f"{beside} exists; add --overwrite to replace it")
    if texture_out and not _stores_normals(args.format):
        return _convert_scalar(source, target, args)
    if not texture_out and is_texture_path(source):
        texture = _read_texture(source, args)
        if not _stores_normals(texture.format):
            return _convert_scalar(source, target, args, texture=texture)
    args.input_encoding = args.input_encoding or "rgb"
    encoding = args.encoding or "rgb"
    bits = BITS[args.bits or "8"]
    if not texture_out:
        from normaltools.codec import STORAGE, check_encoding

        check_encoding(encoding, bits)
        check_output_path(target, inputs=[source], dtype=STORAGE[bits][0])
    started = time.perf_counter()
    normals = _read_normals(source, args)
    if args.flip_y:
        normals[:, :, 1] = -normals[:, :, 1]
    if texture_out:
        summary = write_texture_output(
            normals, target, args, border=args.border, inputs=[source], backend=args.backend, overwrite=args.overwrite
        )
    else:
        _write_image(normals, target, encoding, bits, source, args)
        summary = f"{encoding} {bits}{'-bit' if isinstance(bits, int) else ''}"
    if not args.quiet:
        print(
            f"{source} → {target} ({normals.shape[1]}×{normals.shape[0]}, {summary}, "
            f"{time.perf_counter() - started:.2f} s)"
        )
    return 0


def _stores_normals(format: str) -> bool:
    from normaltools.blocks import texture_format

    return texture_format(format).normals


def _read_texture(source, args):
    from normaltools import read_texture
    from normaltools.errors import InvalidDataError

    texture = read_texture(source, max_pixels=args.max_pixels)
    if texture.cube:
        raise InvalidDataError(f"{source}: a cube map, not a normal map or one channel")
    return texture


def _convert_scalar(source, target, args, *, texture=None) -> int:
    """One channel → a one-channel texture, or (from a bc4/bc4s/r8 texture) a one-channel image:
    read as heights are, mips as plain averages, never renormalized."""
    from normaltools.errors import UsageError

    what = f"--format {args.format}" if texture is None else f"{source} ({texture.format})"
    typed = [
        name
        for name, value in (
            ("--input-encoding", args.input_encoding),
            ("--flip-y", args.flip_y or None),
            ("--renormalize", args.renormalize or None),
            ("--encoding", args.encoding if texture is not None else None),
        )
        if value is not None
    ]
    if typed:
        raise UsageError(
            f"{what} stores one channel, not normals; {', '.join(typed)} "
            f"{'applies' if len(typed) == 1 else 'apply'} to normal maps only"
        )
    bits = None  # an image's, when the source is a texture
    if texture is not None:
        bits = BITS[args.bits or "16"]
        from normaltools.codec import STORAGE
        from normaltools.io import check_output_path

        check_output_path(target, inputs=[source], dtype=STORAGE[bits][0])
    started = time.perf_counter()
    values = _read_scalar(source, args, texture)
    if texture is None:
        summary = write_scalar_output(
            values, target, args, inputs=[source], backend=args.backend, overwrite=args.overwrite
        )
    else:
        summary = _write_scalar_image(values, target, bits, source, args)
    if not args.quiet:
        print(
            f"{source} → {target} ({values.shape[1]}×{values.shape[0]}, {summary}, "
            f"{time.perf_counter() - started:.2f} s)"
        )
    return 0


def _read_scalar(source, args, texture=None):
    import numpy as np

    from normaltools import read_image
    from normaltools.blocks import decode_texture
    from normaltools.errors import InvalidDataError
    from normaltools.height import height_from_image, unit_heights

    if is_texture_path(source):
        texture = texture or _read_texture(source, args)
        if _stores_normals(texture.format):
            raise InvalidDataError(f"{source}: a {texture.format} normal map, not one channel")
        return decode_texture(texture.levels[0], format=texture.format, height=texture.height, width=texture.width)
    try:
        return np.asarray(
            unit_heights(height_from_image(read_image(source, max_pixels=args.max_pixels))), dtype=np.float32
        )
    except InvalidDataError as error:
        raise InvalidDataError(f"{source}: {error}") from None


def _write_scalar_image(values, target, bits, source, args) -> str:
    """One channel as a grey image: integers round to nearest over [0, 1]; floats as they are."""
    import numpy as np

    from normaltools import write_image
    from normaltools.errors import UsageError

    if isinstance(bits, int):
        if values.min() < 0:
            raise UsageError(
                f"{source}: signed values (down to {values.min():g}); an integer image stores [0, 1]: "
                "write --bits half or float (an EXR)"
            )
        dtype = np.uint8 if bits == 8 else np.uint16
        stored = np.rint(np.clip(values.astype(np.float64), 0, 1) * np.iinfo(dtype).max).astype(dtype)
    else:
        stored = values.astype(np.float16 if bits == "half" else np.float32)
    write_image(target, stored[:, :, None], inputs=[source], overwrite=args.overwrite)
    return f"one channel, {bits}{'-bit' if isinstance(bits, int) else ''}"


def _read_normals(source, args):
    import numpy as np

    from normaltools import decode_normals, decode_texture, read_image
    from normaltools.errors import InvalidDataError

    if is_texture_path(source):
        texture = _read_texture(source, args)
        if not _stores_normals(texture.format):
            raise InvalidDataError(
                f"{source}: a one-channel {texture.format} texture (heights, roughness?), "
                "not a normal map; convert it with --format bc4, bc4s or r8"
            )
        try:
            normals = decode_texture(
                texture.levels[0], format=texture.format, height=texture.height, width=texture.width
            )
        except InvalidDataError as error:  # blocks a decoder refuses (ASTC's may crash it: in a child)
            raise InvalidDataError(f"{source}: {error}") from error
        return np.asarray(normals, dtype=np.float32)
    image = read_image(source, max_pixels=args.max_pixels)
    channels = ENCODINGS[args.input_encoding][0]
    if image.shape[2] < channels:
        raise InvalidDataError(
            f"{source}: {image.shape[2]} channel(s); the {args.input_encoding} encoding needs {channels}"
        )
    stored = image[:, :, :channels]
    try:
        normals = decode_normals(
            stored, encoding=args.input_encoding, renormalize=args.renormalize, backend=args.backend
        )
    except InvalidDataError as error:
        raise InvalidDataError(f"{source}: {error}") from None
    return np.asarray(normals, dtype=np.float32)


def _write_image(normals, target, encoding, bits, source, args):
    import numpy as np

    from normaltools import encode_normals, write_image

    if encoding == "oct":
        from normaltools.vectors import unitize

        normals, valid = unitize(normals)
        normals[~valid] = (0.0, 0.0, 1.0)
    encoded = encode_normals(normals, encoding=encoding, bits=bits, backend=args.backend)
    if encoded.shape[2] == 2:  # two-channel encodings go in R and G, B = 0 (as height2normal)
        encoded = np.concatenate([encoded, np.zeros_like(encoded[:, :, :1])], axis=2)
    write_image(target, encoded, inputs=[source], overwrite=args.overwrite)
