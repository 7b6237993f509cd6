"""The texture-format registry: every format a DDS or KTX2 file of this project holds, one row each.

A row (``TextureFormat``) says everything about a format that any module needs — its bytes (4×4
blocks or texels), what the values mean (normals as ``xy`` or ``rgb``, or one ``scalar`` channel:
heights, roughness, AO), its DXGI code and legacy FourCC (DDS), its VkFormat and data format
descriptor (KTX2), its encoder and its decoder — so that the codec, the containers and the command
line look a format up here once and never test its name. Adding a format is one row (and its
per-block functions in ``encoder``).

``encode_texture`` / ``decode_texture`` are one level's stored form; ``encode_mip_chain`` builds
the chain with ``normaltools.mips`` (unnormalized averages carried down; normals renormalized per
level, scalars stored as their plain averages) and encodes each level: stored codes are never
averaged. A ``Texture`` is what a container holds: a format, a size, 2-D or cube, and its levels.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from typing import Literal, overload

import numpy as np

from ..errors import InvalidDataError, UsageError
from ..runtime import aligned_empty, core_count
from ..vectors import DECODED_MIN_LENGTH, UNIT_OR_FLAT_MIN_LENGTH, normal_field, unit_or
from . import encoder
from .encoder import QUALITIES, block_grid, check_quality, check_scalars

# --- Khronos Data Format Specification 1.3 (khr_df.h): the KTX2 descriptor of each format -------

#: Colour models, sample data types and channel ids of khr_df.h.
KHR_DF_MODEL_RGBSDA, KHR_DF_MODEL_BC1A, KHR_DF_MODEL_BC3, KHR_DF_MODEL_BC4 = 1, 128, 130, 131
KHR_DF_MODEL_BC5, KHR_DF_MODEL_BC7, KHR_DF_MODEL_ETC2, KHR_DF_MODEL_ASTC = 132, 134, 161, 162
KHR_DF_SAMPLE_DATATYPE_SIGNED, KHR_DF_SAMPLE_DATATYPE_FLOAT = 0x40, 0x80
CHANNEL_RED, CHANNEL_GREEN, CHANNEL_BLUE, CHANNEL_ALPHA = 0, 1, 2, 15  # also BC4/BC5/ETC2 red, green; BCn colour = 0
#: Sample lower and upper bounds: unsigned and signed normalized blocks, float samples.
UNORM_BLOCK = (0, 0xFFFFFFFF)
SNORM_BLOCK = (0x80000000, 0x7FFFFFFF)
FLOAT_RANGE = (0xBF800000, 0x3F800000)  # -1.0f, 1.0f
_SIGNED = KHR_DF_SAMPLE_DATATYPE_SIGNED
_RGBA = (CHANNEL_RED, CHANNEL_GREEN, CHANNEL_BLUE, CHANNEL_ALPHA)


@dataclass(frozen=True)
class TextureFormat:
    """One format's row. A sample is (bit offset, bit length, channel with qualifiers, lower, upper)."""

    name: str  # the command line's --format name
    description: str
    block: bool  # 4×4 blocks of unit_bytes, or texels of unit_bytes
    unit_bytes: int
    channels: int  # texel formats: stored channels; block formats: the values a block decodes to
    encoding: str  # what the values are: "xy" or "rgb" normals, or one "scalar" channel
    dtype: str  # texel dtype, or "uint8" (block bytes)
    dxgi: int | None  # DXGI_FORMAT (dxgiformat.h); None: no DDS form
    fourcc: bytes | None  # the legacy DDS FourCC, if it has one
    vk_format: int  # VkFormat (vulkan_core.h)
    dfd_model: int  # KHR_DF_MODEL_*
    type_size: int  # KTX2 typeSize
    samples: tuple
    encode: Callable  # (values, *, quality, backend, queue) → stored level
    decode: Callable  # (stored, *, height, width) → normals (H, W, 3) or values (H, W), float32
    decode_channels: Callable | None = None  # block formats: (blocks, *, height, width) → channels, float64
    signed: bool = False  # scalar formats: values in [−1, 1], else [0, 1]

    @property
    def normals(self) -> bool:
        """Whether the format stores normals (else one scalar channel)."""
        return self.encoding != "scalar"

    @property
    def value_range(self) -> tuple[float, float]:
        """The values a scalar format stores (encoders clamp to it)."""
        return (-1.0, 1.0) if self.signed else (0.0, 1.0)


