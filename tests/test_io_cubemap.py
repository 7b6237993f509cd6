"""Cube map files: every layout read back, DDS and KTX headers checked byte by byte, the CLI."""

from __future__ import annotations

import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from comparison import assert_equal

from normaltools.cli.main import main
from normaltools.errors import ImageFileError, UsageError
from normaltools.io import cubemap as files
from normaltools.io import read_image
from normaltools.reference import cubemap as reference


def labelled_cube(size, dtype=np.uint8, channels=3):
    """A cube whose texels say where they are (face, row, column) so misplacements show."""
    face, row, column = np.meshgrid(np.arange(6), np.arange(size), np.arange(size), indexing="ij")
    cube = np.stack([face * 40 + 1, row, column] + [np.full_like(face, 9)] * (channels - 3), axis=-1)
    return cube.astype(dtype)


def texture_format(path):
    import OpenImageIO as oiio

    image = oiio.ImageInput.open(str(path))
    try:
        return image.spec().get_string_attribute("textureformat"), image.spec()
    finally:
        image.close()


# --- arrangements ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("arrange", "inverse", "shape"),
    [
        (files.cubemap_strip, files.cube_from_strip, (30, 5, 3)),
        (files.cubemap_sheet, files.cube_from_sheet, (10, 15, 3)),
        (files.cubemap_cross, files.cube_from_cross, (15, 20, 3)),
    ],
    ids=["strip", "3x2", "cross"],
)
def test_arrangements_round_trip(arrange, inverse, shape):
    cube = labelled_cube(5)
    image = arrange(cube)
    assert image.shape == shape and image.dtype == np.uint8
    assert_equal(inverse(image), cube)


def test_cross_places_faces_around_positive_z():
    size = 4
    cross = files.cubemap_cross(labelled_cube(size))
    cell = lambda row, column: cross[row * size, column * size, 0]  # noqa: E731 - face label
    assert [cell(1, 0), cell(1, 1), cell(1, 2), cell(1, 3)] == [1 * 40 + 1, 4 * 40 + 1, 0 * 40 + 1, 5 * 40 + 1]
    assert cell(0, 1) == 2 * 40 + 1 and cell(2, 1) == 3 * 40 + 1
    assert (cross[:size, :size] == 0).all()  # empty cells are black


def test_cross_faces_meet_seamlessly():
    # Along each fold of the cross the two touching texel rows are neighbours on the cube:
    # their directions are about one texel (2/N of a face) apart, never across the cube.
    size = 16
    cross = files.cubemap_cross(reference.normalization_cubemap(size, "float")).astype(np.float64) * 2 - 1
    folds = [  # (rows, columns) on each side of a boundary between two faces in the cross
        (np.s_[size : 2 * size, size - 1], np.s_[size : 2 * size, size]),  # -X | +Z
        (np.s_[size : 2 * size, 2 * size - 1], np.s_[size : 2 * size, 2 * size]),  # +Z | +X
        (np.s_[size : 2 * size, 3 * size - 1], np.s_[size : 2 * size, 3 * size]),  # +X | -Z
        (np.s_[size - 1, size : 2 * size], np.s_[size, size : 2 * size]),  # +Y over +Z
        (np.s_[2 * size - 1, size : 2 * size], np.s_[2 * size, size : 2 * size]),  # +Z over -Y
    ]
    for a, b in folds:
        cosine = np.sum(cross[a] * cross[b], axis=-1)
        assert (np.degrees(np.arccos(np.clip(cosine, -1, 1))) < 360 / (4 * size)).all()


# --- image layouts -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "layout", "dtype", "reassemble"),
    [
        ("cube.exr", "strip", np.float16, files.cube_from_strip),
        ("cube.tif", "3x2", np.uint16, files.cube_from_sheet),
        ("cube.tif", "strip", np.float32, files.cube_from_strip),
        ("cube.png", "cross", np.uint8, files.cube_from_cross),
        ("cube.png", "3x2", np.uint16, files.cube_from_sheet),
    ],
)
def test_image_layouts_round_trip(tmp_path, name, layout, dtype, reassemble):
    cube = labelled_cube(7, dtype)
    (path,) = files.write_cubemap(tmp_path / name, cube, layout=layout)
    pixels = read_image(path)
    assert pixels.dtype == dtype
    assert_equal(reassemble(pixels), cube)
    if layout in ("strip", "3x2") and name.endswith((".exr", ".tif")):
        assert texture_format(path)[0] == "CubeFace Environment"


