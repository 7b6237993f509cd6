"""Texture formats of a normal map as the containers store them, block or not, and mip chains.

A texture format names the bytes of one level: a block format (``BLOCK_FORMATS``) or an
uncompressed one made by ``normaltools.codec`` (round to nearest). ``encode_mip_chain`` builds
the chain with ``normaltools.mips`` (unnormalized averages carried down), renormalizes each level
and encodes it: stored codes are never averaged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InvalidDataError, UsageError
from .encoder import BLOCK_FORMATS, block_grid, decode_blocks, encode_blocks


@dataclass(frozen=True)
class TextureFormat:
    """One level's storage: ``block`` formats hold 4×4 blocks of ``unit_bytes``, others texels."""

    name: str
    block: bool
    unit_bytes: int
    encoding: str  # the normal encoding it implies: "xy" or "rgb"
    channels: int  # stored channels (texel formats)
    dtype: str  # texel dtype (texel formats) or "uint8" (block bytes)
    description: str


_ENCODING = {"bc5": "xy", "bc5s": "xy", "bc3n": "xy", "eac-rg11": "xy", "astc4x4": "xy", "bc1": "rgb", "bc7": "rgb"}

#: Every format a DDS or KTX2 output can hold, by the CLI's name.
TEXTURE_FORMATS = {
    **{name: TextureFormat(name, True, size, _ENCODING[name], 0, "uint8", text)
       for name, (size, text) in BLOCK_FORMATS.items()},
    "rgba8": TextureFormat("rgba8", False, 4, "rgb", 4, "uint8", "rgb = n·0.5 + 0.5 at 8 bits, alpha 255"),
    "rg8": TextureFormat("rg8", False, 2, "xy", 2, "uint8", "x, y at 8 bits; z rebuilt"),
    "rg16": TextureFormat("rg16", False, 4, "xy", 2, "uint16", "x, y at 16 bits; z rebuilt"),
    "rgba16f": TextureFormat("rgba16f", False, 8, "rgb", 4, "float16", "rgb = n·0.5 + 0.5 as half floats, alpha 1"),
    # not a normal format: the roughness chain written beside a normal map
    "r8": TextureFormat("r8", False, 1, "scalar", 1, "uint8", "one channel at 8 bits (roughness)"),
}
#: The formats that store normals (the command line's --format choices).
NORMAL_FORMATS = tuple(name for name, spec in TEXTURE_FORMATS.items() if spec.encoding != "scalar")
_BITS = {"uint8": 8, "uint16": 16, "float16": "half"}


def texture_format(name: str) -> TextureFormat:
    """The ``TextureFormat`` called ``name``; ``UsageError`` naming the choices otherwise."""
    try:
        return TEXTURE_FORMATS[name]
    except KeyError:
        raise UsageError(f"texture format must be one of {', '.join(TEXTURE_FORMATS)}, not {name!r}") from None


def encode_texture(normals, *, format: str, quality: str = "normal", backend: str | None = None,
                   queue=None) -> np.ndarray:
    """One level's stored form: (BH, BW, bytes) uint8 blocks, or (H, W, C) texels.

    Parameters
    ----------
    normals : (H, W, 3) array_like
        Unit normals.
    format : str
        One of ``TEXTURE_FORMATS``.
    """
    spec = texture_format(format)
    if spec.encoding == "scalar":
        raise UsageError(f"{format} stores one channel, not normals; use one of {', '.join(NORMAL_FORMATS)}")
    if spec.block:
        return encode_blocks(normals, format=format, quality=quality, backend=backend, queue=queue)
    from ..codec import encode_normals, opaque_value

    normals = np.asarray(normals)
    if normals.ndim != 3 or normals.shape[2] != 3 or 0 in normals.shape:
        raise InvalidDataError(f"a normal map is an (H, W, 3) array; got shape {normals.shape}")
    stored = encode_normals(normals, encoding=spec.encoding, bits=_BITS[spec.dtype], backend=backend, queue=queue)
    if spec.channels == 4:
        alpha = np.full(stored.shape[:2] + (1,), opaque_value(stored.dtype), stored.dtype)
        stored = np.concatenate([stored, alpha], axis=2)
    return np.ascontiguousarray(stored)


def decode_texture(data, *, format: str, height: int, width: int) -> np.ndarray:
    """The inverse of ``encode_texture``: (height, width, 3) float32 unit normals."""
    spec = texture_format(format)
    if spec.encoding == "scalar":
        raise UsageError(f"{format} stores one channel, not normals")
    if spec.block:
        return decode_blocks(data, format=format, height=height, width=width)
    from ..codec import decode_normals

    data = np.asarray(data)
    if data.shape != (height, width, spec.channels) or data.dtype != np.dtype(spec.dtype):
        raise InvalidDataError(f"{format} texels of a {height}×{width} image are ({height}, {width}, "
                               f"{spec.channels}) {spec.dtype}, not {data.shape} {data.dtype}")
    return decode_normals(data[:, :, :3] if spec.channels == 4 else data, encoding=spec.encoding, backend="numpy")


def level_bytes(format: str, height: int, width: int) -> int:
    """Bytes of one level of ``format`` at ``height`` × ``width``."""
    spec = texture_format(format)
    if spec.block:
        rows, columns = block_grid(height, width)
        return rows * columns * spec.unit_bytes
    return height * width * spec.unit_bytes


def renormalized(level) -> np.ndarray:
    """Unit vectors of an unnormalized mip level; a texel with no direction (|n̄| ≤ 1e-6, the
    average of opposite normals) becomes (0, 0, 1)."""
    level = np.asarray(level, dtype=np.float32)
    length = np.sqrt(np.einsum("...i,...i->...", level, level))
    valid = length > 1e-6
    unit = level / np.where(valid, length, np.float32(1))[..., None]
    if not valid.all():
        unit[~valid] = (0.0, 0.0, 1.0)
    return unit


def encode_mip_chain(normals, *, format: str, quality: str = "normal", mips: bool = True, border: str = "wrap",
                     filter: str = "box", levels: int | None = None, backend: str | None = None, queue=None):
    """Encode a normal map and (with ``mips``) its full mip chain, level 0 first.

    Returns
    -------
    levels : list of ndarray
        ``encode_texture`` of each renormalized level.
    chain : list of (H_k, W_k, 3) float32
        The unnormalized averages (``normal_mip_chain``), whose lengths are the spread.
    """
    from ..mips import normal_mip_chain

    texture_format(format)
    chain = normal_mip_chain(normals, border=border, filter=filter, levels=levels if mips else 1,
                             backend=backend, queue=queue)
    encoded = [encode_texture(renormalized(level), format=format, quality=quality, backend=backend, queue=queue)
               for level in chain]
    return encoded, chain
