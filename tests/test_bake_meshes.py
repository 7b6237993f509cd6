"""The meshes a user has, prepared for a bake: normals by the file format's rule (glTF flat, OBJ and
PLY smooth), uv overlaps counted (bake.uv_overlaps), and the CLI's --unwrap, --decimate and --gltf."""

from __future__ import annotations

import json

import numpy as np
import pytest

from normaltools.bake import rasterize_uv, uv_overlaps
from normaltools.cli.main import main
from normaltools.frames import Mesh, flat_normals_mesh, smooth_normals, with_missing_normals
from normaltools.io import read_mesh, write_mesh
from normaltools.io.gltf import gltf_json
from normaltools.torus import tessellate_torus


@pytest.fixture(scope="module")
def torus():
    return tessellate_torus(1.0, 0.3, segments=(12, 6), backend="numpy")


# --- normals by the format's rule ------------------------------------------------------------


@pytest.mark.parametrize(
    ("extension", "rule"), [(".glb", "flat"), (".gltf", "flat"), (".obj", "smooth"), (".ply", "smooth")]
)
def test_a_mesh_without_normals_gets_its_formats_rule(tmp_path, torus, extension, rule):
    bare = Mesh(positions=torus.positions, indices=torus.indices, uv=torus.uv)
    write_mesh(tmp_path / f"m{extension}", bare)
    contents = read_mesh(tmp_path / f"m{extension}")
    assert contents.mesh.normals is None and contents.missing_normals == rule
    mesh = with_missing_normals(contents.mesh, contents.missing_normals)
    corners = torus.positions[torus.indices]
    if rule == "flat":
        # Every triangle its own vertices and its face normal (the cross product, unit).
        face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        face /= np.linalg.norm(face, axis=1, keepdims=True)
        assert mesh.vertex_count == 3 * torus.triangle_count
        np.testing.assert_allclose(mesh.normals.reshape(-1, 3, 3), np.repeat(face[:, None], 3, 1), atol=1e-6)
        np.testing.assert_array_equal(mesh.positions[mesh.indices], corners)
        np.testing.assert_allclose(mesh.uv[mesh.indices], torus.uv[torus.indices], atol=1e-7)  # glTF's v flip
    else:
        # Smooth and welded: the seam copies share a normal, close to the torus's own.
        assert mesh.vertex_count == torus.vertex_count
        np.testing.assert_array_equal(mesh.normals, smooth_normals(torus.positions, torus.indices))
        assert np.array_equal(mesh.normals, mesh.normals[torus.weld])
        assert np.degrees(np.arccos(np.clip((mesh.normals * torus.normals).sum(1), -1, 1))).max() < 5
    # Normals the file has are kept whatever the rule.
    assert with_missing_normals(torus, rule) is torus