def test_layout_from_the_extension(tmp_path):
    assert files.infer_layout("a.DDS") == "dds"
    assert files.infer_layout("a.ktx") == "ktx"
    assert files.infer_layout("a.png") == "cross"
    assert files.infer_layout("a.exr") == "strip"
    with pytest.raises(UsageError, match="layout"):
        files.infer_layout("a.jpg")
    (path,) = files.write_cubemap(tmp_path / "c.exr", labelled_cube(3, np.float32))
    assert read_image(path).shape == (18, 3, 3)


def test_six_face_images(tmp_path):
    cube = labelled_cube(5)
    paths = files.write_cubemap(tmp_path / "cube.png", cube, layout="faces")
    assert [p.name for p in paths] == [f"cube_{name}.png" for name in files.FACE_NAMES]
    for face, path in enumerate(paths):
        assert_equal(read_image(path), cube[face])
    placeholder = files.write_cubemap(tmp_path / "sky_{face}_x.tif", cube, layout="faces")
    assert placeholder[5].name == "sky_negz_x.tif"


def test_six_faces_are_all_or_nothing(tmp_path, monkeypatch):
    calls = []
    real_write = files.write_image

    def failing_write(path, pixels, **kwargs):  # the fourth face fails, after three were staged
        calls.append(path)
        if len(calls) == 4:
            raise ImageFileError(f"{path}: disk full")
        return real_write(path, pixels, **kwargs)

    monkeypatch.setattr(files, "write_image", failing_write)
    with pytest.raises(ImageFileError, match="disk full"):
        files.write_cubemap(tmp_path / "cube.png", labelled_cube(4), layout="faces")
    assert os.listdir(tmp_path) == []  # no faces, no temporaries


@pytest.mark.parametrize(
    ("name", "layout", "dtype", "message"),
    [
        ("c.dds", "dds", np.uint16, "RGBA8"),
        ("c.png", "cross", np.float16, "cannot store half"),
        ("c.png", "faces", np.int8, "ktx layout for snorm8"),
        ("c.ktx", "dds", np.uint8, ".dds extension"),
        ("c.png", "hexagon", np.uint8, "layout must be one of"),
        ("c.bmp", "strip", np.uint8, "cannot write .bmp"),
    ],
)
def test_outputs_that_cannot_hold_the_cube_are_refused_first(tmp_path, name, layout, dtype, message):
    with pytest.raises(UsageError, match=message):
        files.check_cubemap_output(tmp_path / name, layout=layout, dtype=dtype, size=8)
    assert os.listdir(tmp_path) == []


def test_sizes_a_format_cannot_hold_are_refused(tmp_path):
    with pytest.raises(UsageError, match="more than .tga holds"):
        files.check_cubemap_output(tmp_path / "c.tga", layout="strip", dtype=np.uint8, size=12000)
    files.check_cubemap_output(tmp_path / "c.tga", layout="strip", dtype=np.uint8, size=10922)


# --- DDS -------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("size", [1, 5, 16])
def test_dds_header_fields(tmp_path, size):
    (path,) = files.write_cubemap(tmp_path / "cube.dds", labelled_cube(size))
    data = path.read_bytes()
    assert len(data) == 4 + 124 + 6 * size * size * 4
    assert data[:4] == b"DDS "
    fields = struct.unpack_from("<7I", data, 4)
    assert fields[0] == 124  # dwSize
    assert fields[1] == 0x1 | 0x2 | 0x4 | 0x8 | 0x1000  # CAPS | HEIGHT | WIDTH | PITCH | PIXELFORMAT
    assert fields[2:5] == (size, size, 4 * size)  # height, width, pitch
    pixel_format = struct.unpack_from("<8I", data, 4 + 72)
    assert pixel_format == (32, 0x41, 0, 32, 0xFF, 0xFF00, 0xFF0000, 0xFF000000)  # RGB | ALPHAPIXELS
    caps, caps2 = struct.unpack_from("<2I", data, 4 + 104)
    assert caps == 0x1000 | 0x8  # TEXTURE | COMPLEX
    assert caps2 == 0x200 | 0x400 | 0x800 | 0x1000 | 0x2000 | 0x4000 | 0x8000  # CUBEMAP + six faces
    assert caps2 == 0xFE00
    assert fields[5:7] == (0, 0)  # depth, mip map count (no DDSD_DEPTH, DDSD_MIPMAPCOUNT)
    assert data[4 + 28 : 4 + 72] == bytes(44)  # dwReserved1[11]
    assert data[4 + 112 : 4 + 124] == bytes(12)  # caps3, caps4, reserved2
    # the texels: faces +X ... -Z, rows top first, bytes R G B A with alpha 255
    cube = labelled_cube(size)
    expected = b"".join(bytes([*cube[f, r, c], 255]) for f in range(6) for r in range(size) for c in range(size))
    assert data[128:] == expected


