"""Mesh files: every format written, read back, and its attributes compared."""

from __future__ import annotations

import numpy as np
import pytest
from comparison import assert_close, assert_equal

from normaltools.errors import ImageFileError, InvalidDataError, UsageError
from normaltools.frames import Mesh
from normaltools.io import mesh as mesh_io
from normaltools.io import read_image, write_image
from normaltools.torus import tessellate_torus


@pytest.fixture(scope="module")
def torus():
    return tessellate_torus(1.0, 0.3, segments=(9, 5), uv_scale=(2, -1), backend="numpy")


@pytest.fixture
def normal_png(tmp_path, rng):
    pixels = rng.integers(0, 256, (8, 16, 3), dtype=np.uint8)
    path = tmp_path / "normal.png"
    write_image(path, pixels)
    return path, pixels


def assert_same_mesh(actual: Mesh, expected: Mesh, *, tangents=True, uv_atol=0.0):
    for name in ("positions", "normals"):
        values = getattr(actual, name)
        assert values.dtype == np.float32
        assert_equal(values, getattr(expected, name).astype(np.float32), what=name)
    assert actual.indices.dtype == np.int32
    assert_equal(actual.indices, expected.indices.astype(np.int32), what="indices")
    assert_close(actual.uv, expected.uv, atol=uv_atol, what="uv")
    assert actual.uv.dtype == np.float32
    if tangents:
        assert actual.tangents.dtype == np.float32
        assert_equal(actual.tangents, expected.tangents.astype(np.float32), what="tangents")


@pytest.mark.parametrize("extension", [".glb", ".gltf"])
def test_gltf_round_trip_with_normal_texture(tmp_path, torus, normal_png, extension):
    texture_path, pixels = normal_png
    path = mesh_io.write_mesh(tmp_path / f"torus{extension}", torus, normal_texture=texture_path)
    contents = mesh_io.read_mesh(path)
    assert_same_mesh(contents.mesh, torus, uv_atol=1e-7)  # v → 1 − v → v in float32
    assert contents.normal_texture == texture_path.read_bytes()
    assert contents.normal_texture_mime == "image/png"
    assert (contents.mesh.tangents[:, 3] == -1).all()  # uv_scale (2, −1): mirrored

    document = mesh_io.gltf_json(path)
    assert document["asset"]["version"] == "2.0"
    primitive = document["meshes"][0]["primitives"][0]
    assert set(primitive["attributes"]) == {"POSITION", "NORMAL", "TANGENT", "TEXCOORD_0"}
    accessors = document["accessors"]
    assert accessors[primitive["attributes"]["TANGENT"]]["type"] == "VEC4"
    position = accessors[primitive["attributes"]["POSITION"]]
    assert_close(np.array(position["min"]), torus.positions.min(axis=0), atol=0)
    assert_close(np.array(position["max"]), torus.positions.max(axis=0), atol=0)
    assert accessors[primitive["indices"]]["componentType"] == 5125
    material = document["materials"][primitive["material"]]
    assert material["normalTexture"]["index"] == 0
    assert document["samplers"][0]["wrapS"] == document["samplers"][0]["wrapT"] == 10497
    if extension == ".glb":
        assert path.read_bytes()[:4] == b"glTF"
    else:
        assert document["buffers"][0]["uri"].startswith("data:application/octet-stream;base64,")


def test_gltf_stores_texcoords_with_the_origin_at_the_top(tmp_path, torus):
    """glTF's uv origin is the image's top-left: TEXCOORD_0 = (u, 1 − v)."""
    import pygltflib

    path = mesh_io.write_mesh(tmp_path / "torus.glb", torus)
    document = pygltflib.GLTF2().load(str(path))
    accessor = document.accessors[document.meshes[0].primitives[0].attributes.TEXCOORD_0]
    view = document.bufferViews[accessor.bufferView]
    raw = np.frombuffer(document.binary_blob(), np.float32, accessor.count * 2, view.byteOffset).reshape(-1, 2)
    assert_equal(raw[:, 0], torus.uv[:, 0])
    assert_close(raw[:, 1], 1 - torus.uv[:, 1].astype(np.float64), atol=1e-7)
    assert mesh_io.read_mesh(path).normal_texture is None


