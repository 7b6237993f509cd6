"""DDS and KTX2 files: headers field by field against the specifications' constants, level
layout, round trips through the project's readers, OpenImageIO reading our DDS, refusals."""

from __future__ import annotations

import shutil
import struct
import subprocess

import numpy as np
import pytest

from normaltools.blocks import encode_mip_chain, encode_texture
from normaltools.errors import ImageFileError, InvalidDataError, UsageError
from normaltools.io import Texture, read_texture, write_texture
from normaltools.io.textures import check_texture_output

FORMATS = ["bc5", "bc5s", "bc3n", "bc1", "rgba8", "rg8", "rg16", "rgba16f", "bc7", "eac-rg11", "astc4x4", "bc4", "bc4s"]
DDS_FORMATS = ["bc5", "bc5s", "bc3n", "bc1", "rgba8", "rg8", "rg16", "rgba16f", "bc7", "bc4", "bc4s"]
SCALAR = {"bc4": (0, 1), "bc4s": (-1, 1)}  # one-channel formats and the values they store


def _normals(shape, seed=0):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=shape + (3,))
    v[..., 2] = np.abs(v[..., 2]) + 1
    return (v / np.linalg.norm(v, axis=-1, keepdims=True)).astype(np.float32)


def _values(format, shape, seed=0):
    """Normals, or for a one-channel format values spread over its range."""
    if format not in SCALAR:
        return _normals(shape, seed)
    low, high = SCALAR[format]
    return np.random.default_rng(seed).uniform(low, high, shape).astype(np.float32)


def _texture(format, shape=(20, 12), mips=True):
    levels, _ = encode_mip_chain(_values(format, shape), format=format, mips=mips, backend="numpy")
    return Texture(format, *shape, levels)


def _cube(format, size=8):
    faces = [
        encode_mip_chain(_values(format, (size, size), seed=f), format=format, backend="numpy")[0] for f in range(6)
    ]
    return Texture(format, size, size, [np.stack([face[k] for face in faces]) for k in range(len(faces[0]))], cube=True)


# --- DDS ----------------------------------------------------------------------------------------


# DXGI_FORMAT values from dxgiformat.h, written out here independently of normaltools.io.dds.
DXGI = {
    "bc1": 71,
    "bc3n": 77,
    "bc5": 83,
    "bc5s": 84,
    "bc7": 98,
    "rgba8": 28,
    "rg8": 49,
    "rg16": 35,
    "rgba16f": 10,
    "bc4": 80,
    "bc4s": 81,
}  # DXGI_FORMAT_BC4_UNORM, DXGI_FORMAT_BC4_SNORM
BLOCK_BYTES = {"bc1": 8, "bc3n": 16, "bc5": 16, "bc5s": 16, "bc7": 16, "bc4": 8, "bc4s": 8}
TEXEL_BYTES = {"rgba8": 4, "rg8": 2, "rg16": 4, "rgba16f": 8}


