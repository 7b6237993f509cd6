"""KTX 2.0 files: the project's one KTX2 writer (2-D textures and cube maps, full mip chains) and
a reader for what it writes.

Per the Khronos KTX 2.0 specification: the identifier «KTX 20», a header (vkFormat, typeSize,
pixel size, layerCount 0, faceCount 1 or 6, levelCount, supercompressionScheme 0 = none), the
index (DFD and key/value offsets; no supercompression global data), the level index (offset,
length, uncompressed length of each level, level 0 first), the data format descriptor (one basic
block, Khronos Data Format 1.3: the format's colour model, BT.709 primaries, a *linear* transfer
function — normal maps are data, not sRGB colour — and one sample per channel or block half, as
the format's registry row gives them),
key/value data (``KTXwriter``), then the levels stored smallest first, each starting at a
multiple of lcm(texel block bytes, 4). Within a level the six faces of a cube follow each other,
+X first; rows are tightly packed, row 0 at the top (the default ``KTXorientation`` "rd").

No KTX2 reader or validator installs here (no KTX tools in Debian, no Linux wheel of Khronos'
pyktx), so the files are tested byte by byte against the specification's constants and read back
by ``read_ktx2``; written by hand for that reason too.
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np

from .. import __version__
from ..blocks.textures import TEXTURE_FORMATS, Texture, texture_format
from ..errors import ImageFileError, UsageError
from .chunks import check_finite_levels, check_texture_pixels, read_bytes, read_head, write_chunks

__all__ = [
    "IDENTIFIER",
    "SUPERCOMPRESSION_NONE",
    "KHR_DF_VENDORID_KHRONOS",
    "KHR_DF_KHR_DESCRIPTORTYPE_BASICFORMAT",
    "KHR_DF_VERSIONNUMBER_1_3",
    "KHR_DF_PRIMARIES_BT709",
    "KHR_DF_TRANSFER_LINEAR",
    "KHR_DF_FLAG_ALPHA_STRAIGHT",
    "data_format_descriptor",
    "key_value_data",
    "level_alignment",
    "ktx2_layout",
    "check_ktx2_format",
    "write_ktx2",
    "read_ktx2",
]

#: The KTX2 file identifier (its first 12 bytes), and supercompression scheme 0 (none).
IDENTIFIER = bytes([0xAB, 0x4B, 0x54, 0x58, 0x20, 0x32, 0x30, 0xBB, 0x0D, 0x0A, 0x1A, 0x0A])
SUPERCOMPRESSION_NONE = 0
_FORMAT_BY_VK = {spec.vk_format: name for name, spec in TEXTURE_FORMATS.items()}

#: Khronos Data Format Specification 1.3 (khr_df.h); each format's model and samples are its
#: registry row's (dfd_model, samples: bit offset, bit length, channel with qualifiers, lower, upper).
KHR_DF_VENDORID_KHRONOS = 0
KHR_DF_KHR_DESCRIPTORTYPE_BASICFORMAT = 0
KHR_DF_VERSIONNUMBER_1_3 = 2
KHR_DF_PRIMARIES_BT709 = 1
KHR_DF_TRANSFER_LINEAR = 1
KHR_DF_FLAG_ALPHA_STRAIGHT = 0


def data_format_descriptor(format: str) -> bytes:
    """dfdTotalSize followed by the basic descriptor block of ``format``."""
    spec = texture_format(format)
    model, samples = spec.dfd_model, spec.samples
    bw, bh = (4, 4) if spec.block else (1, 1)
    block_size = 24 + 16 * len(samples)
    words = [
        KHR_DF_VENDORID_KHRONOS | (KHR_DF_KHR_DESCRIPTORTYPE_BASICFORMAT << 17),
        KHR_DF_VERSIONNUMBER_1_3 | (block_size << 16),
        model | (KHR_DF_PRIMARIES_BT709 << 8) | (KHR_DF_TRANSFER_LINEAR << 16) | (KHR_DF_FLAG_ALPHA_STRAIGHT << 24),
        (bw - 1) | ((bh - 1) << 8),  # texelBlockDimension0..3, each stored minus one
        spec.unit_bytes,  # bytesPlane0 (one plane)
        0,
    ]
    for offset, length, channel, lower, upper in samples:
        words += [offset | ((length - 1) << 16) | (channel << 24), 0, lower, upper]
    return struct.pack(f"<{1 + len(words)}I", 4 + block_size, *words)


def key_value_data() -> bytes:
    """The key/value data: ``KTXwriter`` (keys sorted, each entry padded to 4 bytes)."""
    entry = b"KTXwriter\0" + f"normaltools {__version__}".encode() + b"\0"
    data = struct.pack("<I", len(entry)) + entry
    return data + bytes(-len(data) % 4)


def level_alignment(format: str) -> int:
    """Each level starts at a multiple of lcm(texel block bytes, 4) (no supercompression)."""
    return math.lcm(TEXTURE_FORMATS[format].unit_bytes, 4)


def ktx2_layout(texture: Texture):
    """Header bytes (through the key/value data) and each level's (offset, length), level 0 first."""
    levels = len(texture.levels)
    faces = 6 if texture.cube else 1
    dfd = data_format_descriptor(texture.format)
    kvd = key_value_data()
    dfd_offset = 80 + 24 * levels
    kvd_offset = dfd_offset + len(dfd)
    end = kvd_offset + len(kvd)
    alignment = level_alignment(texture.format)
    placed: list[Any] = [None] * levels  # (offset, length) per level
    for k in reversed(range(levels)):  # smallest level first
        end += -end % alignment
        length = faces * texture.face_bytes(k)
        placed[k] = (end, length)
        end += length
    spec = texture_format(texture.format)
    header = IDENTIFIER + struct.pack(
        "<9I", spec.vk_format, spec.type_size, texture.width, texture.height, 0, 0, faces, levels, SUPERCOMPRESSION_NONE
    )
    header += struct.pack("<4I2Q", dfd_offset, len(dfd), kvd_offset, len(kvd), 0, 0)
    for offset, length in placed:
        header += struct.pack("<3Q", offset, length, length)
    return header + dfd + kvd, placed