def test_bake_help_says_which_rule_applies_to_which_format(capsys):
    assert main(["bake", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "flat for glTF" in text and "smooth with the vertices at one position welded for OBJ and PLY" in text


# --- overlapping uv ---------------------------------------------------------------------------


def _centres_inside(triangle_uv, size):
    """Texel centres strictly inside a uv triangle, by barycentric signs (generic positions: no ties)."""
    rows, cols = np.mgrid[0:size, 0:size]
    point = np.stack([(cols + 0.5) / size, 1 - (rows + 0.5) / size], -1)
    a, b, c = triangle_uv
    signs = []
    for p, q in ((a, b), (b, c), (c, a)):
        signs.append((q[0] - p[0]) * (point[..., 1] - p[1]) - (q[1] - p[1]) * (point[..., 0] - p[0]))
    signs = np.stack(signs)
    return (signs > 0).all(0) | (signs < 0).all(0)


def test_two_overlapping_triangles_count_the_texels_in_both():
    size = 32
    uv = np.array([[0.11, 0.13], [0.83, 0.21], [0.37, 0.91], [0.29, 0.07], [0.93, 0.67], [0.07, 0.58]])
    indices = np.array([[0, 1, 2], [3, 4, 5]])
    expected = int((_centres_inside(uv[:3], size) & _centres_inside(uv[3:], size)).sum())
    assert expected > 50
    assert uv_overlaps(uv, indices, size) == expected
    assert uv_overlaps(uv, indices[:, ::-1], size) == expected  # either winding
    assert uv_overlaps(uv, indices[:1], size) == 0


@pytest.mark.stability
def test_a_mirrored_pair_overlaps_wholly_and_a_seamless_layout_not_at_all():
    size = 16
    # A grid island whose vertices sit on texel centres: every edge runs through centres.
    n = 8
    j, i = np.mgrid[0 : n + 1, 0 : n + 1]
    uv = np.stack([(i + 2.5) / size, (j + 3.5) / size], -1).reshape(-1, 2)
    corner = (j[:-1, :-1] * (n + 1) + i[:-1, :-1]).ravel()
    quads = np.stack([corner, corner + 1, corner + n + 2, corner + n + 1], -1)
    half = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    assert uv_overlaps(uv, half, size) == 0
    assert uv_overlaps(uv, half[:, ::-1], size) == 0
    # Conservative coverage, by contrast, gives the texels along shared edges to both sides;
    # the bake's raster picks one triangle per texel: the lowest index holding its centre.
    triangle, _ = rasterize_uv(uv, half, size, size, backend="numpy")
    island = int((triangle >= 0).sum())
    # The other half of a symmetric mesh mirrored onto the same uv (opposite winding): all of
    # the island's centres (the open square's 8 × 8 plus the rule's share of its border) twice.
    mirrored = np.concatenate([half, half[:, ::-1]])
    count = uv_overlaps(uv, mirrored, size)
    assert 64 <= count <= 81 and count < island
    # Shifted by a texel fraction, the centres are generic: exactly the 8 × 8 inside.
    assert uv_overlaps(uv + 0.1 / size, mirrored, size) == 64
    # A square cut along its diagonal u = v, which runs through the centres with row + col + 1 =
    # size, with corners that are not binary fractions: the two triangles' edge functions must
    # round alike (with the endpoints in each triangle's own order, 119 of 300 such layouts
    # counted false overlaps).
    rng = np.random.default_rng(7)
    for _ in range(100):
        low, high = rng.uniform(0.01, 0.3), rng.uniform(0.7, 0.99)
        square = np.array([[low, low], [high, low], [high, high], [low, high]])
        assert uv_overlaps(square, [[0, 1, 2], [0, 2, 3]], int(rng.integers(5, 64))) == 0


# --- the command line -------------------------------------------------------------------------


@pytest.fixture
def files(tmp_path, torus):
    high = tessellate_torus(1.0, 0.3, segments=(48, 24), backend="numpy")
    write_mesh(tmp_path / "high.ply", high)
    write_mesh(tmp_path / "bare.obj", Mesh(positions=torus.positions, indices=torus.indices))
    write_mesh(tmp_path / "low.obj", torus)
    return tmp_path


def test_a_low_mesh_without_uv_is_unwrapped_and_saying_so(files, capsys):
    pytest.importorskip("xatlas")
    argv = ["bake", str(files / "bare.obj"), str(files / "high.ply"), str(files / "n.png"), "--size", "32"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "bare.obj has no uv: unwrapping it (xatlas, 4 texels of padding)" in out
    assert "no uv overlaps" in out
    assert (files / "n.png").exists()


def test_decimate_makes_low_from_high_and_writes_the_gltf(files, capsys):
    pytest.importorskip("fast_simplification")
    pygltflib = pytest.importorskip("pygltflib")
    argv = [
        "bake",
        str(files / "high.ply"),
        str(files / "n.png"),
        "--size",
        "64",
        "--padding",
        "2",
        "--decimate",
        "400",
    ]
    assert main([*argv, "--gltf", str(files / "n.glb")]) == 0
    out = capsys.readouterr().out
    assert "HIGH decimated to" in out and "n.glb" in out
    document = pygltflib.GLTF2().load(str(files / "n.glb"))
    assert document is not None
    primitive = document.meshes[0].primitives[0]
    assert document.accessors[primitive.indices].count // 3 == pytest.approx(400, abs=4)
    material = gltf_json(files / "n.glb")["materials"][0]
    assert material["normalTexture"]["index"] == 0 and material["extras"]["maps"] == {"normal": "n.png"}
    # The same with - for LOW.
    assert main(["bake", "-", *argv[1:], "--overwrite", "-q"]) == 0


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["{high}", "{out}"], "give LOW HIGH OUT"),
        (["{low}", "{high}", "{out}", "--decimate", "100"], "--decimate makes LOW from HIGH"),
        (["{high}", "{out}", "--decimate", "lots"], "triangle count > 0 or 'auto'"),
        (["{high}", "{out}", "--decimate", "100", "--cage", "{low}"], "--cage"),
        (["{low}", "{high}", "{out}", "--view-distance", "3"], "--decimate auto"),
        (["{low}", "{high}", "{out}", "--gltf", "{folder}/n.glb", "--y", "directx"], "--y opengl"),
        (["{low}", "{high}", "{out}", "--gltf", "{folder}/n.glb", "--space", "object"], "not --space object"),
        (["{low}", "{high}", "{out}", "--gltf", "{folder}/n.obj"], ".glb or .gltf"),
        (["{low}", "{high}", "{out}", "--gltf", "/tmp/elsewhere.glb"], "OUT's folder"),
    ],
)
def test_usage_errors_are_one_line_and_write_nothing(files, capsys, arguments, message):
    names = {
        "low": str(files / "low.obj"),
        "high": str(files / "high.ply"),
        "out": str(files / "n.png"),
        "folder": str(files),
    }
    before = sorted(path.name for path in files.iterdir())
    assert main(["bake", *(argument.format(**names) for argument in arguments)]) != 0
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and message in error, error
    assert sorted(path.name for path in files.iterdir()) == before


