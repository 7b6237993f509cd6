"""Block encoding and decoding of normal maps: the public functions and their dispatch.

BC5 (UNORM ``bc5``, SNORM ``bc5s``) runs as the OpenCL kernel ``kernels/blocks.cl`` or its NumPy
reference (``normaltools.reference.blocks``, the same algorithm step for step); BC3n and BC1 are
NumPy only (comparison and legacy formats); BC7, EAC RG11 and ASTC 4×4 go to maintained libraries
(``normaltools.blocks.external``). Every format is decoded by the project's own D3D-rule decoder
(the BC family) or by the library's decoder, and measured with the same angle.
"""

from __future__ import annotations

import numpy as np

from .. import runtime
from ..errors import InvalidDataError, UsageError

#: Encoder qualities.
QUALITIES = {
    "fast": "range endpoints and one weighted least-squares refit; each channel's nearest indices",
    "normal": "endpoints searched within ±2 codes of the range; indices chosen jointly for the angle",
    "best": "±4 codes, then descent on the rebuilt normal's error; minutes at 4096² on 2 cores",
}
#: Block formats → (bytes per 4×4 block, what is stored).
BLOCK_FORMATS = {
    "bc5": (16, "BC5 UNORM: x in R, y in G (two BC4 blocks); z rebuilt"),
    "bc5s": (16, "BC5 SNORM: as bc5, signed (stores 0 exactly)"),
    "bc3n": (16, "BC3n / DXT5nm: x in alpha, y in the colour block's green (R = 1, B = 0)"),
    "bc1": (8, "BC1: rgb = n·0.5 + 0.5 at 5:6:5, for comparison and old targets"),
    "bc7": (16, "BC7 (etcpak): rgb = n·0.5 + 0.5, alpha 1"),
    "eac-rg11": (16, "EAC RG11 (etcpak): x in R, y in G at 11 bits; z rebuilt"),
    "astc4x4": (16, "ASTC 4×4 LDR (astcenc, normal mode): x in RGB, y in A; z rebuilt"),
}
_KERNEL_FORMATS = {"bc5": False, "bc5s": True}
_KERNEL_QUALITY = {"fast": {"RADIUS": 0}, "normal": {"RADIUS": 2, "JOINT": None},
                   "best": {"RADIUS": 4, "JOINT": None, "DESCENT": None}}


def _check_normals(normals):
    normals = np.asarray(normals)
    if normals.ndim != 3 or normals.shape[2] != 3 or 0 in normals.shape:
        raise InvalidDataError(f"a normal map is an (H, W, 3) array; got shape {normals.shape}")
    normals = np.ascontiguousarray(normals, dtype=np.float32)
    if not np.isfinite(normals).all():
        raise InvalidDataError("the normal map contains NaN or infinite values")
    return normals


def check_block_options(format: str, quality: str = "normal") -> None:
    if format not in BLOCK_FORMATS:
        raise UsageError(f"block format must be one of {', '.join(BLOCK_FORMATS)}, not {format!r}")
    if quality not in QUALITIES:
        raise UsageError(f"quality must be one of {', '.join(QUALITIES)}, not {quality!r}")


