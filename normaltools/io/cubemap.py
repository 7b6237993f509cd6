"""Cube map files: six face images, a 1x6 strip, a 3x2 sheet, a horizontal cross, DDS and KTX 1.1.

A cube is a ``(6, N, N, C)`` array, faces +X, -X, +Y, -Y, +Z, -Z, each face in the orientation of
the OpenGL/D3D cube map table (docs/conventions.md): row 0 is the top of the face image, the same bytes
that ``glTexImage2D(GL_TEXTURE_CUBE_MAP_POSITIVE_X + f, ...)`` and a D3D cube texture take. No
layout rotates or flips a face.

Layouts
-------
faces   six images, ``NAME_posx.EXT`` ... ``NAME_negz.EXT`` (or ``{face}`` in the name is replaced)
strip   one image N wide and 6N high, faces top to bottom in the order above
3x2     one image 3N wide and 2N high: +X -X +Y on the top row, -Y +Z -Z below
cross   one image 4N wide and 3N high, the horizontal cross for looking at: +Y above +Z,
        then -X +Z +X -Z across the middle, -Y below +Z; the empty cells are 0. Folded along its
        edges it is the cube seen from inside, each face meeting its neighbours seamlessly.
dds     DirectDraw Surface, DDSCAPS2_CUBEMAP and all six face flags, one mip level, alpha
        opaque when the cube has three channels: unorm8 as the legacy header (no DX10 extension)
        with uncompressed RGBA8 (bytes R, G, B, A), half as the DX10 header with
        R16G16B16A16_FLOAT (TEXTURECUBE). Written by ``normaltools.io.dds``, the project's one
        DDS writer.
ktx2    KTX 2.0 (``normaltools.io.ktx2``, the project's one KTX2 writer), faceCount 6, one level,
        R8G8B8A8_UNORM (unorm8) or R16G16B16A16_SFLOAT (half), alpha opaque, linear transfer.
ktx     KTX 1.1, numberOfFaces 6, one mip level, uncompressed GL_RGB(A) with the sized internal
        format of the storage (RGB8, RGB8_SNORM, RGB16, RGB16F, RGB32F), little endian, rows
        padded to 4 bytes (GL_UNPACK_ALIGNMENT 4).

The strip and the 3x2 sheet carry OpenImageIO's ``textureformat = "CubeFace Environment"``.
Note: OpenEXR's writer turns that into its own ``envmap = cube`` attribute, and OpenEXR's
ImfEnvmap orients faces differently from the GL table; a reader that follows ImfEnvmap sees
rotated faces. Every write is all or nothing (``normaltools.io.publish``); the six face images
are one transaction, published only once all six have been written and verified.
"""

from __future__ import annotations

import itertools
import struct
from pathlib import Path

import numpy as np

from ..choices import CUBEMAP_LAYOUTS
from ..cubemap import FACE_NAMES  # face file suffixes, in face order
from ..errors import ImageFileError, InvalidDataError, UsageError
from .files import check_input_file
from .images import WRITABLE_DTYPES, check_output_path, write_image
from .publish import publication

__all__ = [
    "LAYOUTS",
    "LAYOUT_BY_EXTENSION",
    "KTX_IDENTIFIER",
    "cubemap_strip",
    "cubemap_sheet",
    "cubemap_cross",
    "cube_from_strip",
    "cube_from_sheet",
    "cube_from_cross",
    "infer_layout",
    "check_cubemap_output",
    "face_paths",
    "write_cubemap",
    "write_dds_cubemap",
    "write_ktx2_cubemap",
    "ktx_cubemap_bytes",
    "write_ktx_cubemap",
    "read_ktx_cubemap",
]


#: Layout name -> what it writes.
LAYOUTS = CUBEMAP_LAYOUTS

#: Extension -> layout chosen when none is given.
LAYOUT_BY_EXTENSION = {
    ".dds": "dds",
    ".ktx": "ktx",
    ".ktx2": "ktx2",
    ".png": "cross",
    ".exr": "strip",
    ".tif": "strip",
    ".tiff": "strip",
}

#: Image dimensions a format can hold (others: the 2^31 - 1 of OpenImageIO's int).
_MAX_DIMENSION = {".tga": 65535, ".jpg": 65535, ".jpeg": 65535, ".hdr": 32767}