# --- encoders and decoders of the texel formats, and of blocks as normals or values ----------------


def _encode_texels(normals, *, encoding, bits, alpha, quality="normal", backend=None, queue=None):
    from ..codec import encode_normals, with_opaque_alpha

    stored = encode_normals(normals, encoding=encoding, bits=bits, backend=backend, queue=queue)
    return np.ascontiguousarray(with_opaque_alpha(stored) if alpha else stored)


def _decode_texels(data, *, encoding, height, width):
    from ..codec import decode_normals

    return decode_normals(data[:, :, :3] if data.shape[2] == 4 else data, encoding=encoding, backend="numpy")


def _encode_unorm8(values, *, quality="normal", backend=None, queue=None):
    """Round to nearest: code k holds [(k − ½)/255, (k + ½)/255); outside [0, 1] clamped."""
    return np.rint(np.clip(np.asarray(values, np.float64), 0, 1) * 255).astype(np.uint8)[:, :, None]


def _decode_unorm8(data, *, height, width):
    return (data[:, :, 0] / np.float32(255)).astype(np.float32)


def _xy_normals(channels):
    from ..reference.blocks import rebuild_z

    return rebuild_z(channels)


def _rgb_normals(channels):
    n = channels * 2 - 1
    return unit_or(n, np.array([0.0, 0.0, 1.0]), min_length=DECODED_MIN_LENGTH)


#: What a block format's decoded channels mean, by encoding.
_FROM_CHANNELS = {"xy": _xy_normals, "rgb": _rgb_normals, "scalar": lambda channels: channels[:, :, 0]}


def _decode_block_format(blocks, *, channels, encoding, height, width):
    return _FROM_CHANNELS[encoding](channels(blocks, height=height, width=width)).astype(np.float32)


def _block_format(
    name,
    description,
    unit_bytes,
    channels,
    encoding,
    *,
    dxgi,
    fourcc,
    vk_format,
    dfd_model,
    samples,
    encode,
    decode_channels,
    signed=False,
):
    return TextureFormat(
        name,
        description,
        True,
        unit_bytes,
        channels,
        encoding,
        "uint8",
        dxgi,
        fourcc,
        vk_format,
        dfd_model,
        1,
        samples,
        encode,
        partial(_decode_block_format, channels=decode_channels, encoding=encoding),
        decode_channels,
        signed,
    )


def _reference(format):
    return partial(encoder.decode_reference, format=format)


def _external(format):
    return partial(encoder.encode_external, format=format), partial(encoder.decode_external, format=format)


def _bc4(name, signed):
    return _block_format(
        name,
        f"BC4 {'SNORM: one signed channel in [−1, 1]' if signed else 'UNORM: one channel in [0, 1]'} "
        "(heights, roughness, AO)",
        8,
        1,
        "scalar",
        dxgi=81 if signed else 80,
        fourcc=None if signed else b"ATI1",
        vk_format=140 if signed else 139,
        dfd_model=KHR_DF_MODEL_BC4,
        samples=((0, 64, CHANNEL_RED | (_SIGNED if signed else 0), *(SNORM_BLOCK if signed else UNORM_BLOCK)),),
        encode=partial(encoder.encode_bc4, signed=signed),
        decode_channels=_reference(name),
        signed=signed,
    )


_BC7, _EAC, _ASTC = _external("bc7"), _external("eac-rg11"), _external("astc4x4")