def test_gltf_embeds_an_encoded_array_as_png(tmp_path, torus, rng):
    pixels = rng.integers(0, 256, (4, 6, 3), dtype=np.uint8)
    contents = mesh_io.read_mesh(mesh_io.write_mesh(tmp_path / "t.gltf", torus, normal_texture=pixels))
    png = tmp_path / "back.png"
    png.write_bytes(contents.normal_texture)
    assert_equal(read_image(png), pixels)


@pytest.mark.parametrize(("dtype", "channels"), [(np.uint8, 3), (np.uint16, 4)])
def test_an_embedded_array_is_the_png_file_write_image_writes(tmp_path, torus, rng, dtype, channels):
    """The PNG is encoded in memory, by the same writer and settings as a ``.png`` file."""
    pixels = rng.integers(0, np.iinfo(dtype).max + 1, (37, 61, channels)).astype(dtype)
    contents = mesh_io.read_mesh(mesh_io.write_mesh(tmp_path / "t.glb", torus, normal_texture=pixels))
    assert contents.normal_texture == write_image(tmp_path / "n.png", pixels).read_bytes()


def test_obj_round_trip(tmp_path, torus):
    contents = mesh_io.read_mesh(mesh_io.write_mesh(tmp_path / "torus.obj", torus))
    assert_same_mesh(contents.mesh, torus, tangents=False)
    assert contents.mesh.tangents is None
    text = (tmp_path / "torus.obj").read_text()
    assert text.count("\nv ") == torus.vertex_count and text.count("\nf ") == torus.triangle_count


def test_obj_without_uv_or_normals(tmp_path):
    mesh = Mesh(positions=np.eye(3, dtype=np.float32), indices=np.array([[0, 1, 2]]))
    back = mesh_io.read_mesh(mesh_io.write_mesh(tmp_path / "plain.obj", mesh)).mesh
    assert_equal(back.positions, mesh.positions)
    assert back.normals is None and back.uv is None


def test_obj_corners_with_separate_v_vt_vn_indices_are_split_exactly(tmp_path):
    """Blender's, Maya's and ZBrush's OBJ: a quad of four positions, a uv seam on its diagonal
    (five vt) and a normal per triangle (two vn). Each corner must read back as exactly the
    records it names, and corners naming the same triple share one vertex."""
    v = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.5]]
    vt = [[0.0, 0.0], [0.5, 0.0], [0.5, 0.5], [0.6, 0.5], [0.0, 0.5]]
    vn = [[0.0, 0.0, 1.0], [0.0, -0.4472135954999579, 0.8944271909999159]]
    faces = [[(1, 1, 1), (2, 2, 1), (3, 3, 1)], [(1, 1, 2), (3, 4, 2), (4, 5, 2)]]
    lines = [f"v {' '.join(map(repr, p))}" for p in v] + [f"vt {' '.join(map(repr, t))}" for t in vt]
    lines += [f"vn {' '.join(map(repr, n))}" for n in vn]
    lines += ["f " + " ".join(f"{a}/{b}/{c}" for a, b, c in face) for face in faces]
    path = tmp_path / "seams.obj"
    path.write_text("\n".join(lines) + "\n")
    mesh = mesh_io.read_mesh(path).mesh
    assert mesh.indices.shape == (2, 3) and mesh.vertex_count == 6  # 1/1/1 and 1/1/2 differ in vn
    for triangle, face in zip(mesh.indices, faces):
        for vertex, (a, b, c) in zip(triangle, face):
            assert_equal(mesh.positions[vertex], np.float32(v[a - 1]))
            assert_equal(mesh.uv[vertex], np.float32(vt[b - 1]))
            assert_equal(mesh.normals[vertex], np.float32(vn[c - 1]))
    shared = path.with_name("shared.obj")
    shared.write_text(path.read_text() + "f 3/3/1 2/2/1 1/1/1\n")  # the first triangle's triples again
    again = mesh_io.read_mesh(shared).mesh
    assert again.vertex_count == 6 and sorted(again.indices[2]) == sorted(again.indices[0])


def test_obj_corners_that_name_vt_only_sometimes_are_refused(tmp_path):
    path = tmp_path / "mixed.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3\n")
    with pytest.raises(InvalidDataError, match="some face corners name a vt and others do not"):
        mesh_io.read_mesh(path)


def test_ply_round_trip(tmp_path, torus):
    path = mesh_io.write_mesh(tmp_path / "torus.ply", torus)
    assert path.read_bytes().startswith(b"ply\nformat binary_little_endian 1.0\n")
    assert_same_mesh(mesh_io.read_mesh(path).mesh, torus)


