"""NumPy reference of the block codec (``normaltools.blocks``): BC4/BC1 blocks and the D3D
decoders (``bc4``, ``decode``), the BC5 / BC3n / BC1 normal-map encoders and the BC4 encoder of
one scalar channel (``encode``). Written for clarity; the ground truth the OpenCL BC5 and BC4
kernels are tested against. Imports NumPy only.
"""

from .decode import decode_channels, decode_normals, rebuild_z
from .encode import blocks_of, encode_bc1, encode_bc4, encode_two_channel, image_of

__all__ = [
    "blocks_of",
    "decode_channels",
    "decode_normals",
    "encode_bc1",
    "encode_bc4",
    "encode_two_channel",
    "image_of",
    "rebuild_z",
]