#: Every format a DDS or KTX2 output can hold, by the command line's name. DXGI codes from
#: dxgiformat.h, VkFormats from vulkan_core.h, models from khr_df.h.
TEXTURE_FORMATS = {
    spec.name: spec
    for spec in (
        _block_format(
            "bc5",
            "BC5 UNORM: x in R, y in G (two BC4 blocks); z rebuilt",
            16,
            2,
            "xy",
            dxgi=83,
            fourcc=b"ATI2",
            vk_format=141,
            dfd_model=KHR_DF_MODEL_BC5,
            samples=((0, 64, CHANNEL_RED, *UNORM_BLOCK), (64, 64, CHANNEL_GREEN, *UNORM_BLOCK)),
            encode=partial(encoder.encode_bc5, signed=False),
            decode_channels=_reference("bc5"),
        ),
        _block_format(
            "bc5s",
            "BC5 SNORM: as bc5, signed (stores 0 exactly)",
            16,
            2,
            "xy",
            dxgi=84,
            fourcc=None,
            vk_format=142,
            dfd_model=KHR_DF_MODEL_BC5,
            samples=((0, 64, CHANNEL_RED | _SIGNED, *SNORM_BLOCK), (64, 64, CHANNEL_GREEN | _SIGNED, *SNORM_BLOCK)),
            encode=partial(encoder.encode_bc5, signed=True),
            decode_channels=_reference("bc5s"),
        ),
        _block_format(
            "bc3n",
            "BC3n / DXT5nm: x in alpha, y in the colour block's green (R = 1, B = 0)",
            16,
            2,
            "xy",
            dxgi=77,
            fourcc=b"DXT5",
            vk_format=137,
            dfd_model=KHR_DF_MODEL_BC3,
            samples=((0, 64, CHANNEL_ALPHA, *UNORM_BLOCK), (64, 64, 0, *UNORM_BLOCK)),
            encode=encoder.encode_bc3n,
            decode_channels=_reference("bc3n"),
        ),
        _block_format(
            "bc1",
            "BC1: rgb = n·0.5 + 0.5 at 5:6:5, for comparison and old targets",
            8,
            3,
            "rgb",
            dxgi=71,
            fourcc=b"DXT1",
            vk_format=131,
            dfd_model=KHR_DF_MODEL_BC1A,
            samples=((0, 64, 0, *UNORM_BLOCK),),
            encode=encoder.encode_bc1,
            decode_channels=_reference("bc1"),
        ),
        _block_format(
            "bc7",
            "BC7 (etcpak): rgb = n·0.5 + 0.5, alpha 1",
            16,
            3,
            "rgb",
            dxgi=98,
            fourcc=None,
            vk_format=145,
            dfd_model=KHR_DF_MODEL_BC7,
            samples=((0, 128, 0, *UNORM_BLOCK),),
            encode=_BC7[0],
            decode_channels=_BC7[1],
        ),
        _block_format(
            "eac-rg11",
            "EAC RG11 (etcpak): x in R, y in G at 11 bits; z rebuilt",
            16,
            2,
            "xy",
            dxgi=None,
            fourcc=None,
            vk_format=155,
            dfd_model=KHR_DF_MODEL_ETC2,
            samples=((0, 64, CHANNEL_RED, *UNORM_BLOCK), (64, 64, CHANNEL_GREEN, *UNORM_BLOCK)),
            encode=_EAC[0],
            decode_channels=_EAC[1],
        ),
        _block_format(
            "astc4x4",
            "ASTC 4×4 LDR (astcenc, normal mode): x in RGB, y in A; z rebuilt",
            16,
            2,
            "xy",
            dxgi=None,
            fourcc=None,
            vk_format=157,
            dfd_model=KHR_DF_MODEL_ASTC,
            samples=((0, 128, 0, *UNORM_BLOCK),),
            encode=_ASTC[0],
            decode_channels=_ASTC[1],
        ),
        _bc4("bc4", False),
        _bc4("bc4s", True),
        TextureFormat(
            "rgba8",
            "rgb = n·0.5 + 0.5 at 8 bits, alpha 255",
            False,
            4,
            4,
            "rgb",
            "uint8",
            28,
            None,
            37,
            KHR_DF_MODEL_RGBSDA,
            1,
            tuple((8 * i, 8, c, 0, 255) for i, c in enumerate(_RGBA)),
            partial(_encode_texels, encoding="rgb", bits=8, alpha=True),
            partial(_decode_texels, encoding="rgb"),
        ),
        TextureFormat(
            "rg8",
            "x, y at 8 bits; z rebuilt",
            False,
            2,
            2,
            "xy",
            "uint8",
            49,
            None,
            16,
            KHR_DF_MODEL_RGBSDA,
            1,
            ((0, 8, CHANNEL_RED, 0, 255), (8, 8, CHANNEL_GREEN, 0, 255)),
            partial(_encode_texels, encoding="xy", bits=8, alpha=False),
            partial(_decode_texels, encoding="xy"),
        ),
        TextureFormat(
            "rg16",
            "x, y at 16 bits; z rebuilt",
            False,
            4,
            2,
            "xy",
            "uint16",
            35,
            None,
            77,
            KHR_DF_MODEL_RGBSDA,
            2,
            ((0, 16, CHANNEL_RED, 0, 65535), (16, 16, CHANNEL_GREEN, 0, 65535)),
            partial(_encode_texels, encoding="xy", bits=16, alpha=False),
            partial(_decode_texels, encoding="xy"),
        ),
        TextureFormat(
            "rgba16f",
            "rgb = n·0.5 + 0.5 as half floats, alpha 1",
            False,
            8,
            4,
            "rgb",
            "float16",
            10,
            None,
            97,
            KHR_DF_MODEL_RGBSDA,
            2,
            tuple((16 * i, 16, c | KHR_DF_SAMPLE_DATATYPE_FLOAT | _SIGNED, *FLOAT_RANGE) for i, c in enumerate(_RGBA)),
            partial(_encode_texels, encoding="rgb", bits="half", alpha=True),
            partial(_decode_texels, encoding="rgb"),
        ),
        TextureFormat(
            "r8",
            "one channel at 8 bits (roughness, heights)",
            False,
            1,
            1,
            "scalar",
            "uint8",
            61,
            None,
            9,
            KHR_DF_MODEL_RGBSDA,
            1,
            ((0, 8, CHANNEL_RED, 0, 255),),
            _encode_unorm8,
            _decode_unorm8,
        ),
    )
}
#: The formats that store normals (height2normal's --format choices).
NORMAL_FORMATS = tuple(name for name, spec in TEXTURE_FORMATS.items() if spec.normals)
#: The formats that store one scalar channel (convert's other --format choices).
SCALAR_FORMATS = tuple(name for name, spec in TEXTURE_FORMATS.items() if not spec.normals)
#: The block formats → (bytes per 4×4 block, what is stored).
BLOCK_FORMATS = {name: (spec.unit_bytes, spec.description) for name, spec in TEXTURE_FORMATS.items() if spec.block}