def test_dds_is_read_back_by_openimageio(tmp_path):
    cube = reference.normalization_cubemap(8)
    (path,) = files.write_cubemap(tmp_path / "cube.dds", cube)
    kind, spec = texture_format(path)
    assert kind == "CubeFace Environment"
    assert spec.get_string_attribute("dds:CubeMapSides") == "+x -x +y -y +z -z"
    pixels = read_image(path)  # OpenImageIO shows the faces as a 1x6 strip of tiles
    assert pixels.dtype == np.uint8 and pixels.shape == (48, 8, 4)
    assert_equal(files.cube_from_strip(pixels[..., :3]), cube)
    assert (pixels[..., 3] == 255).all()


def test_dds_keeps_a_fourth_channel(tmp_path):
    cube = labelled_cube(4, channels=4)
    (path,) = files.write_cubemap(tmp_path / "cube.dds", cube)
    assert_equal(files.cube_from_strip(read_image(path)), cube)


# --- KTX -------------------------------------------------------------------------------------------------

KTX_FORMATS = {  # dtype: (glType, glTypeSize, RGB internal format)
    np.uint8: (0x1401, 1, 0x8051),
    np.int8: (0x1400, 1, 0x8F96),
    np.uint16: (0x1403, 2, 0x8054),
    np.float16: (0x140B, 2, 0x881B),
    np.float32: (0x1406, 4, 0x8815),
}


@pytest.mark.parametrize("dtype", list(KTX_FORMATS), ids=lambda d: np.dtype(d).name)
@pytest.mark.parametrize("size", [1, 3, 4, 7])
def test_ktx_round_trip_and_header(tmp_path, dtype, size):
    cube = labelled_cube(size, dtype)
    (path,) = files.write_cubemap(tmp_path / "cube.ktx", cube)
    assert_equal(files.read_ktx_cubemap(path), cube)
    data = path.read_bytes()
    assert data[:12] == b"\xabKTX 11\xbb\r\n\x1a\n"
    header = struct.unpack_from("<13I", data, 12)
    gl_type, type_size, internal = KTX_FORMATS[dtype]
    assert header == (0x04030201, gl_type, type_size, 0x1907, internal, 0x1907, size, size, 0, 0, 6, 1, 0)
    row = 3 * size * type_size
    padded = (row + 3) // 4 * 4  # GL_UNPACK_ALIGNMENT 4
    (image_size,) = struct.unpack_from("<I", data, 64)
    assert image_size == padded * size  # one face, for a non-array cube map
    assert len(data) == 64 + 4 + 6 * image_size
    # each row: its texels little endian, then zeros up to the 4-byte row alignment
    little = np.dtype(dtype).newbyteorder("<")
    rows = b"".join(cube[f, r].astype(little).tobytes() + bytes(padded - row) for f in range(6) for r in range(size))
    assert data[68:] == rows


def test_ktx_four_channels(tmp_path):
    cube = labelled_cube(5, np.uint16, channels=4)
    (path,) = files.write_cubemap(tmp_path / "cube.ktx", cube)
    assert struct.unpack_from("<3I", path.read_bytes(), 24) == (0x1908, 0x805B, 0x1908)  # RGBA, RGBA16
    assert_equal(files.read_ktx_cubemap(path), cube)


def test_ktx_big_endian_files_are_read(tmp_path):
    cube = labelled_cube(3, np.uint16)
    data = bytearray(files.ktx_cubemap_bytes(cube))
    header = struct.unpack_from("<13I", data, 12)
    struct.pack_into(">13I", data, 12, *header)
    (image_size,) = struct.unpack_from("<I", data, 64)
    struct.pack_into(">I", data, 64, image_size)
    faces = np.frombuffer(bytes(data[68:]), np.uint8).reshape(6, 3, -1)
    swapped = faces[:, :, : 3 * 3 * 2].copy().view("<u2").byteswap().view(np.uint8)
    faces = faces.copy()
    faces[:, :, : 3 * 3 * 2] = swapped
    path = tmp_path / "big.ktx"
    path.write_bytes(bytes(data[:68]) + faces.tobytes())
    result = files.read_ktx_cubemap(path)
    assert result.dtype == np.uint16
    assert_equal(result, cube)


def test_bad_ktx_files_are_refused(tmp_path):
    good = files.ktx_cubemap_bytes(labelled_cube(4))
    cases = {
        "identifier": b"\x00" + good[1:],
        "truncated": good[:-10],
        "not a cube": good[: 12 + 40] + struct.pack("<I", 1) + good[12 + 44 :],
    }
    for name, data in cases.items():
        path = tmp_path / f"{name}.ktx"
        path.write_bytes(data)
        with pytest.raises(ImageFileError):
            files.read_ktx_cubemap(path)
    with pytest.raises(ImageFileError, match="missing.ktx: file not found"):
        files.read_ktx_cubemap(tmp_path / "missing.ktx")


