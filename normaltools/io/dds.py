"""DDS files: the project's one DDS writer (2-D textures and cube maps, full mip chains) and a
reader for what it writes.

Microsoft's layout: ``"DDS "``, DDS_HEADER (124 bytes) with DDS_PIXELFORMAT, then either the DX10
extension header DDS_HEADER_DXT10 (FourCC ``DX10``: DXGI format, resource dimension
TEXTURE2D = 3, misc flag TEXTURECUBE = 4 for cube maps, array size 1, alpha mode) or, for old
readers, a legacy pixel format: FourCC ``ATI2`` (BC5 UNORM), ``ATI1`` (BC4 UNORM), ``DXT5`` (BC3n),
``DXT1`` (BC1), or RGBA8 bit masks. The codes come from the format registry
(``normaltools.blocks.TEXTURE_FORMATS``: ``dxgi``, ``fourcc``). Data: for each face (one for a 2-D
texture), every mip level, level 0 first.
Compressed levels give DDSD_LINEARSIZE (level 0's bytes), others DDSD_PITCH (row bytes). A
single-level texture has no DDSD_MIPMAPCOUNT and a mip count of 0. Written by hand because no
maintained Python library here writes DX10 DDS files with mips (OpenImageIO reads DDS only).
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np

from ..blocks.textures import TEXTURE_FORMATS, Texture, texture_format
from ..errors import ImageFileError, UsageError
from .chunks import check_finite_levels, check_texture_pixels, read_bytes, read_head, write_chunks

__all__ = [
    "MAGIC",
    "HEADER_SIZE",
    "PIXEL_FORMAT_SIZE",
    "DDSD_CAPS",
    "DDSD_HEIGHT",
    "DDSD_WIDTH",
    "DDSD_PITCH",
    "DDSD_PIXELFORMAT",
    "DDSD_MIPMAPCOUNT",
    "DDSD_LINEARSIZE",
    "DDPF_ALPHAPIXELS",
    "DDPF_FOURCC",
    "DDPF_RGB",
    "DDSCAPS_COMPLEX",
    "DDSCAPS_TEXTURE",
    "DDSCAPS_MIPMAP",
    "DDSCAPS2_CUBEMAP",
    "DDSCAPS2_CUBEMAP_ALLFACES",
    "D3D10_RESOURCE_DIMENSION_TEXTURE2D",
    "DDS_RESOURCE_MISC_TEXTURECUBE",
    "DDS_ALPHA_MODE_UNKNOWN",
    "LEGACY_MASKS",
    "check_dds_format",
    "dds_header",
    "write_dds",
    "read_dds",
]

#: The file's first four bytes, then the sizes of DDS_HEADER and DDS_PIXELFORMAT (ddraw.h).
MAGIC = b"DDS "
HEADER_SIZE = 124
PIXEL_FORMAT_SIZE = 32
#: DDS_HEADER.dwFlags bits.
DDSD_CAPS, DDSD_HEIGHT, DDSD_WIDTH, DDSD_PITCH = 0x1, 0x2, 0x4, 0x8
DDSD_PIXELFORMAT, DDSD_MIPMAPCOUNT, DDSD_LINEARSIZE = 0x1000, 0x20000, 0x80000
#: DDS_PIXELFORMAT.dwFlags bits.
DDPF_ALPHAPIXELS, DDPF_FOURCC, DDPF_RGB = 0x1, 0x4, 0x40
#: DDS_HEADER.dwCaps and dwCaps2 bits.
DDSCAPS_COMPLEX, DDSCAPS_TEXTURE, DDSCAPS_MIPMAP = 0x8, 0x1000, 0x400000
DDSCAPS2_CUBEMAP = 0x200
DDSCAPS2_CUBEMAP_ALLFACES = 0x400 | 0x800 | 0x1000 | 0x2000 | 0x4000 | 0x8000
#: DDS_HEADER_DXT10 values: resource dimension, misc flag, alpha mode.
D3D10_RESOURCE_DIMENSION_TEXTURE2D = 3
DDS_RESOURCE_MISC_TEXTURECUBE = 0x4
DDS_ALPHA_MODE_UNKNOWN = 0

_FORMAT_BY_DXGI = {spec.dxgi: name for name, spec in TEXTURE_FORMATS.items() if spec.dxgi is not None}
#: Legacy FourCC → format: the registry's, and what other writers use for the same formats.
_FORMAT_BY_FOURCC = {
    **{spec.fourcc: name for name, spec in TEXTURE_FORMATS.items() if spec.fourcc is not None},
    b"BC5U": "bc5",
    b"BC4U": "bc4",
}
#: Legacy uncompressed forms: format → (flags, bit count, R, G, B, A masks).
LEGACY_MASKS = {
    "rgba8": (DDPF_RGB | DDPF_ALPHAPIXELS, 32, 0x000000FF, 0x0000FF00, 0x00FF0000, 0xFF000000),
}


def check_dds_format(path, format: str, *, legacy: bool) -> None:
    """Raise `UsageError` unless a DDS file can hold ``format`` (with a legacy header when ``legacy``)."""
    if texture_format(format).dxgi is None:
        raise UsageError(f"{path}: DDS has no DXGI format for {format}; write a .ktx2 file instead")
    if legacy and TEXTURE_FORMATS[format].fourcc is None and format not in LEGACY_MASKS:
        legacy_formats = [name for name, spec in TEXTURE_FORMATS.items() if spec.fourcc is not None]
        raise UsageError(
            f"{path}: the legacy DDS header cannot hold {format} (it holds "
            f"{', '.join([*legacy_formats, *LEGACY_MASKS])}); drop the legacy header"
        )


def dds_header(texture: Texture, *, legacy: bool = False) -> bytes:
    """The magic, DDS_HEADER and (unless ``legacy``) DDS_HEADER_DXT10 of ``texture``."""
    spec = TEXTURE_FORMATS[texture.format]
    levels = len(texture.levels)
    flags = DDSD_CAPS | DDSD_HEIGHT | DDSD_WIDTH | DDSD_PIXELFORMAT
    if spec.block:
        flags |= DDSD_LINEARSIZE
        pitch_or_size = texture.face_bytes(0)
    else:
        flags |= DDSD_PITCH
        pitch_or_size = texture.width * spec.unit_bytes
    if levels > 1:
        flags |= DDSD_MIPMAPCOUNT
    caps = DDSCAPS_TEXTURE
    if levels > 1:
        caps |= DDSCAPS_COMPLEX | DDSCAPS_MIPMAP
    caps2 = 0
    if texture.cube:
        caps |= DDSCAPS_COMPLEX
        caps2 = DDSCAPS2_CUBEMAP | DDSCAPS2_CUBEMAP_ALLFACES
    if legacy and texture.format in LEGACY_MASKS:
        pf_flags, bits, *masks = LEGACY_MASKS[texture.format]
        pixel_format = struct.pack("<8I", PIXEL_FORMAT_SIZE, pf_flags, 0, bits, *masks)
    else:
        fourcc = spec.fourcc if legacy else b"DX10"
        pixel_format = struct.pack("<2I4s5I", PIXEL_FORMAT_SIZE, DDPF_FOURCC, fourcc, 0, 0, 0, 0, 0)
    header = struct.pack(
        "<7I44x", HEADER_SIZE, flags, texture.height, texture.width, pitch_or_size, 0, levels if levels > 1 else 0
    )
    header += pixel_format + struct.pack("<4I4x", caps, caps2, 0, 0)
    assert len(header) == HEADER_SIZE
    if not legacy:
        header += struct.pack(
            "<5I",
            spec.dxgi,
            D3D10_RESOURCE_DIMENSION_TEXTURE2D,
            DDS_RESOURCE_MISC_TEXTURECUBE if texture.cube else 0,
            1,
            DDS_ALPHA_MODE_UNKNOWN,
        )
    return MAGIC + header


def write_dds(path, texture: Texture, *, legacy: bool = False, inputs=(), overwrite=True, transaction=None):
    """Write ``texture`` (2-D or cube, any number of levels) as a DDS file, atomically.

    Parameters
    ----------
    legacy : bool
        Legacy pixel format (FourCC ATI2/DXT5/DXT1, or RGBA8 masks) instead of the DX10 header.
    """
    texture.check(path)
    check_dds_format(path, texture.format, legacy=legacy)

    def chunks():
        yield dds_header(texture, legacy=legacy)
        for face in range(6 if texture.cube else 1):
            for k in range(len(texture.levels)):
                yield texture.face_level_bytes(k, face)

    return write_chunks(path, chunks(), inputs=inputs, overwrite=overwrite, transaction=transaction)


def read_dds(path, *, max_pixels=None) -> Texture:
    """Read a DDS file in one of the forms ``write_dds`` writes (DX10 or legacy; 2-D or cube).

    ``max_pixels``: refuse more level-0 texels (all faces) than this, from the header, before
    reading the data (default ``max_image_pixels()``). Float texels must be finite."""
    head = read_head(path, 4 + HEADER_SIZE + 20)
    if len(head) < 4 + HEADER_SIZE or head[:4] != MAGIC:
        raise ImageFileError(f"{path}: not a DDS file")
    _, _, height, width = struct.unpack_from("<4I", head, 4)
    cube = bool(struct.unpack_from("<I", head, 4 + 108)[0] & DDSCAPS2_CUBEMAP)
    if len(head) >= 4 + HEADER_SIZE + 20 and head[4 + 84 : 4 + 88] == b"DX10":
        cube = cube or bool(struct.unpack_from("<I", head, 4 + HEADER_SIZE + 8)[0] & DDS_RESOURCE_MISC_TEXTURECUBE)
    check_texture_pixels(path, width, height, 6 if cube else 1, max_pixels=max_pixels)
    data = read_bytes(path)
    if len(data) < 4 + HEADER_SIZE or data[:4] != MAGIC:
        raise ImageFileError(f"{path}: not a DDS file")
    size, flags, height, width, _pitch, _depth, mip_count = struct.unpack_from("<7I", data, 4)
    pf_size, pf_flags, fourcc, bits, *masks = struct.unpack_from("<2I4s5I", data, 4 + 72)
    caps, caps2 = struct.unpack_from("<2I", data, 4 + 104)
    if size != HEADER_SIZE or pf_size != PIXEL_FORMAT_SIZE:
        raise ImageFileError(f"{path}: corrupt DDS header (sizes {size}, {pf_size})")
    offset = 4 + HEADER_SIZE
    cube = bool(caps2 & DDSCAPS2_CUBEMAP)
    if pf_flags & DDPF_FOURCC and fourcc == b"DX10":
        if len(data) < offset + 20:
            raise ImageFileError(f"{path}: truncated DDS file")
        dxgi, dimension, misc, array_size, _alpha = struct.unpack_from("<5I", data, offset)
        offset += 20
        format = _FORMAT_BY_DXGI.get(dxgi)
        if format is None or dimension != D3D10_RESOURCE_DIMENSION_TEXTURE2D or array_size != 1:
            raise ImageFileError(
                f"{path}: unsupported DDS texture (DXGI format {dxgi}, dimension {dimension}, array size {array_size})"
            )
        cube = bool(misc & DDS_RESOURCE_MISC_TEXTURECUBE)
    elif pf_flags & DDPF_FOURCC:
        format = _FORMAT_BY_FOURCC.get(fourcc)
        if format is None:
            raise ImageFileError(f"{path}: unsupported DDS FourCC {fourcc!r}")
    else:
        format = next(
            (
                name
                for name, (f, b, *m) in LEGACY_MASKS.items()
                if (pf_flags & f) == f and b == bits and list(m) == masks
            ),
            None,
        )
        if format is None:
            raise ImageFileError(f"{path}: unsupported uncompressed DDS pixel format")
    levels = mip_count if (flags & DDSD_MIPMAPCOUNT) and mip_count > 0 else 1
    if width < 1 or height < 1 or levels > max(width, height).bit_length():
        raise ImageFileError(f"{path}: corrupt DDS header ({width}×{height}, {levels} levels)")
    texture = Texture(format, height, width, [], cube)
    faces = 6 if cube else 1
    total = faces * sum(texture.face_bytes(k) for k in range(levels))
    if len(data) < offset + total:
        raise ImageFileError(f"{path}: truncated DDS file ({len(data)} bytes, needs {offset + total})")
    per_face: list[list[Any]] = [[None] * faces for _ in range(levels)]
    for face in range(faces):
        for k in range(levels):
            count = texture.face_bytes(k)
            shape = texture.level_shape(k)[1:] if cube else texture.level_shape(k)
            dtype = texture.level_dtype().newbyteorder("<")
            per_face[k][face] = (
                np.frombuffer(data, dtype=dtype, count=count // dtype.itemsize, offset=offset)
                .reshape(shape)
                .astype(dtype.newbyteorder("="))
            )
            offset += count
    texture.levels = [np.stack(faces_k) if cube else faces_k[0] for faces_k in per_face]
    check_finite_levels(path, texture)
    return texture