def texture_format(name: str) -> TextureFormat:
    """The ``TextureFormat`` called ``name``.

    Parameters
    ----------
    name : str
        One of ``TEXTURE_FORMATS``.

    Returns
    -------
    TextureFormat

    Raises
    ------
    UsageError
        No such format (the message names the choices).
    """
    try:
        return TEXTURE_FORMATS[name]
    except (KeyError, TypeError):
        raise UsageError(f"texture format must be one of {', '.join(TEXTURE_FORMATS)}, not {name!r}") from None


def block_format(name: str) -> TextureFormat:
    """The block format called ``name``; ``UsageError`` naming the choices otherwise."""
    spec = TEXTURE_FORMATS.get(name) if isinstance(name, str) else None
    if spec is None or not spec.block:
        raise UsageError(f"block format must be one of {', '.join(BLOCK_FORMATS)}, not {name!r}")
    return spec


def _checked_values(values, spec):
    return normal_field(values, floats_only=False) if spec.normals else check_scalars(values)


def encode_blocks(
    values, *, format: str = "bc5", quality: str = "normal", backend: str | None = None, queue=None
) -> np.ndarray:
    """Compress a normal map (or, for bc4 and bc4s, one scalar channel) into GPU blocks.

    Parameters
    ----------
    values : (H, W, 3) array_like, or (H, W) for a scalar format
        Unit normals (tangent space: z ≥ 0), or values in [0, 1] (bc4) / [−1, 1] (bc4s; clamped
        to the range). Any size: blocks at the edge repeat the edge texels.
    format : {"bc5", "bc5s", "bc3n", "bc1", "bc7", "eac-rg11", "astc4x4", "bc4", "bc4s"}
    quality : {"fast", "normal", "best"}
        For bc5, bc5s, bc3n, bc4 and bc4s (``QUALITIES``); the library formats map it to their own
        presets.

    Returns
    -------
    blocks : (ceil(H/4), ceil(W/4), B) uint8
        B bytes per block (``BLOCK_FORMATS``), blocks in row-major order: the bytes a DDS or KTX2
        level holds.

    Notes
    -----
    For normals the error minimized is ``|n − n̂|² = 2 − 2 cos θ`` with
    ``n̂ = (x, y, sqrt(max(0, 1 − x² − y²)))`` rebuilt from the decoded codes; for a scalar it is
    the value's own squared error (``docs/blocks.md`` has the steps and the measured errors).
    """
    spec = block_format(format)
    check_quality(quality)
    return spec.encode(_checked_values(values, spec), quality=quality, backend=backend, queue=queue)