@pytest.mark.parametrize("writer", [files.write_ktx_cubemap, files.write_dds_cubemap])
def test_writes_are_atomic(tmp_path, monkeypatch, writer):
    target = tmp_path / "cube.out"
    target.write_bytes(b"old")

    def failing_fsync(descriptor):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", failing_fsync)  # fails after the bytes were written
    with pytest.raises(ImageFileError, match="No space left"):
        writer(target, labelled_cube(4))
    assert target.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["cube.out"]


# --- the command line ------------------------------------------------------------------------------------


def test_cli_writes_each_layout(tmp_path, capsys):
    assert main(["cubemap", str(tmp_path / "a.dds"), "--size", "8"]) == 0
    assert "6 faces of 8x8, unorm8" in capsys.readouterr().out
    assert read_image(tmp_path / "a.dds").shape == (48, 8, 4)
    assert main(["cubemap", str(tmp_path / "b.ktx"), "--size", "4", "--storage", "snorm8"]) == 0
    assert files.read_ktx_cubemap(tmp_path / "b.ktx").dtype == np.int8
    assert main(["cubemap", str(tmp_path / "c.png"), "--size", "4", "--layout", "faces"]) == 0
    assert (tmp_path / "c_negz.png").exists()
    assert main(["cubemap", str(tmp_path / "d.exr"), "--size", "4", "--storage", "half", "--layout", "3x2"]) == 0
    assert read_image(tmp_path / "d.exr").shape == (8, 12, 3)


def test_cli_max_error_picks_and_reports(tmp_path, capsys):
    assert (
        main(["cubemap", str(tmp_path / "a.ktx"), "--max-error", "3", "--filter", "nearest", "--storage", "float"]) == 0
    )
    out = capsys.readouterr().out
    assert "the smallest that meets 3°" in out and "nearest" in out
    size = files.read_ktx_cubemap(tmp_path / "a.ktx").shape[1]
    assert abs(size - 81.03 / 3) <= 2


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--size", "0"], "at least 1 texel"),
        (["--size", "99999"], "too large"),
        (["--max-error", "0.1", "--storage", "unorm8"], "storage floor of unorm8"),
        (["--max-error", "-1"], "positive"),
        (["--storage", "float", "--layout", "dds"], "RGBA8"),
        (["--max-error", "0.01", "--max-size", "64"], "--max-size"),
        (["--max-error", "1", "--max-size", "0"], "at least 1 texel"),
        (["--size", "8", "--max-size", "64"], "--max-size applies only with --max-error"),
        (["--size", "8", "--storage", "snorm8", "--layout", "dds"], "RGBA8"),
    ],
)
def test_cli_usage_errors(tmp_path, capsys, arguments, message):
    output = tmp_path / ("x.ktx" if "--layout" not in arguments else "x.dds")
    assert main(["cubemap", str(output), *arguments]) == 2
    error = capsys.readouterr().err
    assert message in error and error.count("\n") == 1
    assert not output.exists()


def test_cli_size_and_max_error_exclude_each_other(tmp_path):
    assert main(["cubemap", str(tmp_path / "x.ktx"), "--size", "4", "--max-error", "1"]) == 2


def test_installed_script(tmp_path):
    # Beside this Python, as tests/test_cli.py looks: a missing script is a packaging failure,
    # not a reason to skip.
    script = shutil.which("normaltools", path=str(Path(sys.executable).parent))
    assert script is not None, "the console script is not installed beside this Python"
    result = subprocess.run(
        [script, "cubemap", str(tmp_path / "x.ktx"), "--size", "4"], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert files.read_ktx_cubemap(tmp_path / "x.ktx").shape == (6, 4, 4, 3)


@pytest.mark.parametrize(
    ("name", "layout", "dtype"),
    [
        ("c.ktx", "ktx", ">u2"),
        ("c.ktx", "ktx", ">f4"),
        ("c.ktx", "ktx", ">f2"),
        ("c.exr", "strip", ">f2"),
        ("c.png", "faces", ">u2"),
    ],
)
def test_big_endian_cubes_are_written_as_their_values(tmp_path, name, layout, dtype):
    """Once "KTX cannot store 16-bit texels": the writer converts to native order at its door."""
    cube = labelled_cube(4, np.dtype(dtype).newbyteorder("="))
    paths = files.write_cubemap(tmp_path / name, cube.astype(dtype), layout=layout)
    if layout == "ktx":
        back = files.read_ktx_cubemap(paths[0])
    elif layout == "strip":
        back = files.cube_from_strip(read_image(paths[0]))
    else:
        back = np.stack([read_image(p) for p in paths])
    assert back.dtype == cube.dtype
    assert_equal(back, cube)
