"""The baked texture set as glTF (``io.gltf.write_baked_gltf``): loaded back by two independent
readers, pygltflib and trimesh, with the textures bound to the material's slots and their pixels
equal to what was given."""

from __future__ import annotations

import io

import numpy as np
import pytest

from normaltools.errors import InvalidDataError, UsageError
from normaltools.io import read_mesh
from normaltools.io.gltf import write_baked_gltf
from normaltools.torus import tessellate_torus


@pytest.fixture(scope="module")
def torus():
    return tessellate_torus(1.0, 0.3, segments=(9, 5), backend="numpy")


@pytest.fixture
def texture_set(rng):
    normal = rng.integers(0, 256, (12, 16, 3), dtype=np.uint8)
    ao = rng.uniform(0, 1, (6, 10)).astype(np.float32)
    return normal, ao


def _pixels(data: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)))


@pytest.mark.parametrize("extension", [".glb", ".gltf"])
def test_pygltflib_finds_the_textures_bound_and_the_pixels_equal(tmp_path, torus, texture_set, extension):
    import pygltflib

    normal, ao = texture_set
    path = tmp_path / f"baked{extension}"
    files = {"cavity": "baked_cavity.png", "position": "maps/baked_position.exr"}
    extras = {"position_box": {"min": [-1.3, -1.3, -0.3], "max": [1.3, 1.3, 0.3]}}
    write_baked_gltf(path, torus, textures={"normal": normal, "ao": ao}, files=files, extras=extras)
    document = pygltflib.GLTF2().load(str(path))
    assert document is not None
    material = document.materials[document.meshes[0].primitives[0].material]
    assert material.extras == {"maps": files, **extras}
    blob = document.binary_blob() if extension == ".glb" else document.get_data_from_buffer_uri(document.buffers[0].uri)

    def image_of(texture_info) -> np.ndarray:
        image = document.images[document.textures[texture_info.index].source]
        view = document.bufferViews[image.bufferView]
        assert image.mimeType == "image/png"
        return _pixels(blob[view.byteOffset : view.byteOffset + view.byteLength])

    assert np.array_equal(image_of(material.normalTexture), normal)
    assert np.array_equal(image_of(material.occlusionTexture), np.round(ao * 255).astype(np.uint8))
    attributes = document.meshes[0].primitives[0].attributes
    assert None not in (attributes.POSITION, attributes.NORMAL, attributes.TANGENT, attributes.TEXCOORD_0)
    # The project's own reader gets the mesh back (tangents with w, v up again).
    back = read_mesh(path).mesh
    assert np.array_equal(back.tangents, torus.tangents.astype(np.float32))
    np.testing.assert_allclose(back.uv, torus.uv, atol=1e-7)


def test_trimesh_loads_it_with_the_textures_bound(tmp_path, torus, texture_set):
    trimesh = pytest.importorskip("trimesh")
    normal, ao = texture_set
    path = tmp_path / "baked.glb"
    ao8 = np.round(ao * 255).astype(np.uint8)
    write_baked_gltf(path, torus, textures={"normal": normal, "ao": ao8}, files={}, extras={})
    scene = trimesh.load(str(path), process=False)
    (geometry,) = scene.geometry.values()
    assert len(geometry.faces) == torus.triangle_count
    material = geometry.visual.material
    assert np.array_equal(np.asarray(material.normalTexture), normal)
    assert np.array_equal(np.asarray(material.occlusionTexture), ao8)
    # trimesh reads TEXCOORD_0 and flips it back to v up, as the project's uv.
    np.testing.assert_allclose(geometry.visual.uv, torus.uv, atol=1e-6)


def test_bad_input_is_one_clear_error_and_no_file(tmp_path, torus, texture_set):
    normal, ao = texture_set
    path = tmp_path / "baked.glb"
    no_tangents = torus.replace(tangents=None)
    cases = [
        (UsageError, "needs textures", dict(mesh=torus, textures={"ao": ao})),
        (UsageError, "list height in files", dict(mesh=torus, textures={"normal": normal, "height": ao})),
        (UsageError, "encoded", dict(mesh=torus, textures={"normal": normal.astype(np.float32)})),
        (UsageError, "in \\[0, 1\\]", dict(mesh=torus, textures={"normal": normal, "ao": ao + 1})),
        (InvalidDataError, "tangents", dict(mesh=no_tangents, textures={"normal": normal})),
        (UsageError, "relative", dict(mesh=torus, textures={"normal": normal}, files={"id": "../id.png"})),
        (UsageError, "relative", dict(mesh=torus, textures={"normal": normal}, files={"id": "/tmp/id.png"})),
        (UsageError, "JSON", dict(mesh=torus, textures={"normal": normal}, extras={"box": np.nan})),
        (UsageError, "'maps'", dict(mesh=torus, textures={"normal": normal}, extras={"maps": 1})),
    ]
    for error, message, arguments in cases:
        arguments = {"files": {}, "extras": {}, **arguments}
        with pytest.raises(error, match=message):
            write_baked_gltf(path, **arguments)
        assert list(tmp_path.iterdir()) == []
    with pytest.raises(UsageError, match="glb or .gltf"):
        write_baked_gltf(tmp_path / "baked.obj", torus, textures={"normal": normal}, files={}, extras={})
    write_baked_gltf(path, torus, textures={"normal": normal}, files={}, extras={})
    with pytest.raises(UsageError, match="exists"):
        write_baked_gltf(path, torus, textures={"normal": normal}, files={}, extras={})