@overload
def decode_blocks(
    blocks, *, format: str, height: int, width: int, return_channels: Literal[False] = ...
) -> np.ndarray: ...
@overload
def decode_blocks(
    blocks, *, format: str, height: int, width: int, return_channels: Literal[True]
) -> tuple[np.ndarray, np.ndarray]: ...
def decode_blocks(blocks, *, format: str, height: int, width: int, return_channels: bool = False):
    """Decompress blocks as a shader reads them.

    Parameters
    ----------
    blocks : (ceil(height/4), ceil(width/4), B) uint8
    format : str
        One of ``BLOCK_FORMATS``.
    return_channels : bool
        Also return the decoded channel values (x, y in [−1, 1] for the two-channel formats, rgb
        in [0, 1] for bc1 and bc7, the value for bc4 and bc4s), (height, width, C) float64.

    Returns
    -------
    normals : (height, width, 3) float32, or values : (height, width) float32 for bc4 / bc4s
        Two-channel formats rebuild ``z = sqrt(max(0, 1 − x² − y²))`` (normalized where
        ``x² + y² > 1``); rgb formats are expanded and normalized (a texel with no direction
        becomes (0, 0, 1)). The BC family follows the D3D rule: interpolants exact, not rounded.
    """
    spec = block_format(format)
    blocks = np.asarray(blocks)
    expected = block_grid(height, width) + (spec.unit_bytes,)
    if blocks.dtype != np.uint8 or blocks.shape != expected:
        raise InvalidDataError(
            f"{format} blocks of a {height}×{width} image are a {expected} uint8 array, "
            f"not {blocks.shape} {blocks.dtype}"
        )
    if not return_channels:
        return spec.decode(blocks, height=height, width=width)
    assert spec.decode_channels is not None  # every block format has one
    channels = spec.decode_channels(blocks, height=height, width=width)
    return _FROM_CHANNELS[spec.encoding](channels).astype(np.float32), channels


def encode_texture(
    values, *, format: str, quality: str = "normal", backend: str | None = None, queue=None
) -> np.ndarray:
    """One level's stored form: (BH, BW, bytes) uint8 blocks, or (H, W, C) texels.

    Parameters
    ----------
    values : (H, W, 3) array_like, or (H, W) for a scalar format
        Unit normals, or one channel (``TextureFormat.value_range``; clamped to it).
    format : str
        One of ``TEXTURE_FORMATS``.

    Returns
    -------
    ndarray
        (BH, BW, bytes) uint8 blocks, or (H, W, C) texels for an uncompressed format.
    """
    spec = texture_format(format)
    if spec.block:
        return encode_blocks(values, format=format, quality=quality, backend=backend, queue=queue)
    if spec.normals:
        values = np.asarray(values)
        if values.ndim != 3 or values.shape[2] != 3 or 0 in values.shape:
            raise InvalidDataError(f"a normal map is an (H, W, 3) array; got shape {values.shape}")
    else:
        values = check_scalars(values)
    return spec.encode(values, quality=quality, backend=backend, queue=queue)


def decode_texture(data, *, format: str, height: int, width: int) -> np.ndarray:
    """The inverse of ``encode_texture``.

    Parameters
    ----------
    data : ndarray
        One level's stored form, as ``encode_texture`` returns it.
    format : str
        One of ``TEXTURE_FORMATS``.
    height, width : int
        The level's size in texels.

    Returns
    -------
    (height, width, 3) float32 unit normals, or (height, width) float32 values for a scalar format
    """
    spec = texture_format(format)
    if spec.block:
        return decode_blocks(data, format=format, height=height, width=width)
    data = np.asarray(data)
    if data.shape != (height, width, spec.channels) or data.dtype != np.dtype(spec.dtype):
        raise InvalidDataError(
            f"{format} texels of a {height}×{width} image are ({height}, {width}, "
            f"{spec.channels}) {spec.dtype}, not {data.shape} {data.dtype}"
        )
    return spec.decode(data, height=height, width=width)