#: Where each face goes in the 3x2 sheet and the cross, as (row, column) in face-size cells.
_SHEET_CELLS = ((0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2))
_CROSS_CELLS = ((1, 2), (1, 0), (0, 1), (2, 1), (1, 1), (1, 3))

_CUBE_ATTRIBUTES = {"textureformat": "CubeFace Environment"}

#: KTX2 and DDS cube maps: storage dtype -> texture format.
_KTX2_FORMATS = {np.dtype(np.uint8): "rgba8", np.dtype(np.float16): "rgba16f"}

# --- KTX 1.1 (Khronos) -------------------------------------------------------------------------
#: The KTX 1.1 file identifier (its first 12 bytes).
KTX_IDENTIFIER = bytes([0xAB, 0x4B, 0x54, 0x58, 0x20, 0x31, 0x31, 0xBB, 0x0D, 0x0A, 0x1A, 0x0A])
_KTX_ENDIANNESS = 0x04030201
_GL_RGB, _GL_RGBA = 0x1907, 0x1908
#: dtype -> (glType, glTypeSize, sized internal format for RGB, for RGBA).
_KTX_TYPES = {
    np.dtype(np.uint8): (0x1401, 1, 0x8051, 0x8058),  # GL_UNSIGNED_BYTE, GL_RGB8, GL_RGBA8
    np.dtype(np.int8): (0x1400, 1, 0x8F96, 0x8F97),  # GL_BYTE, GL_RGB8_SNORM, GL_RGBA8_SNORM
    np.dtype(np.uint16): (0x1403, 2, 0x8054, 0x805B),  # GL_UNSIGNED_SHORT, GL_RGB16, GL_RGBA16
    np.dtype(np.float16): (0x140B, 2, 0x881B, 0x881A),  # GL_HALF_FLOAT, GL_RGB16F, GL_RGBA16F
    np.dtype(np.float32): (0x1406, 4, 0x8815, 0x8814),  # GL_FLOAT, GL_RGB32F, GL_RGBA32F
}
_KTX_DTYPES = {gl_type: dtype for dtype, (gl_type, _, _, _) in _KTX_TYPES.items()}


# --- arrangements (pure array functions) ------------------------------------------------------------


def _check_cube(cube) -> np.ndarray:
    cube = np.asarray(cube)
    if cube.ndim != 4 or cube.shape[0] != 6 or cube.shape[1] != cube.shape[2] or cube.shape[1] == 0:
        raise InvalidDataError(f"a cube map is an array of shape (6, N, N, C), not {cube.shape}")
    return cube


def cubemap_strip(cube) -> np.ndarray:
    """The faces stacked top to bottom: ``(6, N, N, C)`` -> ``(6N, N, C)``."""
    cube = _check_cube(cube)
    return cube.reshape(6 * cube.shape[1], cube.shape[2], cube.shape[3])


def cubemap_sheet(cube) -> np.ndarray:
    """The 3x2 sheet: ``(6, N, N, C)`` -> ``(2N, 3N, C)``, +X -X +Y over -Y +Z -Z."""
    return _arrange(_check_cube(cube), _SHEET_CELLS, rows=2, columns=3)


def cubemap_cross(cube) -> np.ndarray:
    """The horizontal cross: ``(6, N, N, C)`` -> ``(3N, 4N, C)``, empty cells 0."""
    return _arrange(_check_cube(cube), _CROSS_CELLS, rows=3, columns=4)


def cube_from_strip(strip) -> np.ndarray:
    """Inverse of ``cubemap_strip``: ``(6N, N, C)`` -> ``(6, N, N, C)``."""
    strip = np.asarray(strip)
    size = strip.shape[1] if strip.ndim == 3 else 0
    if size == 0 or strip.shape[0] != 6 * size:
        raise InvalidDataError(f"a cube map strip is an array of shape (6N, N, C), not {strip.shape}")
    return strip.reshape(6, size, size, strip.shape[2])


def cube_from_sheet(sheet) -> np.ndarray:
    """Inverse of ``cubemap_sheet``."""
    return _gather(np.asarray(sheet), _SHEET_CELLS, rows=2, columns=3)