def test_gltf_with_the_map_bound_loads_back(files):
    argv = ["bake", str(files / "low.obj"), str(files / "high.ply"), str(files / "n.png"), "--size", "32"]
    assert main([*argv, "--gltf", str(files / "n.gltf"), "-q"]) == 0
    back = read_mesh(files / "n.gltf")
    assert back.normal_texture is not None and back.mesh.tangents is not None
    assert json.dumps(gltf_json(files / "n.gltf")["materials"][0]["extras"]) == '{"maps": {"normal": "n.png"}}'


@pytest.mark.stability
def test_flat_normals_of_a_triangle_without_area_are_finite():
    mesh = Mesh(positions=np.zeros((3, 3), np.float32), indices=np.array([[0, 1, 2]], np.int32))
    flat = flat_normals_mesh(mesh)
    assert np.array_equal(flat.normals, np.tile(np.float32([0, 0, 1]), (3, 1)))


def test_the_gltf_hook_embeds_a_results_ao_and_lists_the_map_files(tmp_path, torus):
    """What ``bake_and_write``'s ``also`` hook writes for a bake with AO (``result.normal`` and
    ``result.ao``, as the texture set's result has them)."""
    import argparse
    from types import SimpleNamespace

    from PIL import Image

    from normaltools.cli.bake import write_texture_set
    from normaltools.io import publication

    rng = np.random.default_rng(3)
    normal = rng.normal(size=(8, 8, 3)).astype(np.float32)
    normal /= np.linalg.norm(normal, axis=2, keepdims=True)
    ao = rng.uniform(0, 1, (8, 8)).astype(np.float32)
    args = argparse.Namespace(
        gltf=str(tmp_path / "set.glb"), output=str(tmp_path / "set.png"), tangents="mikktspace",
        bits=None, backend="numpy", overwrite=False,
    )  # fmt: skip
    written = []
    with publication() as transaction:
        write_texture_set(
            args, torus, SimpleNamespace(normal=normal, ao=ao), transaction=transaction, inputs=[], written=written,
            files={"cavity": tmp_path / "set_cavity.png"}, extras={"box": [0, 1]},
        )  # fmt: skip
    document = gltf_json(tmp_path / "set.glb")
    material = document["materials"][0]
    assert material["extras"] == {"maps": {"cavity": "set_cavity.png", "normal": "set.png"}, "box": [0, 1]}
    back = read_mesh(tmp_path / "set.glb")
    assert back.mesh.tangents is not None and back.normal_texture is not None
    assert "occlusionTexture" in material and len(written) == 1
    # The occlusion image's pixels: AO rounded to 8 bits.
    data = (tmp_path / "set.glb").read_bytes()
    view = document["bufferViews"][
        document["images"][document["textures"][material["occlusionTexture"]["index"]]["source"]]["bufferView"]
    ]
    start = 20 + int.from_bytes(data[12:16], "little") + 8 + view.get("byteOffset", 0)
    pixels = np.asarray(Image.open(__import__("io").BytesIO(data[start : start + view["byteLength"]])))
    assert np.array_equal(pixels, np.round(ao * 255).astype(np.uint8))


@pytest.mark.parametrize(("extension", "flat"), [(".glb", True), (".obj", False)])
def test_render_reads_a_mesh_without_normals_by_its_formats_rule(tmp_path, torus, extension, flat):
    from normaltools.render.scenes import build_scene

    write_mesh(tmp_path / f"m{extension}", Mesh(positions=torus.positions, indices=torus.indices, uv=torus.uv))
    (scene,) = build_scene(str(tmp_path / f"m{extension}"), size=(16, 12), backend="numpy").scenes
    surface = scene.surface
    assert surface.vertex_count == (3 * torus.triangle_count if flat else torus.vertex_count)
    corners = surface.positions[surface.indices]
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    face /= np.linalg.norm(face, axis=1, keepdims=True)
    deviation = np.abs(surface.normals[surface.indices] - face[:, None]).max()
    assert (deviation < 1e-5) if flat else (deviation > 0.1)
