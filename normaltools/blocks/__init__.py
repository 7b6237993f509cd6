"""GPU block compression and the texture-format registry (docs/conventions.md, "GPU block formats").

``TEXTURE_FORMATS`` is the registry: one row per format (bytes, channels, DDS and KTX2 codes,
encoder, decoder). ``encode_blocks`` / ``decode_blocks`` are the codec (BC5 UNORM and SNORM of
normals and BC4 UNORM and SNORM of one scalar channel as OpenCL kernels with a NumPy reference;
BC3n, BC1; BC7, EAC RG11 and ASTC 4×4 through maintained libraries, the ``[formats]`` extra);
``encode_texture`` / ``decode_texture`` add the uncompressed texture formats and
``encode_mip_chain`` the mips (``normaltools.mips``) for the DDS and KTX2 writers.
"""

from .encoder import QUALITIES, block_grid
from .textures import (
    BLOCK_FORMATS,
    NORMAL_FORMATS,
    SCALAR_FORMATS,
    TEXTURE_FORMATS,
    Texture,
    TextureFormat,
    block_format,
    decode_blocks,
    decode_texture,
    encode_blocks,
    encode_mip_chain,
    encode_texture,
    texture_format,
)

__all__ = [
    "BLOCK_FORMATS",
    "NORMAL_FORMATS",
    "QUALITIES",
    "SCALAR_FORMATS",
    "TEXTURE_FORMATS",
    "Texture",
    "TextureFormat",
    "block_format",
    "block_grid",
    "decode_blocks",
    "decode_texture",
    "encode_blocks",
    "encode_mip_chain",
    "encode_texture",
    "texture_format",
]