def cube_from_cross(cross) -> np.ndarray:
    """Inverse of ``cubemap_cross``."""
    return _gather(np.asarray(cross), _CROSS_CELLS, rows=3, columns=4)


def _arrange(cube, cells, *, rows, columns):
    size = cube.shape[1]
    image = np.zeros((rows * size, columns * size, cube.shape[3]), dtype=cube.dtype)
    for face, (row, column) in enumerate(cells):
        image[row * size : (row + 1) * size, column * size : (column + 1) * size] = cube[face]
    return image


def _gather(image, cells, *, rows, columns):
    if (
        image.ndim != 3
        or image.shape[0] == 0
        or image.shape[0] * columns != image.shape[1] * rows
        or image.shape[0] % rows
    ):
        raise InvalidDataError(
            f"a {columns}x{rows} cube map image is {columns}N wide and {rows}N high, not {image.shape[1]}x{image.shape[0]}"
        )
    size = image.shape[0] // rows
    return np.stack(
        [image[row * size : (row + 1) * size, column * size : (column + 1) * size] for row, column in cells]
    )


# --- choosing and checking a layout -------------------------------------------------------------------


def infer_layout(path) -> str:
    """The layout an output name implies (``.dds``, ``.ktx``, ``.png`` -> cross, ``.exr``/``.tif`` -> strip)."""
    extension = Path(path).suffix.lower()
    layout = LAYOUT_BY_EXTENSION.get(extension)
    if layout is None:
        known = ", ".join(f"{ext} ({name})" for ext, name in LAYOUT_BY_EXTENSION.items())
        raise UsageError(
            f"{path}: cannot tell the cube map layout from {extension or 'a name without an extension'}; "
            f"give a layout ({', '.join(LAYOUTS)}) or use one of {known}"
        )
    return layout


def check_cubemap_output(path, *, layout, dtype, size, channels=3, inputs=(), overwrite=True) -> list[Path]:
    """Refuse an output before the cube is built; returns the paths that will be written.

    Raises ``UsageError`` for an unknown layout, a storage the format cannot hold, or a size whose
    image would exceed the format's dimensions, or (``overwrite=False``) an output that exists,
    and ``ImageFileError`` for a missing folder.
    """
    if layout not in LAYOUTS:
        raise UsageError(f"layout must be one of {', '.join(LAYOUTS)}, not {layout!r}")
    dtype = np.dtype(dtype).newbyteorder("=")  # any byte order: the writers convert
    path = Path(path)
    if layout == "dds":
        if path.suffix.lower() != ".dds":
            raise UsageError(f"{path}: a DDS cube map needs the .dds extension")
        if dtype not in _KTX2_FORMATS:
            raise UsageError(
                f"{path}: the DDS cube map is written as legacy RGBA8 or DX10 RGBA16F, which cannot store "
                f"{_describe(dtype)} texels; use the unorm8, cg or half storage, or the ktx layout"
            )
        return [check_output_path(path, inputs=inputs, overwrite=overwrite)]
    if layout == "ktx2":
        if path.suffix.lower() != ".ktx2":
            raise UsageError(f"{path}: a KTX2 cube map needs the .ktx2 extension")
        if dtype not in _KTX2_FORMATS:
            raise UsageError(
                f"{path}: the KTX2 cube map is written as RGBA8 or RGBA16F, which cannot store "
                f"{_describe(dtype)} texels; use the unorm8 or half storage, or the ktx layout"
            )
        return [check_output_path(path, inputs=inputs, overwrite=overwrite)]
    if layout == "ktx":
        if path.suffix.lower() != ".ktx":
            raise UsageError(f"{path}: a KTX cube map needs the .ktx extension")
        if dtype not in _KTX_TYPES:
            raise UsageError(f"{path}: KTX cannot store {_describe(dtype)} texels here")
        return [check_output_path(path, inputs=inputs, overwrite=overwrite)]
    extension = path.suffix.lower()
    allowed = WRITABLE_DTYPES.get(extension)
    if allowed is None:
        raise UsageError(
            f"{path}: cannot write {extension or 'files without an extension'} images; "
            f"use one of {', '.join(sorted(WRITABLE_DTYPES))}"
        )
    if dtype.name not in allowed:
        hint = "; use the ktx layout for snorm8" if dtype == np.int8 else ""
        raise UsageError(
            f"{path}: {extension} images cannot store {_describe(dtype)} texels "
            f"(it stores {', '.join(_describe(np.dtype(d)) for d in allowed)}){hint}"
        )
    width, height = {"faces": (1, 1), "strip": (1, 6), "3x2": (3, 2), "cross": (4, 3)}[layout]
    largest = max(width, height) * size
    limit = _MAX_DIMENSION.get(extension, 2**31 - 1)
    if largest > limit:
        raise UsageError(
            f"{path}: a {layout} of {size}x{size} faces is {largest} texels across, more than "
            f"{extension} holds ({limit}); use a smaller size or another format"
        )
    if layout == "faces":
        return [check_output_path(face_path, inputs=inputs, overwrite=overwrite) for face_path in face_paths(path)]
    return [check_output_path(path, inputs=inputs, overwrite=overwrite)]


