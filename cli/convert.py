"""``normaltools convert``: an existing normal map → another encoding, or a GPU texture.

IN is any image the toolkit reads (PNG, TIFF, EXR, TGA, ...) or a DDS/KTX2 file as this toolkit
writes them (BC5 and the other block formats included: level 0 is read). OUT's extension picks
the container: an image (--encoding, --bits describe it, as height2normal's), or .dds / .ktx2
(--format, --mips, --quality; the encoding is implied by the format). --input-encoding says how IN
stores the normals (default rgb; DDS/KTX2 inputs know their own). --flip-y converts between the
OpenGL (green up) and DirectX (green down) conventions.
"""

from __future__ import annotations

import argparse
import time

from normaltools.choices import BITS, ENCODINGS

from .options import add_common_options
from .texture_output import add_texture_options, is_texture_path, resolve_texture_args, write_texture_output


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "convert",
        help="convert a normal map between encodings, or to a BC5/BC7/ASTC... texture (.dds, .ktx2)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  normaltools convert brick_normal.png brick.dds --mips            # BC5 UNORM, full chain\n"
        "  normaltools convert brick_normal.png brick.ktx2 --format bc5s --quality best\n"
        "  normaltools convert old.dds new.png --encoding rgb --bits 16\n"
        "  normaltools convert unreal_n.png gl_n.png --flip-y",
    )
    parser.add_argument("input", metavar="IN", help="normal map: an image, or a .dds/.ktx2 this toolkit wrote")
    parser.add_argument("output", metavar="OUT", help="output: an image, or .dds / .ktx2")
    parser.add_argument("--encoding", choices=tuple(ENCODINGS), default=None,
                        help="image outputs: rgb (default), xy or oct; texture outputs: implied by --format")
    parser.add_argument("--bits", choices=tuple(BITS), default=None, help="image outputs: storage (default 8)")
    parser.add_argument("--input-encoding", choices=tuple(ENCODINGS), default="rgb",
                        help="how IN stores the normals when it is an image (default rgb)")
    parser.add_argument("--flip-y", action="store_true", help="negate y: OpenGL ↔ DirectX convention")
    parser.add_argument("--renormalize", action="store_true",
                        help="rescale the decoded input vectors to unit length (texture outputs always do)")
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
    resolve_texture_args(args, target, explicit_encoding=args.encoding, explicit_bits=args.bits, inputs=[source])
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
        summary = write_texture_output(normals, target, args, border=args.border, inputs=[source],
                                       backend=args.backend, overwrite=args.overwrite)
    else:
        _write_image(normals, target, encoding, bits, source, args)
        summary = f"{encoding} {bits}{'-bit' if isinstance(bits, int) else ''}"
    if not args.quiet:
        print(f"{source} → {target} ({normals.shape[1]}×{normals.shape[0]}, {summary}, "
              f"{time.perf_counter() - started:.2f} s)")
    return 0


def _read_normals(source, args):
    import numpy as np

    from normaltools import decode_normals, decode_texture, read_image, read_texture
    from normaltools.errors import InvalidDataError

    if is_texture_path(source):
        texture = read_texture(source)
        if texture.cube:
            raise InvalidDataError(f"{source}: a cube map, not a normal map")
        if texture.format == "r8":
            raise InvalidDataError(f"{source}: a one-channel texture (roughness?), not a normal map")
        normals = decode_texture(texture.levels[0], format=texture.format, height=texture.height, width=texture.width)
        return np.array(normals, dtype=np.float32)
    image = read_image(source)
    channels = ENCODINGS[args.input_encoding][0]
    if image.shape[2] < channels:
        raise InvalidDataError(f"{source}: {image.shape[2]} channel(s); the {args.input_encoding} encoding "
                               f"needs {channels}")
    stored = image[:, :, :channels]
    try:
        normals = decode_normals(stored, encoding=args.input_encoding, renormalize=args.renormalize,
                                 backend=args.backend)
    except InvalidDataError as error:
        raise InvalidDataError(f"{source}: {error}") from None
    return np.array(normals, dtype=np.float32)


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