def _level_bytes(format, h, w):
    if format in BLOCK_BYTES:
        return -(-h // 4) * -(-w // 4) * BLOCK_BYTES[format]
    return h * w * TEXEL_BYTES[format]


@pytest.mark.parametrize("format", DDS_FORMATS)
def test_dds_dx10_header_fields(tmp_path, format):
    texture = _texture(format)
    data = write_texture(tmp_path / "t.dds", texture).read_bytes()
    assert data[:4] == b"DDS "
    size, flags, height, width, pitch, depth, mips = struct.unpack_from("<7I", data, 4)
    assert (size, height, width, depth, mips) == (124, 20, 12, 0, 5)  # 20×12 → 10×6 → 5×3 → 2×1 → 1×1
    compressed = format in BLOCK_BYTES
    # CAPS | HEIGHT | WIDTH | PIXELFORMAT | MIPMAPCOUNT, and LINEARSIZE or PITCH
    assert flags == 0x1 | 0x2 | 0x4 | 0x1000 | 0x20000 | (0x80000 if compressed else 0x8)
    assert pitch == (_level_bytes(format, 20, 12) if compressed else 12 * TEXEL_BYTES[format])
    assert data[4 + 28 : 4 + 72] == bytes(44)
    pf = struct.unpack_from("<2I4s5I", data, 76)
    assert pf == (32, 0x4, b"DX10", 0, 0, 0, 0, 0)
    caps, caps2, caps3, caps4 = struct.unpack_from("<4I", data, 108)
    assert (caps, caps2, caps3, caps4) == (0x1000 | 0x8 | 0x400000, 0, 0, 0)  # TEXTURE | COMPLEX | MIPMAP
    dxgi, dimension, misc, array_size, misc2 = struct.unpack_from("<5I", data, 128)
    assert (dxgi, dimension, misc, array_size, misc2) == (DXGI[format], 3, 0, 1, 0)
    sizes = [(20, 12), (10, 6), (5, 3), (2, 1), (1, 1)]
    assert len(data) == 148 + sum(_level_bytes(format, h, w) for h, w in sizes)
    offset = 148
    for level, (h, w) in zip(texture.levels, sizes):  # level 0 first, tightly packed
        n = _level_bytes(format, h, w)
        assert data[offset : offset + n] == np.ascontiguousarray(level).astype(level.dtype.newbyteorder("<")).tobytes()
        offset += n


@pytest.mark.parametrize("format,fourcc", [("bc5", b"ATI2"), ("bc3n", b"DXT5"), ("bc1", b"DXT1"), ("bc4", b"ATI1")])
def test_dds_legacy_fourcc(tmp_path, format, fourcc):
    data = write_texture(tmp_path / "t.dds", _texture(format, mips=False), legacy_dds=True).read_bytes()
    size, flags, height, width, linear, depth, mips = struct.unpack_from("<7I", data, 4)
    assert flags == 0x1 | 0x2 | 0x4 | 0x1000 | 0x80000 and mips == 0  # one level: no MIPMAPCOUNT
    assert struct.unpack_from("<2I4s", data, 76) == (32, 0x4, fourcc)
    assert len(data) == 128 + _level_bytes(format, 20, 12)


def test_dds_reader_takes_the_other_bc4_and_bc5_fourccs(tmp_path):
    # Other writers spell the legacy FourCCs BC4U and BC5U (DirectXTex reads both pairs).
    for format, ours, theirs in (("bc4", b"ATI1", b"BC4U"), ("bc5", b"ATI2", b"BC5U")):
        texture = _texture(format, mips=False)
        data = write_texture(tmp_path / f"{format}.dds", texture, legacy_dds=True).read_bytes()
        assert data[84:88] == ours
        (tmp_path / f"{format}_other.dds").write_bytes(data[:84] + theirs + data[88:])
        back = read_texture(tmp_path / f"{format}_other.dds")
        assert back.format == format and np.array_equal(back.levels[0], texture.levels[0])


def test_dds_cube_with_mips_face_major(tmp_path):
    texture = _cube("bc5", 8)
    data = write_texture(tmp_path / "c.dds", texture).read_bytes()
    caps, caps2 = struct.unpack_from("<2I", data, 108)
    assert caps == 0x1000 | 0x8 | 0x400000 and caps2 == 0x200 | 0xFC00
    assert struct.unpack_from("<5I", data, 128) == (83, 3, 0x4, 1, 0)  # TEXTURECUBE, array size 1 (one cube)
    # each face carries its whole chain (8×8: 4 blocks, 4×4, 2×2, 1×1: 1 block each) before the next face
    per_face = (4 + 1 + 1 + 1) * 16
    assert len(data) == 148 + 6 * per_face
    face2 = data[148 + 2 * per_face : 148 + 3 * per_face]
    assert face2[:64] == texture.levels[0][2].tobytes() and face2[64:80] == texture.levels[1][2].tobytes()


@pytest.mark.parametrize("format", ["bc5", "rgba8"])
def test_dds_cube_pitch_or_linear_size_is_one_faces_top_level(tmp_path, format):
    """DDS_HEADER.dwPitchOrLinearSize of a cube map: the bytes of one face's level 0 (a compressed
    format's top level; DDS's "the total number of bytes in the top level texture"), or an
    uncompressed row's bytes; never the six faces'."""
    data = write_texture(tmp_path / "c.dds", _cube(format, 8)).read_bytes()
    flags, _, _, pitch = struct.unpack_from("<4I", data, 8)
    if format in BLOCK_BYTES:
        assert flags & 0x80000 and pitch == _level_bytes(format, 8, 8) == 4 * 16
    else:
        assert flags & 0x8 and pitch == 8 * TEXEL_BYTES[format]


@pytest.mark.parametrize("legacy", [False, True])
@pytest.mark.parametrize("format", ["bc5", "bc3n", "bc1", "rgba8", "bc4"])
def test_openimageio_reads_our_dds(tmp_path, format, legacy):
    import OpenImageIO as oiio

    path = write_texture(tmp_path / "t.dds", _texture(format), legacy_dds=legacy)
    image = oiio.ImageInput.open(str(path))
    assert image is not None, oiio.geterror()
    levels = 0
    while image.seek_subimage(0, levels):
        spec = image.spec()
        assert (spec.height, spec.width) == (max(1, 20 >> levels), max(1, 12 >> levels))
        levels += 1
    image.close()
    assert levels == 5


@pytest.mark.parametrize("legacy", [False, True])
def test_openimageio_reads_our_rgba8_dds_pixels_in_channel_order(tmp_path, legacy):
    """RGBA8 texels read back by OpenImageIO are the codes round(255·(n/2 + 1/2)) in R, G, B order
    and alpha 255, with the DX10 header and with the legacy bit masks; the legacy DDS_PIXELFORMAT
    is the DDSPF_A8B8G8R8 of DirectXTex's DDS.h, field by field (R in the low byte: masks
    0x000000FF, 0x0000FF00, 0x00FF0000, 0xFF000000). A writer that gave the BGRA masks would
    leave every round trip through our own reader green and swap red and blue everywhere else."""
    import OpenImageIO as oiio

    normals = _normals((20, 12))
    path = write_texture(tmp_path / "t.dds", _texture("rgba8", mips=False), legacy_dds=legacy)
    data = path.read_bytes()
    if legacy:
        pixel_format = struct.unpack_from("<2I4s5I", data, 76)
        assert pixel_format == (32, 0x40 | 0x1, bytes(4), 32, 0x000000FF, 0x0000FF00, 0x00FF0000, 0xFF000000)
    image = oiio.ImageInput.open(str(path))
    assert image is not None, oiio.geterror()
    pixels = image.read_image(format=oiio.UINT8)
    image.close()
    expected = np.floor(normals.astype(np.float64) * 127.5 + 128.0).astype(np.uint8)  # round half up
    assert pixels.shape == (20, 12, 4)
    assert np.abs(pixels[..., :3].astype(int) - expected).max() <= 1  # a tie may round either way
    assert np.mean(pixels[..., :3] == expected) > 0.99
    assert (pixels[..., 3] == 255).all()


# --- KTX2 ----------------------------------------------------------------------------------------


# VkFormat values from vulkan_core.h, written out independently of normaltools.io.ktx2.
VK = {
    "bc1": 131,
    "bc3n": 137,
    "bc5": 141,
    "bc5s": 142,
    "bc7": 145,
    "eac-rg11": 155,
    "astc4x4": 157,
    "rgba8": 37,
    "rg8": 16,
    "rg16": 77,
    "rgba16f": 97,
    "bc4": 139,
    "bc4s": 140,
}  # VK_FORMAT_BC4_UNORM_BLOCK, VK_FORMAT_BC4_SNORM_BLOCK
# Khronos Data Format 1.3 colour models (KHR_DF_MODEL_BC4 = 131).
MODEL = {
    "bc1": 128,
    "bc3n": 130,
    "bc5": 132,
    "bc5s": 132,
    "bc7": 134,
    "eac-rg11": 161,
    "astc4x4": 162,
    "rgba8": 1,
    "rg8": 1,
    "rg16": 1,
    "rgba16f": 1,
    "bc4": 131,
    "bc4s": 131,
}
SAMPLES = {
    "bc1": 1,
    "bc3n": 2,
    "bc5": 2,
    "bc5s": 2,
    "bc7": 1,
    "eac-rg11": 2,
    "astc4x4": 1,
    "rgba8": 4,
    "rg8": 2,
    "rg16": 2,
    "rgba16f": 4,
    "bc4": 1,
    "bc4s": 1,
}
KTX2_IDENTIFIER = b"\xabKTX 20\xbb\r\n\x1a\n"


@pytest.mark.parametrize("format", FORMATS)
def test_ktx2_header_index_dfd_and_levels(tmp_path, format):
    texture = _texture(format)
    data = write_texture(tmp_path / "t.ktx2", texture).read_bytes()
    assert data[:12] == KTX2_IDENTIFIER
    vk, type_size, width, height, depth, layers, faces, levels, scheme = struct.unpack_from("<9I", data, 12)
    assert (vk, width, height, depth, layers, faces, levels, scheme) == (VK[format], 12, 20, 0, 0, 1, 5, 0)
    assert type_size == (2 if format in ("rg16", "rgba16f") else 1)
    dfd_offset, dfd_length, kvd_offset, kvd_length, sgd_offset, sgd_length = struct.unpack_from("<4I2Q", data, 48)
    assert dfd_offset == 80 + 24 * 5 and (sgd_offset, sgd_length) == (0, 0)
    # DFD: total size, then one basic block
    (total,) = struct.unpack_from("<I", data, dfd_offset)
    assert total == dfd_length == 4 + 24 + 16 * SAMPLES[format]
    w = struct.unpack_from(f"<{(total - 4) // 4}I", data, dfd_offset + 4)
    assert w[0] == 0  # vendor Khronos, descriptor type basic
    assert w[1] == 2 | ((24 + 16 * SAMPLES[format]) << 16)  # version 1.3, block size
    assert w[2] & 0xFF == MODEL[format]
    assert (w[2] >> 8) & 0xFF == 1  # BT.709 primaries
    assert (w[2] >> 16) & 0xFF == 1  # KHR_DF_TRANSFER_LINEAR: normal maps are not sRGB
    assert (w[2] >> 24) & 0xFF == 0  # straight alpha
    block = format not in TEXEL_BYTES
    assert w[3] == (0x0303 if block else 0)  # texel block 4×4 (stored minus one)
    unit = BLOCK_BYTES.get(format, TEXEL_BYTES.get(format, 16))
    assert w[4] == unit and w[5] == 0  # bytesPlane0
    signed = format in ("bc5s", "bc4s")
    sample_bits = unit * 8 // SAMPLES[format]
    for s in range(SAMPLES[format]):
        bit_offset, bit_length = w[6 + 4 * s] & 0xFFFF, (w[6 + 4 * s] >> 16) & 0xFF
        channel = w[6 + 4 * s] >> 24
        assert (bit_offset, bit_length + 1) == (s * sample_bits, sample_bits)
        assert bool(channel & 0x40) == (signed or format == "rgba16f")  # KHR_DF_SAMPLE_DATATYPE_SIGNED
        if format in SCALAR:
            assert channel & 0xF == 0  # KHR_DF_CHANNEL_BC4_DATA
        lower, upper = w[8 + 4 * s], w[9 + 4 * s]
        if signed:
            assert (lower, upper) == (0x80000000, 0x7FFFFFFF)
        elif format == "rgba16f":
            assert (lower, upper) == (0xBF800000, 0x3F800000)  # -1.0f, 1.0f
        else:
            assert lower == 0 and upper == (0xFFFFFFFF if block else 2**sample_bits - 1)
    # key/value data: KTXwriter
    assert kvd_offset == dfd_offset + dfd_length and data[kvd_offset + 4 : kvd_offset + 14] == b"KTXwriter\0"
    # level index: level 0 first in the index, stored smallest first and aligned
    index = [struct.unpack_from("<3Q", data, 80 + 24 * k) for k in range(5)]
    sizes = [(20, 12), (10, 6), (5, 3), (2, 1), (1, 1)]
    alignment = int(np.lcm(unit, 4))
    for k, ((offset, length, uncompressed), (h, wd)) in enumerate(zip(index, sizes)):
        expected = (-(-h // 4) * -(-wd // 4) * unit) if block else h * wd * unit
        assert length == uncompressed == expected and offset % alignment == 0
        level = np.ascontiguousarray(texture.levels[k])
        assert data[offset : offset + length] == level.astype(level.dtype.newbyteorder("<")).tobytes()
    offsets = [offset for offset, _, _ in index]
    assert offsets == sorted(offsets, reverse=True)  # smallest level at the lowest offset
    assert offsets[-1] >= kvd_offset + kvd_length
    assert len(data) == index[0][0] + index[0][1]


def test_ktx2_cube_has_six_faces_per_level(tmp_path):
    texture = _cube("rgba8", 4)
    data = write_texture(tmp_path / "c.ktx2", texture).read_bytes()
    assert struct.unpack_from("<9I", data, 12)[6] == 6
    offset, length, _ = struct.unpack_from("<3Q", data, 80)
    assert length == 6 * 4 * 4 * 4
    assert data[offset + 3 * 64 : offset + 4 * 64] == texture.levels[0][3].tobytes()  # face −Y


# --- round trips and refusals -----------------------------------------------------------------------


@pytest.mark.parametrize("extension", [".dds", ".ktx2"])
@pytest.mark.parametrize("format", FORMATS)
def test_round_trip_through_the_readers(tmp_path, format, extension):
    if extension == ".dds" and format not in DDS_FORMATS:
        with pytest.raises(UsageError, match="ktx2"):
            check_texture_output(tmp_path / "t.dds", format=format)
        return
    for texture in (_texture(format), _cube(format, 4)):
        back = read_texture(write_texture(tmp_path / f"t{texture.cube}{extension}", texture))
        assert (back.format, back.height, back.width, back.cube) == (
            format,
            texture.height,
            texture.width,
            texture.cube,
        )
        assert len(back.levels) == len(texture.levels)
        for a, b in zip(back.levels, texture.levels):
            assert a.dtype == b.dtype and np.array_equal(a, b)


@pytest.mark.stability
def test_truncated_and_foreign_files_are_refused(tmp_path):
    path = write_texture(tmp_path / "t.ktx2", _texture("bc5"))
    data = path.read_bytes()
    (tmp_path / "cut.ktx2").write_bytes(data[:-10])
    with pytest.raises(ImageFileError, match="level"):
        read_texture(tmp_path / "cut.ktx2")
    dds = write_texture(tmp_path / "t.dds", _texture("bc5")).read_bytes()
    (tmp_path / "cut.dds").write_bytes(dds[:-1])
    with pytest.raises(ImageFileError, match="truncated"):
        read_texture(tmp_path / "cut.dds")
    (tmp_path / "png.dds").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(200))
    with pytest.raises(ImageFileError, match="not a DDS"):
        read_texture(tmp_path / "png.dds")


def test_bad_textures_and_outputs_are_refused(tmp_path):
    texture = _texture("bc5")
    with pytest.raises(UsageError):
        write_texture(tmp_path / "t.png", texture)
    with pytest.raises(InvalidDataError):
        write_texture(tmp_path / "t.dds", Texture("bc5", 20, 12, [texture.levels[1]]))
    with pytest.raises(InvalidDataError):
        Texture("bc5", 8, 4, [np.zeros((2, 1, 16), np.uint8)], cube=True).check()
    with pytest.raises(UsageError, match="legacy"):
        write_texture(tmp_path / "t.dds", _texture("bc5s"), legacy_dds=True)
    assert not list(tmp_path.iterdir())  # nothing written by the refusals
    assert encode_texture(_normals((4, 4)), format="rgba8", backend="numpy")[..., 3].min() == 255


def test_half_cube_map_goes_to_a_dx10_dds(tmp_path):
    from normaltools.io import cubemap as cubemap_files
    from normaltools.reference.cubemap import normalization_cubemap

    cube = normalization_cubemap(4, storage="half")
    (path,) = cubemap_files.write_cubemap(tmp_path / "c.dds", cube)
    data = path.read_bytes()
    assert struct.unpack_from("<2I4s", data, 76) == (32, 0x4, b"DX10")
    assert struct.unpack_from("<2I", data, 108) == (0x1000 | 0x8, 0x200 | 0xFC00)  # TEXTURE | COMPLEX; cube
    assert struct.unpack_from("<5I", data, 128) == (10, 3, 0x4, 1, 0)  # R16G16B16A16_FLOAT, TEXTURECUBE
    back = read_texture(path)
    assert back.cube and back.format == "rgba16f"
    assert np.array_equal(back.levels[0][..., :3], cube) and (back.levels[0][..., 3] == 1).all()


# --- the roughness chain beside a normal map --------------------------------------------------------


def test_roughness_chains_headers_field_by_field(tmp_path):
    """The r8 chain the command line writes: DXGI_FORMAT_R8_UNORM (61, not R8_UINT 62, which a
    shader samples as integers) and VK_FORMAT_R8_UNORM (9), one linear unsigned channel."""
    from normaltools import write_image
    from normaltools.cli.main import main

    rows, cols = np.mgrid[0:16, 0:24]
    heights = write_image(tmp_path / "h.png", np.rint((np.sin(cols / 2.0) * 0.5 + 0.5) * 65535).astype(np.uint16))
    sizes = [(16, 24), (8, 12), (4, 6), (2, 3), (1, 1)]
    for extension in (".dds", ".ktx2"):
        assert (
            main(
                [
                    "height2normal",
                    str(heights),
                    str(tmp_path / f"n{extension}"),
                    "--mips",
                    "--quality",
                    "fast",
                    "--roughness",
                    "0.25",
                    "-q",
                ]
            )
            == 0
        )
    data = (tmp_path / "n_roughness.dds").read_bytes()
    assert data[:4] == b"DDS "
    size, flags, height, width, pitch, depth, mips = struct.unpack_from("<7I", data, 4)
    assert (size, height, width, pitch, depth, mips) == (124, 16, 24, 24, 0, 5)  # pitch: 24 one-byte texels
    assert flags == 0x1 | 0x2 | 0x4 | 0x1000 | 0x20000 | 0x8  # CAPS HEIGHT WIDTH PIXELFORMAT MIPMAPCOUNT PITCH
    assert struct.unpack_from("<2I4s5I", data, 76) == (32, 0x4, b"DX10", 0, 0, 0, 0, 0)
    assert struct.unpack_from("<4I", data, 108) == (0x1000 | 0x8 | 0x400000, 0, 0, 0)
    # DDS_HEADER_DXT10: DXGI_FORMAT_R8_UNORM = 61 (dxgiformat.h), TEXTURE2D = 3, misc 0, one array slice
    assert struct.unpack_from("<5I", data, 128) == (61, 3, 0, 1, 0)
    assert len(data) == 148 + sum(h * w for h, w in sizes)

    data = (tmp_path / "n_roughness.ktx2").read_bytes()
    vk, type_size, width, height, depth, layers, faces, levels, scheme = struct.unpack_from("<9I", data, 12)
    # VK_FORMAT_R8_UNORM = 9 (vulkan_core.h; R8_UINT would be 13, R8_SRGB 15)
    assert (vk, type_size, width, height, depth, layers, faces, levels, scheme) == (9, 1, 24, 16, 0, 0, 1, 5, 0)
    dfd_offset, dfd_length = struct.unpack_from("<2I", data, 48)
    w = struct.unpack_from(f"<{(dfd_length - 4) // 4}I", data, dfd_offset + 4)
    assert dfd_length == 4 + 24 + 16 and w[0] == 0 and w[1] == 2 | (40 << 16)
    assert (w[2] & 0xFF, (w[2] >> 8) & 0xFF, (w[2] >> 16) & 0xFF) == (1, 1, 1)  # RGBSDA, BT.709, linear
    assert (w[3], w[4], w[5]) == (0, 1, 0)  # a 1×1×1 texel of one byte
    assert w[6] == 7 << 16  # bit offset 0, 8 bits, channel R (0), unsigned, not float
    assert (w[8], w[9]) == (0, 255)


def test_roughness_quantization_rounds_to_nearest():
    """``encode_roughness`` against the closed form: code k holds [(k − ½)/255, (k + ½)/255),
    outside [0, 1] clamped; truncating (floor) would be off by one on the upper half of each step."""
    from normaltools.roughness import encode_roughness

    k = np.arange(256)
    for fraction, step in ((0.0, 0), (0.3, 0), (0.49, 0), (0.51, 1), (0.7, 1)):
        values = np.clip((k + fraction) / 255, 0, 1)
        (codes,) = encode_roughness([values[None, :]])
        expected = np.minimum(k + step, 255) if fraction else k
        assert codes.dtype == np.uint8 and codes.shape == (1, 256, 1)
        assert (codes[0, :, 0] == np.where(values >= 1, 255, expected)).all(), fraction
    (codes,) = encode_roughness([np.array([[-0.5, 1.5, 0.2 + 0.5 / 255 + 1e-9]])])
    assert codes[0, :, 0].tolist() == [0, 255, 52]


# --- an independent validator ---------------------------------------------------------------------


def _every_ktx2_we_write(folder):
    """One file of each kind the project writes as KTX2: every format with its mips (a size that
    is not a power of two), block and texel cube maps, the roughness chain, the cube map command's."""
    from normaltools import write_image
    from normaltools.cli.main import main

    paths = []
    for format in FORMATS:
        paths.append(write_texture(folder / f"{format}.ktx2", _texture(format)))
    paths.append(write_texture(folder / "bc5_cube.ktx2", _cube("bc5", 8)))
    paths.append(write_texture(folder / "rgba16f_cube.ktx2", _cube("rgba16f", 4)))
    heights = write_image(
        folder / "h.png", np.rint(np.random.default_rng(1).random((12, 20)) * 65535).astype(np.uint16)
    )
    assert main(["height2normal", str(heights), str(folder / "h.ktx2"), "--mips", "--roughness", "0.3", "-q"]) == 0
    paths += [folder / "h.ktx2", folder / "h_roughness.ktx2"]
    for storage in ("unorm8", "half"):
        assert main(["cubemap", str(folder / f"cube_{storage}.ktx2"), "--size", "8", "--storage", storage]) == 0
        paths.append(folder / f"cube_{storage}.ktx2")
    return paths


@pytest.mark.skipif(
    shutil.which("ktx") is None,
    reason="KTX-Software's ktx tool is not installed (no package ships it: build it from "
    "https://github.com/KhronosGroup/KTX-Software with -DKTX_FEATURE_TOOLS=ON)",
)
def test_ktx_validate_accepts_every_ktx2_we_write(tmp_path):
    """Khronos' own validator (``ktx validate``, KTX-Software), warnings counted as errors."""
    failures = []
    for path in _every_ktx2_we_write(tmp_path):
        result = subprocess.run(
            ["ktx", "validate", "--warnings-as-errors", str(path)], capture_output=True, text=True, timeout=120
        )
        if result.returncode != 0:
            failures.append(f"{path.name}: {(result.stdout + result.stderr).strip()}")
    assert not failures, "\n".join(failures)


# --- hostile and unusual files ------------------------------------------------------------------------


def _sparse(path, header, data_bytes):
    """A file of ``header`` then ``data_bytes`` zero bytes, sparse (no disk, no memory)."""
    with open(path, "wb") as file:
        file.write(header)
        file.truncate(len(header) + data_bytes)
    return path


@pytest.mark.stability
@pytest.mark.parametrize("extension", [".dds", ".ktx2"])
def test_a_header_larger_than_the_pixel_limit_is_refused_before_reading(tmp_path, monkeypatch, extension):
    # A sparse 1 GiB file whose header says 32768² BC5 (1 GiB of blocks, 16 GiB decoded): refused
    # from the header, in one line, having allocated next to nothing (not a MemoryError).
    import tracemalloc

    from normaltools.io.dds import dds_header
    from normaltools.io.ktx2 import ktx2_layout

    big = Texture("bc5", 32768, 32768, [np.zeros((1, 1, 16), np.uint8)])
    header = dds_header(big) if extension == ".dds" else ktx2_layout(big)[0]
    path = _sparse(tmp_path / f"big{extension}", header, 32768 * 32768)
    monkeypatch.setenv("NORMALTOOLS_MAX_PIXELS", str(8192 * 8192))
    tracemalloc.start()
    try:
        with pytest.raises(ImageFileError) as refused:
            read_texture(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    message = str(refused.value)
    assert "32768x32768" in message and "NORMALTOOLS_MAX_PIXELS" in message and "\n" not in message
    assert peak < 1 << 20, peak
    with pytest.raises(ImageFileError, match="the limit asked for"):
        read_texture(path, max_pixels=1000)
    # a texture within the limit reads as before
    small = write_texture(tmp_path / f"small{extension}", _texture("bc5"))
    assert read_texture(small, max_pixels=20 * 12).height == 20
    with pytest.raises(ImageFileError, match="more than the 239"):
        read_texture(small, max_pixels=20 * 12 - 1)


@pytest.mark.stability
@pytest.mark.parametrize("extension", [".dds", ".ktx2"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf], ids=["nan", "inf", "-inf"])
def test_nan_and_infinite_half_texels_are_refused_naming_the_file(tmp_path, extension, bad):
    texture = _texture("rgba16f", mips=False)
    texture.levels[0][3, 5, 1] = bad
    with pytest.raises(InvalidDataError, match=r"t\.\w+: rgba16f level 0 holds NaN or infinite"):
        write_texture(tmp_path / f"t{extension}", texture)
    assert not list(tmp_path.iterdir())
    # a file written by someone else: the reader refuses it, naming the file and the level
    good = write_texture(tmp_path / f"good{extension}", _texture("rgba16f", mips=False))
    data = bytearray(good.read_bytes())
    one = np.float16(1.0).tobytes()
    at = data.rfind(one)  # the last texel's alpha
    data[at : at + 2] = np.float16(bad).tobytes()
    (tmp_path / f"bad{extension}").write_bytes(bytes(data))
    with pytest.raises(ImageFileError, match=r"bad\.\w+: level 0 of the rgba16f texture holds NaN or infinite"):
        read_texture(tmp_path / f"bad{extension}")


@pytest.mark.parametrize("suffix", [".dds", ".ktx2"])
def test_a_cube_maps_pixel_limit_counts_its_six_faces(tmp_path, suffix):
    """``max_pixels`` bounds the level-0 texels of all faces (read_texture's docstring): a cube
    of 8×8 faces holds 384 of them, so 383 is refused from the header and 384 reads."""
    path = write_texture(tmp_path / f"c{suffix}", _cube("bc5", 8))
    with pytest.raises(ImageFileError, match="6 faces"):
        read_texture(path, max_pixels=6 * 64 - 1)
    assert read_texture(path, max_pixels=6 * 64).cube