def face_paths(path) -> list[Path]:
    """The six face file names for ``path``: ``{face}`` replaced, else ``_posx`` ... before the extension."""
    path = Path(path)
    if "{face}" in path.name:
        return [path.with_name(path.name.replace("{face}", name)) for name in FACE_NAMES]
    return [path.with_name(f"{path.stem}_{name}{path.suffix}") for name in FACE_NAMES]


# --- writing --------------------------------------------------------------------------------------------


def write_cubemap(path, cube, *, layout=None, inputs=(), overwrite=True, transaction=None) -> list[Path]:
    """Write ``cube`` in ``layout`` (default: from ``path``'s extension); returns the paths written.

    Parameters
    ----------
    path : str or os.PathLike
    cube : (6, N, N, C) ndarray
        C is 3 or 4; uint8, int8 (ktx only), uint16, float16 or float32; any byte order.
    layout : str, optional
        One of ``LAYOUTS``.
    inputs : sequence of paths
        Files the output must not overwrite.
    overwrite : bool
        Replace existing outputs (default); with False an existing output, even one that
        appears while the cube is written, is left as it is and nothing is written.
    transaction : normaltools.io.publish.Transaction, optional
        Stage the files in this transaction, published when its owner commits it.

    Returns
    -------
    list of pathlib.Path
        The files written (one, or six faces for a face-per-file layout).
    """
    cube = _native(_check_cube(cube))
    if cube.shape[3] not in (3, 4):
        raise InvalidDataError(f"a cube map has 3 or 4 channels, not {cube.shape[3]}")
    layout = infer_layout(path) if layout is None else layout
    paths = check_cubemap_output(
        path, layout=layout, dtype=cube.dtype, size=cube.shape[1], channels=cube.shape[3], inputs=inputs
    )
    options = {"inputs": inputs, "overwrite": overwrite, "transaction": transaction}
    if layout == "dds":
        write_dds_cubemap(paths[0], cube, **options)
    elif layout == "ktx":
        write_ktx_cubemap(paths[0], cube, **options)
    elif layout == "ktx2":
        write_ktx2_cubemap(paths[0], cube, **options)
    elif layout == "faces":
        # One transaction: all six faces are staged and verified before the first is published.
        with publication(transaction) as joined:
            for face_path, face in zip(paths, cube):
                write_image(face_path, face, inputs=inputs, overwrite=overwrite, transaction=joined)
    else:
        arrange = {"strip": cubemap_strip, "3x2": cubemap_sheet, "cross": cubemap_cross}[layout]
        attributes = None if layout == "cross" else _CUBE_ATTRIBUTES
        write_image(paths[0], arrange(cube), attributes=attributes, **options)
    return paths


def _native(cube: np.ndarray) -> np.ndarray:
    """The cube in native byte order (files are written from native arrays)."""
    return cube if cube.dtype.isnative else cube.astype(cube.dtype.newbyteorder("="))


