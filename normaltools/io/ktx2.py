"""KTX 2.0 files: the project's one KTX2 writer (2-D textures and cube maps, full mip chains) and
a reader for what it writes.

Per the Khronos KTX 2.0 specification: the identifier «KTX 20», a header (vkFormat, typeSize,
pixel size, layerCount 0, faceCount 1 or 6, levelCount, supercompressionScheme 0 = none), the
index (DFD and key/value offsets; no supercompression global data), the level index (offset,
length, uncompressed length of each level, level 0 first), the data format descriptor (one basic
block, Khronos Data Format 1.3: the format's colour model, BT.709 primaries, a *linear* transfer
function — normal maps are data, not sRGB colour — and one sample per channel or block half),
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

import numpy as np

from .. import __version__
from ..blocks.textures import TEXTURE_FORMATS
from ..errors import ImageFileError, UsageError
from .textures import Texture, read_bytes, write_chunks

IDENTIFIER = bytes([0xAB, 0x4B, 0x54, 0x58, 0x20, 0x32, 0x30, 0xBB, 0x0D, 0x0A, 0x1A, 0x0A])
SUPERCOMPRESSION_NONE = 0

#: Texture format → VkFormat (vulkan_core.h).
VK_FORMATS = {
    "r8": 9,  # VK_FORMAT_R8_UNORM
    "rg8": 16,  # VK_FORMAT_R8G8_UNORM
    "rgba8": 37,  # VK_FORMAT_R8G8B8A8_UNORM
    "rg16": 77,  # VK_FORMAT_R16G16_UNORM
    "rgba16f": 97,  # VK_FORMAT_R16G16B16A16_SFLOAT
    "bc1": 131,  # VK_FORMAT_BC1_RGB_UNORM_BLOCK
    "bc3n": 137,  # VK_FORMAT_BC3_UNORM_BLOCK
    "bc5": 141,  # VK_FORMAT_BC5_UNORM_BLOCK
    "bc5s": 142,  # VK_FORMAT_BC5_SNORM_BLOCK
    "bc7": 145,  # VK_FORMAT_BC7_UNORM_BLOCK
    "eac-rg11": 155,  # VK_FORMAT_EAC_R11G11_UNORM_BLOCK
    "astc4x4": 157,  # VK_FORMAT_ASTC_4x4_UNORM_BLOCK
}
_FORMAT_BY_VK = {code: name for name, code in VK_FORMATS.items()}

# Khronos Data Format Specification 1.3 (khr_df.h)
KHR_DF_VENDORID_KHRONOS = 0
KHR_DF_KHR_DESCRIPTORTYPE_BASICFORMAT = 0
KHR_DF_VERSIONNUMBER_1_3 = 2
KHR_DF_MODEL_RGBSDA, KHR_DF_MODEL_BC1A, KHR_DF_MODEL_BC3 = 1, 128, 130
KHR_DF_MODEL_BC5, KHR_DF_MODEL_BC7, KHR_DF_MODEL_ETC2, KHR_DF_MODEL_ASTC = 132, 134, 161, 162
KHR_DF_PRIMARIES_BT709 = 1
KHR_DF_TRANSFER_LINEAR = 1
KHR_DF_FLAG_ALPHA_STRAIGHT = 0
KHR_DF_SAMPLE_DATATYPE_SIGNED, KHR_DF_SAMPLE_DATATYPE_FLOAT = 0x40, 0x80
CHANNEL_RED, CHANNEL_GREEN, CHANNEL_BLUE, CHANNEL_ALPHA = 0, 1, 2, 15  # also BC5/ETC2 red, green; BCn colour = 0
UNORM_BLOCK = (0, 0xFFFFFFFF)
SNORM_BLOCK = (0x80000000, 0x7FFFFFFF)
FLOAT_RANGE = (0xBF800000, 0x3F800000)  # -1.0f, 1.0f

#: Texture format → (colour model, texel block dimensions, typeSize, samples). A sample is
#: (bit offset, bit length, channel type with qualifiers, sampleLower, sampleUpper).
DESCRIPTORS = {
    "r8": (KHR_DF_MODEL_RGBSDA, (1, 1), 1, [(0, 8, CHANNEL_RED, 0, 255)]),
    "rg8": (KHR_DF_MODEL_RGBSDA, (1, 1), 1, [(0, 8, CHANNEL_RED, 0, 255), (8, 8, CHANNEL_GREEN, 0, 255)]),
    "rgba8": (KHR_DF_MODEL_RGBSDA, (1, 1), 1, [(8 * i, 8, c, 0, 255) for i, c in
                                               enumerate((CHANNEL_RED, CHANNEL_GREEN, CHANNEL_BLUE, CHANNEL_ALPHA))]),
    "rg16": (KHR_DF_MODEL_RGBSDA, (1, 1), 2, [(0, 16, CHANNEL_RED, 0, 65535), (16, 16, CHANNEL_GREEN, 0, 65535)]),
    "rgba16f": (KHR_DF_MODEL_RGBSDA, (1, 1), 2, [
        (16 * i, 16, c | KHR_DF_SAMPLE_DATATYPE_FLOAT | KHR_DF_SAMPLE_DATATYPE_SIGNED, *FLOAT_RANGE)
        for i, c in enumerate((CHANNEL_RED, CHANNEL_GREEN, CHANNEL_BLUE, CHANNEL_ALPHA))]),
    "bc1": (KHR_DF_MODEL_BC1A, (4, 4), 1, [(0, 64, 0, *UNORM_BLOCK)]),
    "bc3n": (KHR_DF_MODEL_BC3, (4, 4), 1, [(0, 64, CHANNEL_ALPHA, *UNORM_BLOCK), (64, 64, 0, *UNORM_BLOCK)]),
    "bc5": (KHR_DF_MODEL_BC5, (4, 4), 1, [(0, 64, CHANNEL_RED, *UNORM_BLOCK), (64, 64, CHANNEL_GREEN, *UNORM_BLOCK)]),
    "bc5s": (KHR_DF_MODEL_BC5, (4, 4), 1, [
        (0, 64, CHANNEL_RED | KHR_DF_SAMPLE_DATATYPE_SIGNED, *SNORM_BLOCK),
        (64, 64, CHANNEL_GREEN | KHR_DF_SAMPLE_DATATYPE_SIGNED, *SNORM_BLOCK)]),
    "bc7": (KHR_DF_MODEL_BC7, (4, 4), 1, [(0, 128, 0, *UNORM_BLOCK)]),
    "eac-rg11": (KHR_DF_MODEL_ETC2, (4, 4), 1, [(0, 64, CHANNEL_RED, *UNORM_BLOCK),
                                                 (64, 64, CHANNEL_GREEN, *UNORM_BLOCK)]),
    "astc4x4": (KHR_DF_MODEL_ASTC, (4, 4), 1, [(0, 128, 0, *UNORM_BLOCK)]),
}


def data_format_descriptor(format: str) -> bytes:
    """dfdTotalSize followed by the basic descriptor block of ``format``."""
    model, (bw, bh), _, samples = DESCRIPTORS[format]
    block_size = 24 + 16 * len(samples)
    words = [
        KHR_DF_VENDORID_KHRONOS | (KHR_DF_KHR_DESCRIPTORTYPE_BASICFORMAT << 17),
        KHR_DF_VERSIONNUMBER_1_3 | (block_size << 16),
        model | (KHR_DF_PRIMARIES_BT709 << 8) | (KHR_DF_TRANSFER_LINEAR << 16) | (KHR_DF_FLAG_ALPHA_STRAIGHT << 24),
        (bw - 1) | ((bh - 1) << 8),  # texelBlockDimension0..3, each stored minus one
        TEXTURE_FORMATS[format].unit_bytes,  # bytesPlane0 (one plane)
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
    placed = [None] * levels
    for k in reversed(range(levels)):  # smallest level first
        end += -end % alignment
        length = faces * texture.face_bytes(k)
        placed[k] = (end, length)
        end += length
    _, _, type_size, _ = DESCRIPTORS[texture.format]
    header = IDENTIFIER + struct.pack(
        "<9I", VK_FORMATS[texture.format], type_size, texture.width, texture.height, 0, 0, faces, levels,
        SUPERCOMPRESSION_NONE)
    header += struct.pack("<4I2Q", dfd_offset, len(dfd), kvd_offset, len(kvd), 0, 0)
    for offset, length in placed:
        header += struct.pack("<3Q", offset, length, length)
    return header + dfd + kvd, placed


def check_ktx2_format(path, format: str) -> None:
    if format not in VK_FORMATS:
        raise UsageError(f"{path}: KTX2 output holds {', '.join(VK_FORMATS)}, not {format}")


def write_ktx2(path, texture: Texture, *, inputs=(), overwrite=True, transaction=None):
    """Write ``texture`` (2-D or cube, any number of levels) as a KTX 2.0 file, atomically."""
    texture.check()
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


def read_ktx2(path) -> Texture:
    """Read a KTX 2.0 file of the kind ``write_ktx2`` writes (no supercompression, 2-D or cube)."""
    data = read_bytes(path)
    if len(data) < 80 or data[:12] != IDENTIFIER:
        raise ImageFileError(f"{path}: not a KTX 2.0 file")
    vk, _type_size, width, height, depth, layers, faces, levels, scheme = struct.unpack_from("<9I", data, 12)
    format = _FORMAT_BY_VK.get(vk)
    if format is None:
        raise ImageFileError(f"{path}: unsupported vkFormat {vk}")
    if scheme != SUPERCOMPRESSION_NONE or depth != 0 or layers != 0 or faces not in (1, 6):
        raise ImageFileError(f"{path}: unsupported KTX2 texture (supercompression {scheme}, depth {depth}, "
                             f"{layers} layers, {faces} faces)")
    levels = max(levels, 1)
    if width < 1 or height < 1 or levels > max(width, height).bit_length() or len(data) < 80 + 24 * levels:
        raise ImageFileError(f"{path}: corrupt KTX2 header ({width}×{height}, {levels} levels)")
    texture = Texture(format, height, width, [], faces == 6)
    arrays = []
    for k in range(levels):
        offset, length, _ = struct.unpack_from("<3Q", data, 80 + 24 * k)
        expected = faces * texture.face_bytes(k)
        if length != expected or offset + length > len(data):
            raise ImageFileError(f"{path}: level {k} is {length} bytes at {offset}; expected {expected} "
                                 f"within the file's {len(data)}")
        dtype = texture.level_dtype().newbyteorder("<")
        level = np.frombuffer(data, dtype=dtype, count=length // dtype.itemsize, offset=offset)
        arrays.append(level.reshape(texture.level_shape(k)).astype(dtype.newbyteorder("=")))
    texture.levels = arrays
    return texture