def block_grid(height: int, width: int) -> tuple[int, int]:
    """Blocks down and across for an image: ``ceil(n / 4)`` each."""
    return -(-int(height) // 4), -(-int(width) // 4)


def encode_blocks(normals, *, format: str = "bc5", quality: str = "normal", backend: str | None = None,
                  queue=None) -> np.ndarray:
    """Compress a normal map into GPU blocks, choosing codes for the angle of the rebuilt normal.

    Parameters
    ----------
    normals : (H, W, 3) array_like
        Unit normals (tangent space: z ≥ 0). Any size: blocks at the edge repeat the edge texels.
    format : {"bc5", "bc5s", "bc3n", "bc1", "bc7", "eac-rg11", "astc4x4"}
    quality : {"fast", "normal", "best"}
        For bc5, bc5s and bc3n (``QUALITIES``); the library formats map it to their own presets.

    Returns
    -------
    blocks : (ceil(H/4), ceil(W/4), B) uint8
        B bytes per block (``BLOCK_FORMATS``), blocks in row-major order: the bytes a DDS or KTX2
        level holds.

    Notes
    -----
    The error minimized is ``|n − n̂|² = 2 − 2 cos θ`` with ``n̂ = (x, y, sqrt(max(0, 1 − x² − y²)))``
    rebuilt from the decoded codes (``docs/blocks.md`` has the steps and the measured errors).
    """
    check_block_options(format, quality)
    normals = _check_normals(normals)
    if format in ("bc7", "eac-rg11", "astc4x4"):
        from . import external

        return external.encode(normals, format=format, quality=quality)
    if format not in _KERNEL_FORMATS:
        from ..reference import blocks as reference

        if format == "bc1":
            return reference.encode_bc1(normals)
        return reference.encode_two_channel(normals, format=format, quality=quality)

    def numpy():
        from ..reference import blocks as reference

        return reference.encode_two_channel(normals, format=format, quality=quality)

    return runtime.dispatch(backend, queue, numpy=numpy, opencl=lambda queue: _opencl_encode_bc5(
        queue, normals, _KERNEL_FORMATS[format], quality))


def decode_blocks(blocks, *, format: str, height: int, width: int, return_channels: bool = False):
    """Decompress blocks to unit normals, as a shader reads them.

    Parameters
    ----------
    blocks : (ceil(height/4), ceil(width/4), B) uint8
    format : str
        One of ``BLOCK_FORMATS``.
    return_channels : bool
        Also return the decoded channel values (x, y in [−1, 1] for the two-channel formats, rgb
        in [0, 1] for bc1 and bc7), float64.

    Returns
    -------
    normals : (height, width, 3) float32
        Two-channel formats rebuild ``z = sqrt(max(0, 1 − x² − y²))`` (normalized where
        ``x² + y² > 1``); rgb formats are expanded and normalized (a texel with no direction
        becomes (0, 0, 1)). The BC family follows the D3D rule: interpolants exact, not rounded.
    """
    check_block_options(format)
    blocks = np.asarray(blocks)
    expected = block_grid(height, width) + (BLOCK_FORMATS[format][0],)
    if blocks.dtype != np.uint8 or blocks.shape != expected:
        raise InvalidDataError(f"{format} blocks of a {height}×{width} image are a {expected} uint8 array, "
                               f"not {blocks.shape} {blocks.dtype}")
    from ..reference import blocks as reference

    if format in ("bc7", "eac-rg11", "astc4x4"):
        from . import external

        channels = external.decode(blocks, format=format, height=height, width=width)
    else:
        channels = reference.decode_channels(blocks, format=format, height=height, width=width)
    if channels.shape[2] == 2:
        normals = reference.rebuild_z(channels)
    else:
        n = channels * 2 - 1
        length = np.linalg.norm(n, axis=-1, keepdims=True)
        normals = np.where(length > 0.01, n / np.maximum(length, 1e-12), np.array([0.0, 0.0, 1.0]))
    normals = normals.astype(np.float32)
    return (normals, channels) if return_channels else normals


def kernel_options(signed: bool, quality: str) -> tuple[str, ...]:
    """The build options of ``kernels/blocks.cl`` for bc5 (or bc5s, ``signed``) at ``quality``."""
    defines = dict(_KERNEL_QUALITY[quality])
    if signed:
        defines["SIGNED"] = None
    return runtime.build_options(defines)


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant this module can build: the kernel's formats × qualities."""
    return [("blocks", kernel_options(signed, quality))
            for signed in _KERNEL_FORMATS.values() for quality in _KERNEL_QUALITY]


def _opencl_encode_bc5(queue, normals, signed, quality):
    import pyopencl.array as cl_array

    height, width = normals.shape[:2]
    rows, columns = block_grid(height, width)
    kernel = runtime.get_kernel(queue.context, "blocks", "encode_bc5", kernel_options(signed, quality))
    source = cl_array.to_device(queue, normals.reshape(-1))
    target = cl_array.empty(queue, rows * columns * 16, np.uint8)
    kernel(queue, (columns, rows), None, source.data, np.int32(height), np.int32(width), target.data)
    return target.get().reshape(rows, columns, 16)