def level_bytes(format: str, height: int, width: int) -> int:
    """Bytes of one level of ``format`` at ``height`` × ``width``."""
    spec = texture_format(format)
    if spec.block:
        rows, columns = block_grid(height, width)
        return rows * columns * spec.unit_bytes
    return height * width * spec.unit_bytes


def renormalized(level) -> np.ndarray:
    """Unit vectors of an unnormalized mip level; a texel with no direction (|n̄| ≤
    ``UNIT_OR_FLAT_MIN_LENGTH``, 1e-6: the average of opposite normals) becomes (0, 0, 1)."""
    level = np.asarray(level, dtype=np.float32)
    if level.ndim < 2:
        return _renormalized(level)
    # By bands of about RENORMALIZE_BAND texels: the temporaries stay in cache and are not
    # allocated (and first touched) at the whole level's size. Each texel's arithmetic is its
    # own, so the bits are those of one pass.
    unit = aligned_empty(level.shape, np.float32)  # the encoder's kernel then reads it in place
    rows = max(1, RENORMALIZE_BAND // max(1, int(np.prod(level.shape[1:-1]))))
    tops = range(0, level.shape[0], rows)

    def band(top):
        unit[top : top + rows] = _renormalized(level[top : top + rows])

    workers = min(core_count(), len(tops))
    if workers > 1:  # NumPy's loops release the GIL: the bands run side by side (4096²: 0.14 → 0.08 s)
        with ThreadPoolExecutor(workers) as pool:
            list(pool.map(band, tops))
    else:
        for top in tops:
            band(top)
    return unit


#: Texels per band of ``renormalized`` (its temporaries: about 1 MB).
RENORMALIZE_BAND = 65536


def _renormalized(level) -> np.ndarray:
    # The length by einsum, not unit_or's linalg.norm: the two round differently in float64 (and
    # may in float32 on another NumPy build), and the stored mip levels keep their bits.
    length = np.sqrt(np.einsum("...i,...i->...", level, level))
    valid = length > UNIT_OR_FLAT_MIN_LENGTH
    unit = level / np.where(valid, length, np.float32(1))[..., None]
    if not valid.all():
        unit[~valid] = (0.0, 0.0, 1.0)
    return unit


def encode_mip_chain(
    values,
    *,
    format: str,
    quality: str = "normal",
    mips: bool = True,
    border: str = "wrap",
    filter: str = "box",
    levels: int | None = None,
    backend: str | None = None,
    queue=None,
):
    """Encode a normal map (or one scalar channel) and, with ``mips``, its full mip chain, level 0 first.

    Parameters
    ----------
    values : (H, W, 3) array_like, or (H, W) for a scalar format
        Unit normals, or one channel, as for ``encode_texture``.
    format : str
        One of ``TEXTURE_FORMATS``.
    quality : str
        One of ``QUALITIES``.
    mips : bool
        The full chain; else level 0 only.
    border : str
        One of ``borders.BORDERS``, for the mip filter's taps.
    filter : str
        One of ``MIP_FILTERS``.
    levels : int, optional
        Levels to build with ``mips`` (default all, down to 1 × 1).
    backend : {"auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    levels : list of ndarray
        ``encode_texture`` of each level: normals renormalized, scalars as averaged.
    chain : list of (H_k, W_k, 3) float32, or (H_k, W_k) for a scalar format
        The unnormalized averages (``mip_chain``), whose lengths are the normals' spread.
    """
    from ..mips import mip_chain, normal_mip_chain

    spec = texture_format(format)
    count = levels if mips else 1
    if spec.normals:
        chain = normal_mip_chain(values, border=border, filter=filter, levels=count, backend=backend, queue=queue)
        stored = [renormalized(level) for level in chain]
    else:
        chain = mip_chain(
            check_scalars(values), border=border, filter=filter, levels=count, backend=backend, queue=queue
        )
        stored = chain
    encoded = [encode_texture(level, format=format, quality=quality, backend=backend, queue=queue) for level in stored]
    return encoded, chain


@dataclass
class Texture:
    """A texture ready for a container: one of ``TEXTURE_FORMATS``, a level-0 size, 2-D or a cube
    map, and ``levels[k]``, level k's array as ``encode_texture`` returns it ((BH, BW, bytes) uint8
    blocks or (H, W, C) texels), with a leading axis of 6 faces (+X, −X, +Y, −Y, +Z, −Z) for a cube."""

    format: str
    height: int
    width: int
    levels: list
    cube: bool = False

    def level_size(self, k: int) -> tuple[int, int]:
        return max(1, self.height >> k), max(1, self.width >> k)

    def level_shape(self, k: int) -> tuple[int, ...]:
        spec = texture_format(self.format)
        h, w = self.level_size(k)
        shape = (block_grid(h, w) + (spec.unit_bytes,)) if spec.block else (h, w, spec.channels)
        return ((6,) if self.cube else ()) + shape

    def level_dtype(self) -> np.dtype:
        return np.dtype(texture_format(self.format).dtype)

    def face_bytes(self, k: int) -> int:
        h, w = self.level_size(k)
        return level_bytes(self.format, h, w)

    def check(self, path=None) -> Texture:
        """Raise ``InvalidDataError`` unless every level has the shape and dtype its format needs
        and float texels are finite (``path``, if given, begins the message)."""
        try:
            return self._check()
        except InvalidDataError as error:
            raise InvalidDataError(f"{path}: {error}" if path is not None else str(error)) from None

    def _check(self) -> Texture:
        texture_format(self.format)
        if self.height < 1 or self.width < 1:
            raise InvalidDataError(f"a texture is at least 1×1, not {self.height}×{self.width}")
        if self.cube and self.height != self.width:
            raise InvalidDataError(f"cube map faces are square, not {self.height}×{self.width}")
        if not 1 <= len(self.levels) <= max(self.height, self.width).bit_length():
            raise InvalidDataError(
                f"a {self.height}×{self.width} texture has 1 to "
                f"{max(self.height, self.width).bit_length()} levels, not {len(self.levels)}"
            )
        for k, level in enumerate(self.levels):
            level = np.asarray(level)
            if level.shape != self.level_shape(k) or level.dtype != self.level_dtype():
                raise InvalidDataError(
                    f"{self.format} level {k} must be a {self.level_shape(k)} "
                    f"{self.level_dtype()} array, not {level.shape} {level.dtype}"
                )
            if level.dtype.kind == "f" and not np.isfinite(level).all():
                raise InvalidDataError(f"{self.format} level {k} holds NaN or infinite texels")
        return self

    def face_level_bytes(self, k: int, face: int) -> bytes:
        level = np.asarray(self.levels[k])
        data = level[face] if self.cube else level
        little = data.dtype.newbyteorder("<")
        return np.ascontiguousarray(data, dtype=little).tobytes()


__all__ = [
    "BLOCK_FORMATS",
    "NORMAL_FORMATS",
    "QUALITIES",
    "SCALAR_FORMATS",
    "TEXTURE_FORMATS",
    "Texture",
    "TextureFormat",
    "block_format",
    "decode_blocks",
    "decode_texture",
    "encode_blocks",
    "encode_mip_chain",
    "encode_texture",
    "level_bytes",
    "texture_format",
    "KHR_DF_MODEL_RGBSDA",
    "KHR_DF_MODEL_BC1A",
    "KHR_DF_MODEL_BC3",
    "KHR_DF_MODEL_BC4",
    "KHR_DF_MODEL_BC5",
    "KHR_DF_MODEL_BC7",
    "KHR_DF_MODEL_ETC2",
    "KHR_DF_MODEL_ASTC",
    "KHR_DF_SAMPLE_DATATYPE_SIGNED",
    "KHR_DF_SAMPLE_DATATYPE_FLOAT",
    "CHANNEL_RED",
    "CHANNEL_GREEN",
    "CHANNEL_BLUE",
    "CHANNEL_ALPHA",
    "UNORM_BLOCK",
    "SNORM_BLOCK",
    "FLOAT_RANGE",
    "renormalized",
    "RENORMALIZE_BAND",
]