def check_ktx2_format(path, format: str) -> None:
    """Raise `UsageError` unless a KTX2 file can hold ``format`` (a `TEXTURE_FORMATS` name)."""
    if format not in TEXTURE_FORMATS:
        raise UsageError(f"{path}: KTX2 output holds {', '.join(TEXTURE_FORMATS)}, not {format}")


def write_ktx2(path, texture: Texture, *, inputs=(), overwrite=True, transaction=None):
    """Write ``texture`` (2-D or cube, any number of levels) as a KTX 2.0 file, atomically."""
    texture.check(path)
    check_ktx2_format(path, texture.format)
    header, placed = ktx2_layout(texture)

    def chunks():
        yield header
        position = len(header)
        for k in reversed(range(len(texture.levels))):  # smallest first, each aligned
            offset, length = placed[k]
            yield bytes(offset - position)
            for face in range(6 if texture.cube else 1):
                yield texture.face_level_bytes(k, face)
            position = offset + length

    return write_chunks(path, chunks(), inputs=inputs, overwrite=overwrite, transaction=transaction)


def read_ktx2(path, *, max_pixels=None) -> Texture:
    """Read a KTX 2.0 file of the kind ``write_ktx2`` writes (no supercompression, 2-D or cube).

    ``max_pixels``: refuse more level-0 texels (all faces) than this, from the header, before
    reading the data (default ``max_image_pixels()``). Float texels must be finite."""
    head = read_head(path, 48)
    if len(head) < 48 or head[:12] != IDENTIFIER:
        raise ImageFileError(f"{path}: not a KTX 2.0 file")
    _, _, width, height, _, _, faces, _, _ = struct.unpack_from("<9I", head, 12)
    check_texture_pixels(path, width, max(height, 1), faces if faces in (1, 6) else 1, max_pixels=max_pixels)
    data = read_bytes(path)
    if len(data) < 80 or data[:12] != IDENTIFIER:
        raise ImageFileError(f"{path}: not a KTX 2.0 file")
    vk, _type_size, width, height, depth, layers, faces, levels, scheme = struct.unpack_from("<9I", data, 12)
    format = _FORMAT_BY_VK.get(vk)
    if format is None:
        raise ImageFileError(f"{path}: unsupported vkFormat {vk}")
    if scheme != SUPERCOMPRESSION_NONE or depth != 0 or layers != 0 or faces not in (1, 6):
        raise ImageFileError(
            f"{path}: unsupported KTX2 texture (supercompression {scheme}, depth {depth}, "
            f"{layers} layers, {faces} faces)"
        )
    levels = max(levels, 1)
    if width < 1 or height < 1 or levels > max(width, height).bit_length() or len(data) < 80 + 24 * levels:
        raise ImageFileError(f"{path}: corrupt KTX2 header ({width}×{height}, {levels} levels)")
    texture = Texture(format, height, width, [], faces == 6)
    arrays = []
    for k in range(levels):
        offset, length, _ = struct.unpack_from("<3Q", data, 80 + 24 * k)
        expected = faces * texture.face_bytes(k)
        if length != expected or offset + length > len(data):
            raise ImageFileError(
                f"{path}: level {k} is {length} bytes at {offset}; expected {expected} within the file's {len(data)}"
            )
        dtype = texture.level_dtype().newbyteorder("<")
        level = np.frombuffer(data, dtype=dtype, count=length // dtype.itemsize, offset=offset)
        arrays.append(level.reshape(texture.level_shape(k)).astype(dtype.newbyteorder("=")))
    texture.levels = arrays
    check_finite_levels(path, texture)
    return texture