def test_float64_meshes_are_written_as_float32(tmp_path):
    mesh = tessellate_torus(1.0, 0.3, segments=(5, 3), dtype=np.float64, backend="numpy")
    back = mesh_io.read_mesh(mesh_io.write_mesh(tmp_path / "t.ply", mesh)).mesh
    assert back.positions.dtype == np.float32
    assert_close(back.positions, mesh.positions, atol=1e-7)


def test_mesh_writer_errors_leave_nothing_behind(tmp_path, torus, normal_png):
    texture_path, _ = normal_png
    with pytest.raises(UsageError, match="use one of"):
        mesh_io.write_mesh(tmp_path / "t.stl", torus)
    with pytest.raises(UsageError, match="normal texture"):
        mesh_io.write_mesh(tmp_path / "t.obj", torus, normal_texture=texture_path)
    with pytest.raises(UsageError, match="PNG or JPEG"):
        mesh_io.write_mesh(tmp_path / "t.glb", torus, normal_texture=tmp_path / "n.exr")
    with pytest.raises(UsageError, match="encoded"):
        mesh_io.write_mesh(tmp_path / "t.glb", torus, normal_texture=np.zeros((4, 4, 3), np.float32))
    broken = torus.replace(positions=np.full_like(torus.positions, np.nan))
    with pytest.raises(InvalidDataError, match="NaN"):
        mesh_io.write_mesh(tmp_path / "t.glb", broken)
    with pytest.raises(InvalidDataError, match="indices"):
        mesh_io.write_mesh(tmp_path / "t.ply", torus.replace(indices=torus.indices + 1000))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["normal.png"]


def test_a_failing_write_keeps_the_old_file(tmp_path, torus, monkeypatch):
    path = mesh_io.write_mesh(tmp_path / "t.obj", torus)
    before = path.read_bytes()

    def fail(staged, arrays):
        staged.write(b"partial")
        raise OSError(28, "disk full")

    obj_format = mesh_io.MESH_FILE_FORMATS[".obj"]
    monkeypatch.setitem(mesh_io.MESH_FILE_FORMATS, ".obj", obj_format._replace(write=fail))
    with pytest.raises(ImageFileError, match=r"t\.obj: writing failed \(.*disk full.*\)"):
        mesh_io.write_mesh(path, torus)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["t.obj"]


def test_reader_errors(tmp_path):
    with pytest.raises(UsageError):
        mesh_io.read_mesh(tmp_path / "x.stl")
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat ascii 1.0\nend_header\n")
    with pytest.raises(InvalidDataError, match="binary little-endian"):
        mesh_io.read_mesh(bad)


@pytest.mark.parametrize(
    ("extension", "segments", "blocks"),
    [
        (".glb", (1000, 1000), 16e6),
        (".gltf", (1000, 1000), 16e6),
        (".ply", (1000, 1000), 16e6),
        (".obj", (150, 80), 3e6),  # OBJ's blocks are smaller (Python numbers); tracemalloc slows it
    ],
)
def test_writers_stream_in_bounded_memory(tmp_path, extension, segments, blocks):
    """The writers once copied the mesh two or three times (GLB, PLY) or built Python lists of
    every face (OBJ, ≈ 250 B per vertex): what they allocate beyond the mesh must stay a few
    blocks of rows (``CHUNK_ROWS``, ``OBJ_CHUNK_ROWS``), a small fraction of the mesh."""
    import tracemalloc

    mesh = tessellate_torus(1.0, 0.3, segments=segments, backend="numpy")
    mesh_bytes = sum(getattr(mesh, name).nbytes for name in ("positions", "normals", "tangents", "uv", "indices"))
    tracemalloc.start()
    try:
        before, _ = tracemalloc.get_traced_memory()
        path = mesh_io.write_mesh(tmp_path / f"t{extension}", mesh)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak - before < 0.1 * mesh_bytes + blocks, (
        f"{(peak - before) / 1e6:.0f} MB for a {mesh_bytes / 1e6:.0f} MB mesh"
    )
    back = mesh_io.read_mesh(path).mesh
    assert_equal(back.positions[-1000:], mesh.positions[-1000:])
    assert_equal(back.indices[-1000:], mesh.indices[-1000:])
