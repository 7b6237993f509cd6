"""GPU block compression of normal maps (docs/conventions.md, "GPU block formats").

``encode_blocks`` / ``decode_blocks`` are the codec (BC5 UNORM and SNORM as an OpenCL kernel with
a NumPy reference; BC3n, BC1; BC7, EAC RG11 and ASTC 4×4 through maintained libraries, the
``[formats]`` extra); ``encode_texture`` / ``decode_texture`` add the uncompressed texture formats
and ``encode_mip_chain`` the normal-aware mips (``normaltools.mips``) for the DDS and KTX2 writers.
"""

from .encoder import BLOCK_FORMATS, QUALITIES, block_grid, decode_blocks, encode_blocks
from .textures import NORMAL_FORMATS, TEXTURE_FORMATS, decode_texture, encode_mip_chain, encode_texture, texture_format

__all__ = ["BLOCK_FORMATS", "NORMAL_FORMATS", "QUALITIES", "TEXTURE_FORMATS", "block_grid", "decode_blocks", "decode_texture",
           "encode_blocks", "encode_mip_chain", "encode_texture", "texture_format"]