def write_dds_cubemap(path, cube, *, inputs=(), overwrite=True, transaction=None) -> Path:
    """Write a cube as a DDS cube map: uint8 as legacy RGBA8, float16 as DX10 RGBA16F (six faces)."""
    from .dds import write_dds

    cube = _check_cube(cube)
    if cube.dtype not in _KTX2_FORMATS or cube.shape[3] not in (3, 4):
        raise InvalidDataError(
            f"a DDS cube map needs uint8 or float16 texels with 3 or 4 channels, not {cube.dtype} x {cube.shape[3]}"
        )
    legacy = cube.dtype == np.uint8  # the legacy RGBA8 form every DDS reader knows
    return write_dds(
        path,
        _rgba_texture(cube, _KTX2_FORMATS[cube.dtype]),
        legacy=legacy,
        inputs=inputs,
        overwrite=overwrite,
        transaction=transaction,
    )


def write_ktx2_cubemap(path, cube, *, inputs=(), overwrite=True, transaction=None) -> Path:
    """Write a uint8 or float16 cube as a KTX 2.0 cube map (RGBA8 or RGBA16F, one level)."""
    from .ktx2 import write_ktx2

    cube = _check_cube(cube)
    if cube.dtype not in _KTX2_FORMATS or cube.shape[3] not in (3, 4):
        raise InvalidDataError(f"a KTX2 cube map here holds 3 or 4 channels of uint8 or float16, not {cube.dtype}")
    return write_ktx2(
        path,
        _rgba_texture(cube, _KTX2_FORMATS[cube.dtype]),
        inputs=inputs,
        overwrite=overwrite,
        transaction=transaction,
    )


def _rgba_texture(cube, format):
    """A one-level cube ``Texture`` with an opaque fourth channel added where there are three."""
    from .textures import Texture

    if cube.shape[3] == 3:
        opaque = 255 if cube.dtype == np.uint8 else 1
        cube = np.concatenate([cube, np.full(cube.shape[:3] + (1,), opaque, cube.dtype)], axis=3)
    return Texture(format, cube.shape[1], cube.shape[2], [np.ascontiguousarray(cube)], cube=True)


def ktx_cubemap_bytes(cube) -> bytes:
    """The whole KTX 1.1 file for a cube (one mip level, no key/value data)."""
    header, faces = _ktx_parts(cube)
    return header + b"".join(faces)


def write_ktx_cubemap(path, cube, *, inputs=(), overwrite=True, transaction=None) -> Path:
    """Write a cube as a KTX 1.1 cube map (any byte order in, little endian out)."""
    from .textures import write_chunks

    header, faces = _ktx_parts(_native(_check_cube(cube)))
    return write_chunks(
        path, itertools.chain((header,), faces), inputs=inputs, overwrite=overwrite, transaction=transaction
    )


