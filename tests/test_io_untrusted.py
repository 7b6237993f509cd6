"""Untrusted input files (issue 7, items 2, 4 and 6): every failure is one of the package's errors
naming the file, one line, no native library chatter; one bad file never stops a batch; a glTF
reads no file outside its folder; what the readers return is valid; big images are refused from
their header.

One parametrized test per class of failure, one case per reproduction of the issue.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from comparison import assert_equal

import normaltools.io.images as images
from normaltools import height_to_normal_map
from normaltools.cli.main import main
from normaltools.errors import ImageFileError, InvalidDataError, UsageError
from normaltools.io import cubemap as cube_files
from normaltools.io import gltf as gltf_io
from normaltools.io import mesh as mesh_io
from normaltools.io import read_image, read_ktx_cubemap, read_mesh, write_image
from normaltools.native import captured_native_stderr, oiio_error
from normaltools.torus import tessellate_torus


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _png(width, height, *, idat=None) -> bytes:
    """A grey 8-bit PNG made by hand (valid CRCs), so its header can say anything."""
    if idat is None:
        idat = zlib.compress(b"".join(b"\0" + b"\x80" * width for _ in range(height)))
    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")


@pytest.fixture
def good_png(tmp_path, rng):
    return write_image(tmp_path / "good.png", rng.integers(0, 256, (12, 10, 1), dtype=np.uint8))


def _bad_exr(tmp_path, rng) -> Path:
    """The issue's reproduction: a byte that is not UTF-8 in the EXR header's channel list."""
    data = write_image(tmp_path / "src.exr", rng.random((8, 8, 1), dtype=np.float32)).read_bytes()
    (tmp_path / "src.exr").unlink()
    i = data.index(b"chlist\x00") + 6
    path = tmp_path / "bad.exr"
    path.write_bytes(data[:i] + b"\xf8" + data[i + 1 :])
    return path


# --- item 2: every error is the package's and names the file; a batch goes on -----------------------


def test_library_messages_that_are_not_utf8_are_escaped(tmp_path, rng):
    """OpenImageIO.geterror() raised UnicodeDecodeError for this file ("internal error")."""
    path = _bad_exr(tmp_path, rng)
    with pytest.raises(ImageFileError) as raised:
        read_image(path)
    message = str(raised.value)
    assert message.startswith(f"{path}: not a readable image")
    assert "\\xf8" in message  # the offending byte, escaped, as the library quoted it
    assert oiio_error() == ""  # nothing left pending


NON_UTF8_NAMES = ["bytes", "surrogate-escaped str"]


@pytest.mark.parametrize("kind", NON_UTF8_NAMES)
def test_file_names_that_are_not_utf8_are_read(tmp_path, rng, kind):
    """open(): incompatible function arguments, for b'b\\xff.png' (argv gives it as a
    surrogate-escaped str)."""
    pixels = rng.integers(0, 65536, (5, 7, 3), dtype=np.uint16)
    good = write_image(tmp_path / "good.png", pixels)
    raw = os.fsencode(tmp_path) + b"/b\xff.png"
    os.rename(good, raw)
    name = raw if kind == "bytes" else os.fsdecode(raw)
    back = read_image(name)
    assert back.dtype == np.uint16
    assert_equal(back, pixels)
    os.truncate(raw, 30)  # and an error about it names it, as the user typed it
    with pytest.raises(ImageFileError) as raised:
        read_image(name)
    assert str(raised.value).startswith(os.fsdecode(raw))


@pytest.mark.parametrize("extension", [".ply", ".ktx"])
def test_meshes_and_cube_maps_with_names_that_are_not_utf8_are_read(tmp_path, extension):
    name = os.fsdecode(os.fsencode(tmp_path) + b"/c\xff" + extension.encode())
    if extension == ".ply":
        Path(name).write_bytes(_ply(np.eye(3), [[0, 1, 2]])[1])
        assert_equal(read_mesh(name).mesh.positions, np.eye(3, dtype=np.float32))
    else:
        cube = np.arange(6 * 2 * 2 * 3, dtype=np.uint8).reshape(6, 2, 2, 3)
        Path(name).write_bytes(cube_files.ktx_cubemap_bytes(cube))
        assert_equal(read_ktx_cubemap(name), cube)


def _run(argv, capfd):
    status = main([str(a) for a in argv])
    out, err = capfd.readouterr()
    return status, out, err


def test_cli_reads_and_prints_a_name_that_is_not_utf8(tmp_path, good_png):
    """The installed script, with the name in argv as bytes: it is read, and printed back (on
    stdout and in an error on stderr) as the bytes it was."""
    script = shutil.which("normaltools", path=str(Path(sys.executable).parent))
    assert script is not None, "the console script is not installed beside this Python"
    source = os.fsencode(tmp_path) + b"/b\xff.png"
    os.rename(good_png, source)
    done = subprocess.run([script, "height2normal", source, tmp_path / "out.png"], capture_output=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(source + " → ".encode())
    assert read_image(tmp_path / "out.png").shape == (12, 10, 3)
    os.truncate(source, 40)
    done = subprocess.run([script, "height2normal", source, tmp_path / "again.png"], capture_output=True)
    assert done.returncode == 1 and done.stderr.startswith(b"normaltools height2normal: error: " + source)
    assert done.stderr.count(b"\n") == 1


NOT_UTF8_OUTPUTS = {
    "height2normal png": ["height2normal", "{good}", "{out}.png", "-q"],
    "height2normal exr": ["height2normal", "{good}", "{out}.exr", "--bits", "half", "-q"],
    "cubemap cross png": ["cubemap", "{out}.png", "--size", "8"],
    "cubemap dds": ["cubemap", "{out}.dds", "--size", "8"],
    "cubemap faces exr": ["cubemap", "{out}.exr", "--size", "8", "--layout", "faces"],
    "torus glb": ["torus", "{out}.glb", "--segments", "8", "8", "-q"],
    "torus obj": ["torus", "{out}.obj", "--segments", "8", "8", "-q"],
    "render png": ["render", "wall", "{out}.png", "--size", "16", "12", "-q"],
    "render exr": ["render", "torus", "{out}.exr", "--size", "16", "12", "--segments", "12", "6", "-q"],
}


@pytest.mark.parametrize("command", NOT_UTF8_OUTPUTS.values(), ids=NOT_UTF8_OUTPUTS)
@pytest.mark.parametrize("anonymous", [True, False], ids=["o_tmpfile", "named-temporary"])
def test_outputs_whose_names_are_not_utf8_are_written(tmp_path, good_png, monkeypatch, command, anonymous):
    """OpenImageIO's Python API takes only UTF-8 str names: outputs (and folders) named in other
    bytes are written all the same, with their temporaries anonymous or named."""
    from normaltools.io import publish

    monkeypatch.setattr(publish, "USE_O_TMPFILE", anonymous)
    folder = os.fsencode(tmp_path) + b"/d\xfe"
    os.mkdir(folder)
    out = os.fsdecode(folder + b"/o\xff")
    argv = [part.format(good=good_png, out=out) for part in command]
    assert main(argv) == 0
    written = sorted(os.listdir(folder))
    assert written and all(name.startswith(b"o\xff") for name in written), written
    for name in written:
        if name.endswith((b".png", b".exr")):
            assert read_image(folder + b"/" + name).size > 0


def _failing_conversion(monkeypatch, error):
    """``error`` raised while converting the 3x3 image (a bug, or the memory running out)."""
    from normaltools import height

    real = height.height_to_normal_map

    def convert(image, **options):
        if image.shape == (3, 3, 1):
            raise error
        return real(image, **options)

    monkeypatch.setattr(height, "height_to_normal_map", convert)  # what normaltools.height_files calls


BATCH_FAILURES = [
    "exr header not utf8",
    "folder name not utf8",
    "bug on one file",
    "memory on one file",
    "libpng chatter",
]


@pytest.mark.stability
@pytest.mark.parametrize("case", BATCH_FAILURES)
def test_one_bad_file_never_stops_a_batch(tmp_path, rng, good_png, capfd, monkeypatch, case):
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    if case == "exr header not utf8":
        inputs, bad = [_bad_exr(tmp_path, rng), good_png], "bad.exr"
    elif case == "folder name not utf8":  # found by the folder scan, read, converted
        folder = os.fsdecode(os.fsencode(tmp_path) + b"/d\xff")
        os.mkdir(folder)
        os.rename(good_png, os.path.join(folder, "good.png"))
        (Path(folder) / "x.png").write_bytes(b"not an image")
        inputs, bad = [folder], "x.png"
    elif case in ("bug on one file", "memory on one file"):
        _failing_conversion(monkeypatch, RuntimeError("simulated bug") if case.startswith("bug") else MemoryError())
        small = write_image(tmp_path / "small.png", np.zeros((3, 3), np.uint8))
        inputs, bad = [small, good_png], "small.png"
    else:
        cut = tmp_path / "cut.png"
        cut.write_bytes(good_png.read_bytes()[:60])
        inputs, bad = [cut, good_png], "cut.png"
    status, out, err = _run(["height2normal", *inputs, "--out-dir", out_dir], capfd)
    assert status == 1
    lines = err.splitlines()
    assert len(lines) == 2, err  # the file's line, then the summary
    assert bad in lines[0] and lines[0].startswith("normaltools height2normal: ")
    assert "libpng" not in err
    assert lines[1].startswith("converted 1 of 2 files (1 failed)")
    if case == "memory on one file":
        assert "not enough memory" in lines[0]
    assert [p.name for p in out_dir.iterdir()] == ["good_normal.png"]


# --- item 6 (reading): one clean line, native chatter captured ----------------------------------------


NATIVE_CHATTER = {
    "corrupt png (CRC)": lambda good: good[:29] + bytes([good[29] ^ 0xFF]) + good[30:],
    "truncated png": lambda good: good[: len(good) // 2],
    "0xN png": lambda good: _png(0, 4),
    "Nx0 png": lambda good: _png(4, 0),
}


@pytest.mark.parametrize("case", NATIVE_CHATTER)
def test_no_native_library_lines_on_stderr(tmp_path, good_png, capfd, case):
    """libpng printed its own 'libpng error: ...' line before ours."""
    path = tmp_path / "broken.png"
    path.write_bytes(NATIVE_CHATTER[case](good_png.read_bytes()))
    with pytest.raises(ImageFileError) as raised:
        read_image(path)
    assert str(raised.value).startswith(f"{path}: ")
    assert capfd.readouterr().err == ""
    status, _, err = _run(["height2normal", path, tmp_path / "out.png"], capfd)
    assert status == 1
    assert err.count("\n") == 1 and err.startswith(f"normaltools height2normal: error: {path}: "), err


def test_captured_stderr_is_folded_and_nests(capfd):
    with captured_native_stderr() as outer:
        os.write(2, b"first\n")
        with captured_native_stderr() as inner:
            os.write(2, b"second \xff\n")
        os.write(2, b"third\n")
    assert inner.text == "second \\xff"
    assert outer.text == "first second \\xff third"
    os.write(2, b"after\n")
    assert capfd.readouterr().err == "after\n"


def test_reads_in_threads_capture_their_own_chatter(tmp_path, good_png, capfd):
    from concurrent.futures import ThreadPoolExecutor

    broken = tmp_path / "broken.png"
    broken.write_bytes(good_png.read_bytes()[:70])

    def read(index):
        path = broken if index % 2 else good_png
        try:
            return read_image(path).shape
        except ImageFileError as error:
            return str(error)

    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(read, range(40)))
    assert results[0::2] == [(12, 10, 1)] * 20
    assert all(r.startswith(f"{broken}: ") for r in results[1::2])
    assert capfd.readouterr().err == ""


# --- item 4: glTF references outside the file's folder -------------------------------------------


@pytest.fixture(scope="module")
def small_torus():
    return tessellate_torus(1.0, 0.3, segments=(4, 3), backend="numpy")


def _external_gltf(folder: Path, torus, *, buffer_uri=None, image_uri=None) -> Path:
    """A .gltf whose buffer (and texture image) live in other files, named by the given URIs."""
    path = mesh_io.write_mesh(folder / "inline.gltf", torus, normal_texture=np.zeros((2, 2, 3), np.uint8))
    document = json.loads(path.read_text())
    path.unlink()
    data = base64.b64decode(document["buffers"][0]["uri"].partition(",")[2])
    if buffer_uri is not None:
        document["buffers"][0]["uri"] = buffer_uri
    image = document["images"][0]
    if image_uri is not None:
        start, length = (document["bufferViews"][image["bufferView"]][k] for k in ("byteOffset", "byteLength"))
        (folder / "texture.png").write_bytes(data[start : start + length])
        del image["bufferView"]
        image["uri"] = image_uri
    (folder / "mesh.bin").write_bytes(data)
    gltf = folder / "mesh.gltf"
    gltf.write_text(json.dumps(document))
    return gltf


def test_relative_references_inside_the_folder_are_read(tmp_path, small_torus):
    gltf = _external_gltf(tmp_path, small_torus, buffer_uri="mesh.bin", image_uri="texture.png")
    contents = read_mesh(gltf)
    assert_equal(contents.mesh.positions, small_torus.positions.astype(np.float32))
    assert contents.normal_texture == (tmp_path / "texture.png").read_bytes()
    assert contents.normal_texture_mime == "image/png"


URI_ESCAPES = [
    "absolute buffer",
    "dot-dot buffer",
    "percent-encoded dot-dot",
    "symlink out of the folder",
    "absolute image",
    "file scheme",
]


@pytest.mark.stability
@pytest.mark.parametrize("case", URI_ESCAPES)
def test_gltf_reads_no_file_outside_its_folder(tmp_path, small_torus, case):
    """An absolute or ../ buffer uri was read: an arbitrary file read."""
    secret_folder = tmp_path / "secret"
    secret_folder.mkdir()
    folder = tmp_path / "a" / "b"
    folder.mkdir(parents=True)
    secret = _external_gltf(secret_folder, small_torus).with_name("mesh.bin")  # a valid buffer, elsewhere
    uris = {
        "absolute buffer": {"buffer_uri": str(secret)},
        "dot-dot buffer": {"buffer_uri": "../../secret/mesh.bin"},
        "percent-encoded dot-dot": {"buffer_uri": "..%2F..%2Fsecret%2Fmesh.bin"},
        "symlink out of the folder": {"buffer_uri": "link.bin"},
        "absolute image": {"buffer_uri": "mesh.bin", "image_uri": str(secret_folder / "texture.png")},
        "file scheme": {"buffer_uri": f"file://{secret}"},
    }[case]
    if case == "absolute image":
        _external_gltf(secret_folder, small_torus, image_uri="texture.png")
    gltf = _external_gltf(folder, small_torus, **uris)
    if case != "absolute image":
        (folder / "mesh.bin").unlink()
    (folder / "link.bin").symlink_to(secret)
    with pytest.raises(ImageFileError) as raised:
        read_mesh(gltf)
    message = str(raised.value)
    assert message.startswith(f"{gltf}: ") and "only data URIs and relative paths inside" in message


@pytest.mark.stability
def test_a_link_swapped_in_after_the_check_is_refused(tmp_path, small_torus, monkeypatch):
    secret = _external_gltf(tmp_path, small_torus).with_name("mesh.bin")
    folder = tmp_path / "upload"
    folder.mkdir()
    gltf = _external_gltf(folder, small_torus, buffer_uri="mesh.bin")

    def swapping_open(name, *args, **kwargs):  # the race: the buffer becomes a link out
        if Path(name).name == "mesh.bin" and Path(name).parent == folder:
            Path(name).unlink()
            Path(name).symlink_to(secret)
        return open(name, *args, **kwargs)

    monkeypatch.setattr(gltf_io, "open", swapping_open, raising=False)  # the glTF reader's open
    with pytest.raises(ImageFileError, match="changed to a file outside the glTF's folder"):
        read_mesh(gltf)


# --- item 4: corrupt meshes: the package's errors, never invalid arrays ---------------------------


def _obj(text: str):
    return ".obj", text.encode()


def _ply(vertices: np.ndarray, faces, *, extra=b"", count=None):
    faces = np.asarray(faces)
    header = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {len(vertices)}\n"
        "property float x\nproperty float y\nproperty float z\n"
        f"element face {len(faces) if count is None else count}\n"
        "property list uchar int vertex_indices\nend_header\n"
    ).encode()
    records = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    records["n"], records["i"] = 3, faces
    return ".ply", header + np.asarray(vertices, "<f4").tobytes() + records.tobytes() + extra


def _gltf(edit):
    """A valid .gltf of one triangle with ``edit(document, blob)`` applied."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    indices = np.array([0, 1, 2], np.uint32)
    blob = bytearray(positions.tobytes() + indices.tobytes())
    document = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 12},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5125, "count": 3, "type": "SCALAR"},
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "mode": 4}]}],
    }
    edit(document, blob)
    document["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    return ".gltf", json.dumps(document).encode()


def _nan_position(document, blob):
    blob[0:4] = struct.pack("<f", float("nan"))


CORRUPT_MESHES = {
    "obj f 0 1 2": _obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n"),
    "obj index past the end": _obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n"),
    "obj nan position": _obj("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
    "obj beyond float32": _obj("v 1e39 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
    "obj ragged vertex": _obj("v 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
    "obj fewer uv than vertices": _obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1 2 3\n"),
    "obj not text": (".obj", b"v 0 0 0\n\xff\xfe\n"),
    "ply index out of range": _ply(np.eye(3), [[0, 1, 3]]),
    "ply negative index": _ply(np.eye(3), [[0, -1, 2]]),
    "ply nan": _ply(np.array([[np.nan, 0, 0], [1, 0, 0], [0, 1, 0]]), [[0, 1, 2]]),
    "ply truncated faces": _ply(np.eye(3), [[0, 1, 2]], count=5),
    "ply no vertices": (
        ".ply",
        b"ply\nformat binary_little_endian 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n",
    ),
    "ply header not ascii": (".ply", b"ply\nformat binary_little_endian 1.0\ncomment \xff\nend_header\n"),
    "gltf nan position": _gltf(_nan_position),
    "gltf index out of range": _gltf(lambda d, b: b.__setitem__(slice(44, 48), struct.pack("<I", 7))),
    "gltf count past the buffer": _gltf(lambda d, b: d["accessors"][0].update(count=1000)),
    "gltf view past the buffer": _gltf(lambda d, b: d["bufferViews"][0].update(byteOffset=40)),
    "gltf stride too small": _gltf(lambda d, b: d["bufferViews"][0].update(byteStride=4)),
    "gltf accessor offset past the view": _gltf(lambda d, b: d["accessors"][0].update(byteOffset=36)),
    "gltf wrong component type": _gltf(lambda d, b: d["accessors"][0].update(componentType=5121)),
    "gltf wrong type": _gltf(lambda d, b: d["accessors"][0].update(type="VEC2")),
    "gltf accessors not a list": _gltf(lambda d, b: d.update(accessors="x")),
    "gltf count not a number": _gltf(lambda d, b: d["accessors"][0].update(count=None)),
    "gltf attributes not an object": _gltf(lambda d, b: d["meshes"][0]["primitives"][0].update(attributes=3)),
    "gltf missing buffer file": _gltf(lambda d, b: d["buffers"].append({"byteLength": 4, "uri": "gone.bin"})),
    "gltf indices not triangles": _gltf(lambda d, b: d["accessors"][1].update(count=2)),
    "gltf not an object": (".gltf", b"[1, 2]"),
}


@pytest.mark.stability
@pytest.mark.parametrize("case", CORRUPT_MESHES)
def test_corrupt_meshes_raise_the_package_errors_naming_the_file(tmp_path, case):
    """read_mesh raised OSError, AttributeError, TypeError, or returned NaN positions, indices out
    of range or negative (OBJ f 0 1 2), attributes of mismatched lengths."""
    extension, data = CORRUPT_MESHES[case]
    path = tmp_path / f"corrupt{extension}"
    path.write_bytes(data)
    with pytest.raises((InvalidDataError, ImageFileError)) as raised:
        read_mesh(path)
    assert str(raised.value).startswith(f"{path}: ")


@pytest.mark.parametrize("extension", [".obj", ".ply", ".gltf"])
def test_the_hand_made_meshes_are_valid_before_corruption(tmp_path, extension):
    """The corrupt cases' builders make readable files when nothing is corrupted."""
    data = {
        ".obj": _obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 -1/-1\n")[1],
        ".ply": _ply(np.eye(3), [[0, 1, 2]])[1],
        ".gltf": _gltf(lambda d, b: None)[1],
    }[extension]
    path = tmp_path / f"valid{extension}"
    path.write_bytes(data)
    mesh = read_mesh(path).mesh
    assert mesh.positions.dtype == np.float32 and mesh.indices.dtype == np.int32
    assert_equal(mesh.indices, np.array([[0, 1, 2]], np.int32))


# --- item 4: KTX cube maps -----------------------------------------------------------------------


def _ktx_with(dtype, edit):
    cube = np.full((6, 2, 2, 3), 0.5, dtype)
    data = bytearray(cube_files.ktx_cubemap_bytes(cube))
    edit(data)
    return bytes(data)


def _texel(value, dtype):
    return lambda data: data.__setitem__(slice(68, 68 + np.dtype(dtype).itemsize), np.array([value], dtype).tobytes())


CORRUPT_KTX = {
    "nan float32 texel": _ktx_with(np.float32, _texel(np.nan, np.float32)),
    "inf half texel": _ktx_with(np.float16, _texel(np.inf, np.float16)),
    "base format not the format": _ktx_with(
        np.float32, lambda d: d.__setitem__(slice(32, 36), struct.pack("<I", 0x1908))
    ),
    "key/value bytes not a multiple of 4": _ktx_with(
        np.uint8, lambda d: d.__setitem__(slice(60, 64), struct.pack("<I", 3))
    ),
}


@pytest.mark.stability
@pytest.mark.parametrize("case", CORRUPT_KTX)
def test_corrupt_ktx_cube_maps_are_refused(tmp_path, case):
    """read_ktx_cubemap returned NaN texels."""
    path = tmp_path / "cube.ktx"
    path.write_bytes(CORRUPT_KTX[case])
    with pytest.raises(ImageFileError) as raised:
        read_ktx_cubemap(path)
    assert str(raised.value).startswith(f"{path}: ")


# --- item 4: the glTF normal texture is an image, typed from its bytes ---------------------------


def _texture_case(tmp_path, rng, case) -> Path:
    path = tmp_path / "texture.png"
    if case == "text named .png":
        path.write_text("hello world")
    elif case == "empty file":
        path.write_bytes(b"")
    elif case == "truncated png":
        good = write_image(tmp_path / "t.png", rng.integers(0, 256, (16, 16, 3), dtype=np.uint8))
        path.write_bytes(good.read_bytes()[:-40])
    return path


@pytest.mark.parametrize("case", ["text named .png", "empty file", "truncated png"])
def test_normal_textures_that_are_not_images_are_refused(tmp_path, rng, small_torus, case):
    """--normal-map embedded any bytes."""
    texture = _texture_case(tmp_path, rng, case)
    with pytest.raises(ImageFileError) as raised:
        mesh_io.write_mesh(tmp_path / "t.glb", small_torus, normal_texture=texture)
    assert str(raised.value).startswith(f"{texture}: ")
    assert not (tmp_path / "t.glb").exists()


def test_a_jpeg_named_png_is_embedded_as_jpeg(tmp_path, rng, small_torus, capfd):
    jpeg = write_image(tmp_path / "n.jpg", rng.integers(0, 256, (8, 8, 3), dtype=np.uint8))
    misnamed = tmp_path / "n.png"
    os.rename(jpeg, misnamed)
    status, _, err = _run(["torus", tmp_path / "t.glb", "--segments", "4", "3", "--normal-map", misnamed], capfd)
    assert status == 0, err
    contents = read_mesh(tmp_path / "t.glb")
    assert contents.normal_texture == misnamed.read_bytes()
    assert contents.normal_texture_mime == "image/jpeg"
    assert mesh_io.gltf_json(tmp_path / "t.glb")["images"][0]["mimeType"] == "image/jpeg"


def test_torus_refuses_a_text_file_as_normal_map(tmp_path, capfd):
    text = tmp_path / "text.png"
    text.write_text("hello world")
    status, _, err = _run(["torus", tmp_path / "t.glb", "--segments", "4", "3", "--normal-map", text], capfd)
    assert status == 1 and err.startswith(f"normaltools torus: error: {text}: not a PNG or JPEG image")
    assert not (tmp_path / "t.glb").exists()


# --- item 4: images too big for the whole-image path, refused from the header -------------------


@pytest.fixture(scope="module")
def huge_png(tmp_path_factory):
    """The issue's file: a valid PNG of 20000² (≈ 389 KB), which took 1.8 GB and 14 s to read."""
    compressor = zlib.compressobj(1)
    row = b"\0" * 20001
    idat = b"".join(compressor.compress(row) for _ in range(20000)) + compressor.flush()
    path = tmp_path_factory.mktemp("huge") / "huge.png"
    path.write_bytes(_png(20000, 20000, idat=idat))
    return path


@pytest.mark.stability
def test_an_image_too_big_for_the_memory_is_refused_from_its_header(huge_png, monkeypatch, capfd):
    monkeypatch.delenv(images.MAX_PIXELS_VARIABLE, raising=False)
    monkeypatch.setattr(images, "available_memory", lambda: 8 * 2**30)  # what a small machine has
    with pytest.raises(ImageFileError) as raised:
        read_image(huge_png)
    message = str(raised.value)
    assert message.startswith(
        f"{huge_png}: 20000x20000 is 400,000,000 pixels, more than the "
        f"{8 * 2**30 // images.WHOLE_IMAGE_BYTES_PER_PIXEL:,}"
    )
    assert "--max-pixels" in message and "NORMALTOOLS_MAX_PIXELS" in message
    # The command line streams such an image by bands (issue 13, tests/test_stream.py) unless a
    # limit is given, which then refuses it from its header as the library does.
    limit = 8 * 2**30 // images.WHOLE_IMAGE_BYTES_PER_PIXEL
    status, _, err = _run(["height2normal", huge_png, huge_png.with_name("o.png"), "--max-pixels", limit], capfd)
    assert status == 1 and err.count("\n") == 1 and "400,000,000 pixels" in err


def test_the_pixel_limit_is_exact_and_can_be_raised(tmp_path, good_png, monkeypatch, capfd):
    pixels = 12 * 10
    assert read_image(good_png, max_pixels=pixels).shape == (12, 10, 1)
    with pytest.raises(ImageFileError, match="120 pixels, more than the 119"):
        read_image(good_png, max_pixels=pixels - 1)
    monkeypatch.setenv(images.MAX_PIXELS_VARIABLE, str(pixels - 1))
    assert images.max_image_pixels() == pixels - 1
    with pytest.raises(ImageFileError, match=r"\$NORMALTOOLS_MAX_PIXELS"):
        read_image(good_png)
    out = tmp_path / "o.png"
    status, _, err = _run(["height2normal", good_png, out], capfd)
    assert status == 1 and "120 pixels" in err and not out.exists()
    status, _, err = _run(["height2normal", good_png, out, "--max-pixels", pixels], capfd)
    assert status == 0, err
    monkeypatch.setenv(images.MAX_PIXELS_VARIABLE, "lots")
    status, _, err = _run(["height2normal", good_png, tmp_path / "p.png"], capfd)
    assert status == 2 and err.count("\n") == 1 and "NORMALTOOLS_MAX_PIXELS" in err
    with pytest.raises(UsageError):
        read_image(good_png, max_pixels=0)


def test_images_of_many_channels_count_once_per_four(tmp_path, rng):
    path = write_image(tmp_path / "aovs.tif", rng.integers(0, 256, (4, 5, 9), dtype=np.uint8))
    assert read_image(path, max_pixels=60).shape == (4, 5, 9)  # 20 pixels x ceil(9 / 4)
    with pytest.raises(ImageFileError, match="20 pixels of 9 channels counts as 60, more than the 59"):
        read_image(path, max_pixels=59)


def test_torus_takes_the_pixel_limit_for_its_height_map(tmp_path, good_png, capfd):
    arguments = ["torus", tmp_path / "t.obj", "--segments", "4", "3", "--height", good_png, "--displace", "0.1"]
    status, _, err = _run(arguments + ["--max-pixels", 119], capfd)
    assert status == 1 and err.startswith(f"normaltools torus: error: {good_png}: 10x12 is 120 pixels")
    assert not (tmp_path / "t.obj").exists()
    status, _, err = _run(arguments + ["--max-pixels", 120], capfd)
    assert status == 0, err


@pytest.mark.stability
def test_a_fifo_is_not_read(tmp_path):
    fifo = tmp_path / "pipe.png"
    os.mkfifo(fifo)
    with pytest.raises(ImageFileError, match="not a regular file"):
        read_image(fifo)


@pytest.mark.parametrize("case", ["stream png wrap", "stream tiff clamp", "tiles zarr"])
def test_inputs_whose_names_are_not_utf8_stream_and_go_by_tiles(tmp_path, rng, case):
    """The streaming reader (which reopens a PNG to decode it again for wrap) and the tiled
    reader open names that are not UTF-8 as the whole-image reader does (they raised TypeError)."""
    import tifffile

    heights = rng.integers(0, 65536, size=(40, 37), dtype=np.uint16)
    extension = ".png" if "png" in case else ".tif"
    source = os.fsencode(tmp_path) + b"/h\xff" + extension.encode()
    if extension == ".png":
        write_image(os.fsdecode(source), heights)
    else:
        tifffile.imwrite(os.fsdecode(source), heights, tile=(16, 16))
    border = "wrap" if "wrap" in case else "clamp"
    target = os.fsencode(tmp_path) + (b"/n\xff.zarr" if "zarr" in case else b"/n\xff.png")
    argv = ["height2normal", os.fsdecode(source), os.fsdecode(target), "--border", border, "-q"]
    assert main(argv + (["--stream"] if "stream" in case else [])) == 0
    if "zarr" in case:
        import zarr

        result = np.asarray(zarr.open_array(os.fsdecode(target), mode="r"))
    else:
        result = read_image(target)
    assert_equal(result, height_to_normal_map(heights, border=border))