def _ktx_parts(cube):
    """The KTX header with imageSize, and an iterator over the six faces' bytes."""
    cube = _check_cube(cube)
    channels = cube.shape[3]
    if cube.dtype not in _KTX_TYPES or channels not in (3, 4):
        raise InvalidDataError(f"KTX cube maps here hold 3 or 4 channels of {', '.join(d.name for d in _KTX_TYPES)}")
    gl_type, type_size, internal_rgb, internal_rgba = _KTX_TYPES[cube.dtype]
    gl_format = _GL_RGB if channels == 3 else _GL_RGBA
    size = cube.shape[1]
    header = KTX_IDENTIFIER + struct.pack(
        "<13I",
        _KTX_ENDIANNESS,
        gl_type,
        type_size,
        gl_format,
        internal_rgb if channels == 3 else internal_rgba,
        gl_format,
        size,
        size,
        0,
        0,
        6,
        1,
        0,
    )
    row_bytes = size * channels * type_size
    padded_row = -(-row_bytes // 4) * 4  # GL_UNPACK_ALIGNMENT 4
    face_bytes = padded_row * size  # a multiple of 4: no cubePadding, no mipPadding
    little = cube.dtype.newbyteorder("<")

    def faces():
        for face in cube:
            rows = np.ascontiguousarray(face, dtype=little).view(np.uint8).reshape(size, row_bytes)
            if padded_row != row_bytes:
                padded = np.zeros((size, padded_row), dtype=np.uint8)
                padded[:, :row_bytes] = rows
                rows = padded
            yield rows.tobytes()

    # imageSize of a non-array cube map is the size of one face (KTX 1.1 specification).
    return header + struct.pack("<I", face_bytes), faces()


# --- reading --------------------------------------------------------------------------------------------


def read_ktx_cubemap(path) -> np.ndarray:
    """Read a KTX 1.1 cube map written by any tool (level 0, uncompressed, either endianness).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    cube : (6, N, N, C) ndarray
        uint8, int8, uint16, float16 or float32, as stored.

    Raises
    ------
    ImageFileError
        Not a KTX 1.1 file, not a six-face cube map, compressed, truncated, inconsistent header
        fields, or float texels that are NaN or infinite.
    """
    path = Path(check_input_file(path))  # a FIFO or a device would block or never end
    try:
        data = path.read_bytes()
    except OSError as error:
        raise ImageFileError(f"{path}: cannot read ({error.strerror or error})") from error
    if len(data) < 64 or data[:12] != KTX_IDENTIFIER:
        raise ImageFileError(f"{path}: not a KTX 1.1 file (wrong identifier)")
    (endianness,) = struct.unpack_from("<I", data, 12)
    if endianness == _KTX_ENDIANNESS:
        order = "<"
    elif endianness == 0x01020304:
        order = ">"
    else:
        raise ImageFileError(f"{path}: corrupt KTX header (endianness field {endianness:#010x})")
    (
        gl_type,
        type_size,
        gl_format,
        _internal,
        base_format,
        width,
        height,
        depth,
        elements,
        faces,
        _levels,
        key_value_bytes,
    ) = struct.unpack_from(order + "12I", data, 16)
    if gl_type == 0:
        raise ImageFileError(f"{path}: compressed KTX textures are not supported here")
    if faces != 6 or elements != 0 or depth != 0 or width != height or width == 0:
        raise ImageFileError(
            f"{path}: not a cube map ({faces} faces, {elements} array elements, {width}x{height}x{depth})"
        )
    if gl_type not in _KTX_DTYPES or gl_format not in (_GL_RGB, _GL_RGBA):
        raise ImageFileError(f"{path}: unsupported KTX pixel type {gl_type:#x} / format {gl_format:#x}")
    dtype = _KTX_DTYPES[gl_type].newbyteorder(order)
    if dtype.itemsize != type_size:
        raise ImageFileError(f"{path}: glTypeSize {type_size} does not match glType {gl_type:#x}")
    if base_format != gl_format:
        raise ImageFileError(f"{path}: glBaseInternalFormat {base_format:#x} is not glFormat {gl_format:#x}")
    channels = 3 if gl_format == _GL_RGB else 4
    offset = 64 + key_value_bytes
    if key_value_bytes % 4 or offset + 4 > len(data):
        raise ImageFileError(f"{path}: corrupt or truncated KTX file (bytesOfKeyValueData {key_value_bytes})")
    (image_size,) = struct.unpack_from(order + "I", data, offset)
    offset += 4
    row_bytes = width * channels * type_size
    padded_row = -(-row_bytes // 4) * 4
    face_bytes = padded_row * height
    if image_size != face_bytes:
        raise ImageFileError(f"{path}: imageSize {image_size} is not one face of {face_bytes} bytes")
    face_stride = -(-face_bytes // 4) * 4  # cubePadding
    if offset + 6 * face_stride > len(data):
        raise ImageFileError(f"{path}: truncated KTX file ({len(data)} bytes)")
    raw = np.frombuffer(data, dtype=np.uint8, count=6 * face_stride, offset=offset)
    rows = raw.reshape(6, face_stride)[:, :face_bytes].reshape(6, height, padded_row)[:, :, :row_bytes]
    cube = np.ascontiguousarray(rows).view(dtype).reshape(6, height, width, channels)
    cube = cube.astype(dtype.newbyteorder("="))
    if cube.dtype.kind == "f" and not np.isfinite(cube).all():
        bad = int(np.count_nonzero(~np.isfinite(cube)))
        raise ImageFileError(f"{path}: corrupt KTX file ({bad:,} texels are NaN or infinite)")
    return cube


def _describe(dtype) -> str:
    return {
        "uint8": "8-bit unorm",
        "int8": "8-bit snorm",
        "uint16": "16-bit",
        "float16": "half",
        "float32": "float",
    }.get(np.dtype(dtype).name, np.dtype(dtype).name)
