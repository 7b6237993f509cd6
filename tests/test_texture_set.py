"""The texture set (``bake_maps``): each map against its closed form on small meshes, misses,
supersampling and padding of each map, the id groups the readers give, and the command line."""

from __future__ import annotations

import numpy as np
import pytest

from normaltools.bake import bake_normals
from normaltools.choices import BAKE_MAPS
from normaltools.errors import UsageError
from normaltools.frames import Mesh
from normaltools.render import scenes
from normaltools.texture_set import BakedMaps, _majority, bake_maps, group_colours

SIZE = 16


def plane(x0=0.0, x1=1.0, y0=0.0, y1=1.0, z=lambda x, y: 0.0 * x, n=2, uv=True):
    """A grid of (n+1)² vertices over [x0, x1] × [y0, y1] at height z(x, y); uv = (x, y) on [0, 1]²."""
    xs, ys = np.meshgrid(np.linspace(x0, x1, n + 1), np.linspace(y0, y1, n + 1))
    x, y = xs.ravel(), ys.ravel()
    positions = np.stack([x, y, z(x, y)], axis=1)
    quads = [
        (j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i)
        for j in range(n)
        for i in range(n)
    ]
    indices = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], np.int32)
    coordinates = np.stack([(x - x0) / (x1 - x0), (y - y0) / (y1 - y0)], axis=1) if uv else None
    return Mesh(positions=positions, indices=indices, normals=None, uv=coordinates)


def icosphere(radius, centre, subdivisions=3):
    """The library's icosphere (``render.scenes.icosphere``): radial unit normals, no uv."""
    sphere = scenes.icosphere(subdivisions, radius=radius, centre=centre)
    return sphere.replace(normals=np.asarray(sphere.normals, np.float32))


def texel_centres(size):
    """(size, size, 2) the (u, v) of each texel centre, row 0 at the top (v up)."""
    rows, cols = np.mgrid[0:size, 0:size]
    return np.stack([(cols + 0.5) / size, 1 - (rows + 0.5) / size], axis=-1)


TILT = (0.1, 0.05)
TILT_NORMAL = np.array([-TILT[0], -TILT[1], 1]) / np.linalg.norm([TILT[0], TILT[1], 1])


def tilted(x, y):
    return 0.05 + TILT[0] * x + TILT[1] * y


def tilted_high():
    """z = 0.05 + 0.1·x + 0.05·y over [−0.2, 1.2] × [−0.3, 1.1], its exact normal at every vertex."""
    mesh = plane(-0.2, 1.2, -0.3, 1.1, z=tilted, n=3, uv=False)
    return mesh.replace(normals=np.tile(TILT_NORMAL, (mesh.vertex_count, 1)).astype(np.float32))


def test_position_and_world_normal_of_a_tilted_plane_are_the_normalized_hit_point_and_its_normal(backend):
    """The ray of texel (u, v) on the plane z = 0 hits z = 0.05 + 0.1·x + 0.05·y at
    (u, v, 0.05 + 0.1·u + 0.05·v); HIGH's box is [−0.2, 1.2] × [−0.3, 1.1] × [0.015, 0.225]."""
    maps = bake_maps(
        plane(),
        tilted_high(),
        SIZE,
        maps=("position", "world-normal"),
        front=0.5,
        rear=0.5,
        padding=0,
        **backend.options,
    )
    assert isinstance(maps, BakedMaps) and maps.normal is None and maps.ao is None
    lower, upper = maps.position_box
    np.testing.assert_allclose(lower, (-0.2, -0.3, tilted(-0.2, -0.3)), atol=1e-6)
    np.testing.assert_allclose(upper, (1.2, 1.1, tilted(1.2, 1.1)), atol=1e-6)
    uv = texel_centres(SIZE)
    hit = np.stack([uv[..., 0], uv[..., 1], tilted(uv[..., 0], uv[..., 1])], axis=-1)
    expected = (hit - lower) / (upper - lower)
    assert maps.covered.all() and not maps.missed.any()
    assert maps.position.dtype == np.float32 and maps.position.shape == (SIZE, SIZE, 3)
    np.testing.assert_allclose(maps.position, expected, atol=2e-6)
    np.testing.assert_allclose(maps.world_normal, np.broadcast_to(TILT_NORMAL, (SIZE, SIZE, 3)), atol=1e-6)


SPHERE_CENTRE = np.array([0.5, 0.5, -0.9])


def test_world_normal_of_a_sphere_is_the_radial_direction_at_the_hit(backend):
    high = icosphere(1.0, SPHERE_CENTRE, subdivisions=3)
    maps = bake_maps(plane(), high, SIZE, maps=("position", "world-normal"), front=0.2, rear=0.4, **backend.options)
    assert not maps.missed.any()
    lower, upper = maps.position_box
    point = lower + maps.position * (upper - lower)
    radial = (point - SPHERE_CENTRE) / np.linalg.norm(point - SPHERE_CENTRE, axis=-1, keepdims=True)
    # the hit lies on the sphere within the tessellation's sagitta (R·(1 − cos(half an edge)))
    assert np.abs(np.linalg.norm(point - SPHERE_CENTRE, axis=-1) - 1.0).max() < 0.01
    angles = np.degrees(np.arccos(np.clip((maps.world_normal * radial).sum(-1), -1, 1)))
    assert angles.max() < 0.5


def test_normal_and_height_are_bake_normals_bit_for_bit(backend):
    low, high = plane(), icosphere(1.0, SPHERE_CENTRE, subdivisions=2)
    options = {"front": 0.2, "rear": 0.4, "supersample": 2, "padding": 2, **backend.options}
    expected = bake_normals(low, high, 12, **options)
    maps = bake_maps(low, high, 12, maps=("normal", "height", "id"), **options)
    for name in ("normals", "covered", "missed", "height"):
        assert np.array_equal(getattr(expected, name), getattr(maps, "normal" if name == "normals" else name))
    space = bake_maps(low, high, 12, maps=("normal", "world-normal"), **{**options, "space": "object"})
    assert np.array_equal(space.normal, space.world_normal)  # the object-space normal map is world-normal


def two_parts(split=0.5):
    """Two planes at z = 0.05 side by side, x < split and x > split, as groups 0 and 1."""
    left = plane(0.0, split, 0.0, 1.0, z=lambda x, y: 0.05 + 0 * x, n=1, uv=False)
    right = plane(split, 1.0, 0.0, 1.0, z=lambda x, y: 0.05 + 0 * x, n=1, uv=False)
    positions = np.concatenate([left.positions, right.positions])
    indices = np.concatenate([left.indices, right.indices + left.vertex_count])
    groups = np.repeat(np.array([0, 1], np.int32), [left.triangle_count, right.triangle_count])
    return Mesh(positions=positions, indices=indices, groups=groups, group_names=("left", "right"))


def test_id_gives_each_part_its_colour(backend):
    maps = bake_maps(plane(), two_parts(), SIZE, maps=("id",), front=0.1, rear=0.1, padding=0, **backend.options)
    palette = group_colours(2)
    left = texel_centres(SIZE)[..., 0] < 0.5
    assert np.array_equal(maps.id_groups, np.where(left, 0, 1))
    assert np.array_equal(maps.id, np.where(left[..., None], palette[0], palette[1]))
    assert maps.group_names == ("left", "right")


def test_group_colours_are_distinct_stable_and_never_black():
    colours = group_colours(12)
    assert colours.dtype == np.float32 and colours.shape == (12, 3)
    assert np.array_equal(group_colours(3), colours[:3])  # a group's colour does not depend on the count
    gaps = np.linalg.norm(colours[:, None] - colours[None], axis=-1) + np.eye(12) * 9
    assert gaps.min() > 0.15  # any two at least 38 8-bit codes apart
    many = group_colours(40)
    assert len(np.unique(np.rint(many * 255).astype(np.uint8), axis=0)) == 40
    assert many.max(axis=1).min() >= 0.39  # far from the miss colour (black)


def test_majority_takes_the_most_frequent_group_lowest_on_ties():
    rng = np.random.default_rng(4)
    for s in (1, 2, 3):
        groups = rng.integers(-1, 3, size=(5 * s) * (5 * s)).astype(np.int32)
        chosen = _majority(groups, 5, s)
        blocks = groups.reshape(5, s, 5, s).transpose(0, 2, 1, 3).reshape(5, 5, -1)
        for (r, c), _ in np.ndenumerate(blocks[..., 0]):
            values = blocks[r, c][blocks[r, c] >= 0]
            if values.size == 0:
                assert chosen[r, c] == -1
            else:
                counts = np.bincount(values)
                assert chosen[r, c] == int(np.argmax(counts))  # argmax: the lowest of the most frequent


def test_supersampling_and_padding_of_each_map(backend):
    """A square island in the middle of the map, supersampled 2×2: position is linear over the
    plane, so each texel's mean is the texel centre's value; padding copies the nearest covered
    texel within 2 texels and fills the rest with the map's miss value."""
    low = plane(0.25, 0.75, 0.25, 0.75)
    low = low.replace(uv=low.positions[:, :2].copy())  # the island [0.25, 0.75]²
    high = tilted_high().replace(groups=np.zeros(tilted_high().triangle_count, np.int32))
    names = ("normal", "position", "world-normal", "height", "id")
    maps = bake_maps(low, high, SIZE, maps=names, front=0.5, rear=0.5, supersample=2, padding=2, **backend.options)
    uv = texel_centres(SIZE)
    inside = (np.abs(uv[..., 0] - 0.5) < 0.25) & (np.abs(uv[..., 1] - 0.5) < 0.25)
    assert np.array_equal(maps.covered, inside)
    lower, upper = maps.position_box
    hit = np.stack([uv[..., 0], uv[..., 1], tilted(uv[..., 0], uv[..., 1])], axis=-1)
    np.testing.assert_allclose(maps.position[inside], ((hit - lower) / (upper - lower))[inside], atol=2e-6)
    from scipy import ndimage

    reached = ndimage.binary_dilation(inside, np.ones((5, 5), bool)) & ~inside
    _, (rows, cols) = ndimage.distance_transform_cdt(~inside, metric="chessboard", return_indices=True)
    far = ~inside & ~reached
    fills = {"normal": (0, 0, 1), "position": (0, 0, 0), "world-normal": (0, 0, 1), "height": 0, "id": (0, 0, 0)}
    for name in names:
        values = maps.get(name)
        assert np.array_equal(values[reached], values[rows[reached], cols[reached]]), name
        assert (values[far] == np.float32(fills[name])).all(), name
        assert np.isfinite(values).all() and values.dtype == np.float32
    assert (maps.id_groups[far] == -1).all() and (maps.id_groups[inside | reached] == 0).all()


@pytest.mark.stability
def test_every_map_is_finite_and_documented_where_the_rays_miss(backend):
    """The high plane covers x < 0.5 only (one of its triangles collapsed to a point, zero area):
    the right half's rays miss, and each map holds its documented miss value there."""
    high = plane(-0.1, 0.5, -0.1, 1.1, z=lambda x, y: 0.05 + 0 * x, n=2, uv=False)
    degenerate = np.concatenate([high.indices, [[0, 0, 0]]]).astype(np.int32)
    high = high.replace(indices=degenerate)
    low = plane()
    names = tuple(BAKE_MAPS)
    maps = bake_maps(low, high, SIZE, maps=names, front=0.1, rear=0.1, padding=0, ao_rays=4, **backend.options)
    right = texel_centres(SIZE)[..., 0] > 0.5
    assert np.array_equal(maps.missed, right)
    for name in names:
        assert np.isfinite(maps.get(name)).all(), name
    assert (maps.normal[right] == (0, 0, 1)).all() and (maps.height[right] == 0).all()
    assert (maps.bent[right] == (0, 0, 1)).all() and (maps.ao[right] == 1).all() and (maps.thickness[right] == 1).all()
    assert (maps.curvature[right] == 0).all() and (maps.cavity[right] == 0.5).all()
    assert (maps.world_normal[right] == (0, 0, 1)).all()  # the low plane's unit normal
    assert (maps.id[right] == 0).all() and (maps.id_groups[right] == -1).all()
    lower, upper = maps.position_box  # the low point, normalized to HIGH's box and clipped
    uv = texel_centres(SIZE)
    low_point = np.stack([uv[..., 0], uv[..., 1], np.zeros((SIZE, SIZE))], axis=-1)
    expected = np.clip((low_point - lower) / np.where(upper > lower, upper - lower, 1), 0, 1)
    expected[..., 2] = 0.5  # HIGH has no extent in z
    np.testing.assert_allclose(maps.position[right], expected[right], atol=2e-6)


def test_bad_options_are_refused_before_any_work():
    low, high = plane(), tilted_high()
    for options in (
        {"maps": ("normal", "glow")},
        {"maps": ()},
        {"maps": ("ao",), "ao_rays": 0},
        {"maps": ("ao",), "ao_distance": -1.0},
        {"maps": ("ao",), "ao_seed": -1},
        {"maps": ("cavity",), "cavity_scale": 0.0},
    ):
        with pytest.raises(UsageError):
            bake_maps(low, high, 8, **options)
    with pytest.raises(UsageError, match="groups"):
        bake_maps(low, high.replace(groups=np.zeros(3, np.int32)), 8, maps=("id",))


# ---- the readers' groups ------------------------------------------------------------------


def test_obj_groups_come_from_usemtl_else_from_o_and_g(tmp_path):
    from normaltools.io import read_mesh

    body = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n"
    path = tmp_path / "m.obj"
    path.write_text(body + "o a\nusemtl red\nf 1 2 3\no b\nusemtl blue\nf 2 4 3\nusemtl red\nf 1 3 4\n")
    mesh = read_mesh(path).mesh
    assert mesh.groups.tolist() == [0, 1, 0] and mesh.group_names == ("red", "blue")
    path.write_text(body + "f 1 2 3\ng one\nf 2 4 3\ng two\nf 1 3 4\n")
    mesh = read_mesh(path).mesh
    assert mesh.groups.tolist() == [0, 1, 2] and mesh.group_names == ("default", "one", "two")
    path.write_text(body + "f 1 2 3\nf 2 4 3\n")
    assert read_mesh(path).mesh.groups is None


def test_ply_groups_come_from_a_material_index_face_property(tmp_path):
    from normaltools.io import read_mesh

    header = (
        "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
        "property float z\nelement face 2\nproperty list uchar int vertex_indices\nproperty int material_index\nend_header\n"
    )
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], "<f4").tobytes()
    face = np.dtype([("n", "u1"), ("i", "<i4", 3), ("m", "<i4")])
    faces = np.array([(3, (0, 1, 2), 7), (3, (1, 3, 2), 2)], face).tobytes()
    path = tmp_path / "m.ply"
    path.write_bytes(header.encode() + vertices + faces)
    mesh = read_mesh(path).mesh
    assert mesh.groups.tolist() == [1, 0] and mesh.group_names == ("material_index 2", "material_index 7")


def test_gltf_primitives_are_joined_and_their_materials_are_the_groups(tmp_path):
    import pygltflib as gltf

    from normaltools.io import read_mesh

    parts = two_parts()
    halves = [(parts.indices[parts.groups == g]) for g in (0, 1)]
    document = gltf.GLTF2(asset=gltf.Asset(version="2.0"))
    blob = b""
    primitives = []
    for material, tris in enumerate(halves):
        used = np.unique(tris)
        remap = np.searchsorted(used, tris).astype("<u4")
        positions = np.asarray(parts.positions[used], "<f4")
        for data, kind, component in ((positions, "VEC3", 5126), (remap.ravel(), "SCALAR", 5125)):
            document.bufferViews.append(gltf.BufferView(buffer=0, byteOffset=len(blob), byteLength=data.nbytes))
            accessor = gltf.Accessor(
                bufferView=len(document.bufferViews) - 1, componentType=component, count=len(data), type=kind
            )
            if kind == "VEC3":
                accessor.min, accessor.max = positions.min(0).tolist(), positions.max(0).tolist()
            document.accessors.append(accessor)
            blob += data.tobytes()
        primitives.append(
            gltf.Primitive(
                attributes=gltf.Attributes(POSITION=len(document.accessors) - 2),
                indices=len(document.accessors) - 1,
                material=1 - material,
            )
        )
    document.materials = [gltf.Material(name="steel"), gltf.Material(name="wood")]
    document.meshes.append(gltf.Mesh(primitives=primitives))
    document.buffers.append(gltf.Buffer(byteLength=len(blob)))
    document.set_binary_blob(blob)
    path = tmp_path / "parts.glb"
    document.save_binary(str(path))
    mesh = read_mesh(path).mesh
    assert mesh.triangle_count == parts.triangle_count
    assert mesh.group_names == ("wood", "steel")  # in order of first use: primitive 0 is material 1
    assert mesh.groups.tolist() == [0] * len(halves[0]) + [1] * len(halves[1])
    # the joined mesh bakes like the one it was made from
    maps = bake_maps(plane(), mesh, SIZE, maps=("id",), front=0.1, rear=0.1, padding=0, backend="numpy")
    left = texel_centres(SIZE)[..., 0] < 0.5
    assert np.array_equal(maps.id_groups, np.where(left, 0, 1))


# ---- the command line ---------------------------------------------------------------------


def write_pair(tmp_path):
    from normaltools.io import write_mesh

    low, high = tmp_path / "low.obj", tmp_path / "high.obj"
    write_mesh(low, plane())
    parts = two_parts()
    lines = ["v {!r} {!r} {!r}".format(*p) for p in parts.positions.tolist()]
    for group, name in enumerate(("left", "right")):
        lines.append(f"usemtl {name}")
        lines += ["f {} {} {}".format(*t) for t in (parts.indices[parts.groups == group] + 1).tolist()]
    high.write_text("\n".join(lines) + "\n")
    return low, high


def test_the_cli_writes_every_map_beside_out_with_its_metadata(tmp_path, capsys):
    from normaltools.cli.main import main
    from normaltools.io import read_image
    from normaltools.io.images import oiio_module

    low, high = write_pair(tmp_path)
    out = tmp_path / "n.png"
    names = ",".join(BAKE_MAPS)
    arguments = ["bake", str(low), str(high), str(out), "--size", str(SIZE), "--front", "0.1", "--rear", "0.1"]
    assert main([*arguments, "--maps", names, "--padding", "0", "--ao-rays", "4", "--backend", "numpy"]) == 0
    printed = capsys.readouterr().out
    expected = {
        name: f"n_{name}.exr" if name in ("height", "curvature", "position") else f"n_{name}.png" for name in BAKE_MAPS
    }
    del expected["normal"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["low.obj", "high.obj", "n.png", *expected.values()])
    for name in names.split(","):
        assert f"  {name}: {SIZE * SIZE:,} covered, 0 missed" in printed
    oiio = oiio_module()
    spec = oiio.ImageInput.open(str(tmp_path / "n_position.exr")).spec()
    box_min = [float(x) for x in spec.getattribute("normaltools:box_min").split()]
    np.testing.assert_allclose(box_min, (0, 0, 0.05), atol=1e-6)
    assert spec.getattribute("normaltools:map") == "position"
    id_spec = oiio.ImageInput.open(str(tmp_path / "n_id.png")).spec()
    assert id_spec.getattribute("normaltools:groups") == "0=left; 1=right"
    colours = read_image(tmp_path / "n_id.png")
    assert colours.dtype == np.uint8 and colours.shape == (SIZE, SIZE, 3)
    palette = np.rint(group_colours(2) * 255).astype(np.uint8)
    left = texel_centres(SIZE)[..., 0] < 0.5
    assert np.array_equal(colours, np.where(left[..., None], palette[0], palette[1]))
    assert read_image(tmp_path / "n_position.exr").dtype == np.float32
    ao_spec = oiio.ImageInput.open(str(tmp_path / "n_ao.png")).spec()
    assert (
        ao_spec.getattribute("normaltools:ao_rays") == "4"
        and float(ao_spec.getattribute("normaltools:ao_distance")) > 0
    )
    ao = read_image(tmp_path / "n_ao.png")
    assert ao.dtype == np.uint8 and ao.shape == (SIZE, SIZE, 1) and (ao == 255).all()  # an open floor
    assert read_image(tmp_path / "n_bent.png").shape == (SIZE, SIZE, 3)


def test_the_cli_checks_every_map_output_before_any_work_and_writes_nothing_on_error(tmp_path, capsys):
    from normaltools.cli.main import main

    low, high = write_pair(tmp_path)
    out = tmp_path / "n.png"
    base = ["bake", str(low), str(high), str(out), "--size", "8", "--backend", "numpy"]
    (tmp_path / "n_id.png").write_bytes(b"keep")
    before = sorted(tmp_path.iterdir())
    assert main([*base, "--maps", "normal,position,id"]) != 0  # n_id.png exists, no --overwrite
    assert "n_id.png exists" in capsys.readouterr().err
    assert sorted(tmp_path.iterdir()) == before and (tmp_path / "n_id.png").read_bytes() == b"keep"
    for bad in (
        ["--maps", "normal,glow"],
        ["--maps", "ao", "--ao-distance", "-1"],
        ["--maps", "position", "--ao-seed", "-2"],
    ):
        assert main([*base, *bad]) != 0
        assert sorted(tmp_path.iterdir()) == before
    err = capsys.readouterr().err
    assert "unknown map glow" in err and "--ao-distance must be a positive length" in err
    assert all(len(line) < 300 for line in err.strip().splitlines())


@pytest.mark.parametrize("radius", [1.0, 2.0])
def test_curvature_of_a_sphere_is_one_over_its_radius_and_cavity_follows_its_scale(backend, radius):
    """An icosphere whose vertices lie on the sphere, with radial normals: H = +1/R at every hit;
    cavity = clip(0.5 + ½·H·scale) = 0.5 + 0.25/R with scale 0.5."""
    high = icosphere(radius, np.array([0.5, 0.5, 0.1 - radius]), subdivisions=3)
    maps = bake_maps(
        plane(), high, SIZE, maps=("curvature", "cavity"), front=0.2, rear=0.6, cavity_scale=0.5, **backend.options
    )
    assert not maps.missed.any() and maps.curvature.dtype == np.float32
    np.testing.assert_allclose(maps.curvature, 1 / radius, rtol=1e-4)
    np.testing.assert_allclose(maps.cavity, 0.5 + 0.25 / radius, atol=1e-5)
    assert maps.cavity_scale == 0.5 and maps.normal is None


def test_curvature_inside_a_sphere_is_negative(backend):
    """The inside of a unit sphere seen from within (normals towards the centre, winding flipped):
    a concave bowl, H = −1."""
    sphere = icosphere(1.0, np.array([0.5, 0.5, 0.9]), subdivisions=3)
    bowl = sphere.replace(indices=sphere.indices[:, ::-1].copy(), normals=-sphere.normals)
    maps = bake_maps(
        plane(0.3, 0.7, 0.3, 0.7), bowl, SIZE, maps=("curvature", "cavity"), front=0.05, rear=0.2, **backend.options
    )
    assert not maps.missed.any()
    np.testing.assert_allclose(maps.curvature, -1.0, rtol=1e-4)
    assert (maps.cavity < 0.5).all()


# ---- ao, bent, thickness (normaltools.occlusion at the hits) ------------------------------


def closed_box(floor, lower=(-1.0, -1.0, -0.5), upper=(2.0, 2.0, 0.5)):
    """``floor`` inside the six faces of a box that every occlusion ray from it meets."""
    (x0, y0, z0), (x1, y1, z1) = lower, upper
    corners = np.array([[x, y, z] for z in (z0, z1) for y in (y0, y1) for x in (x0, x1)], float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    box = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], np.int32)
    positions = np.concatenate([floor.positions, corners])
    indices = np.concatenate([floor.indices, box + floor.vertex_count]).astype(np.int32)
    normals = np.concatenate([floor.normals, np.tile([0, 0, 1], (8, 1))]).astype(np.float32)
    return Mesh(positions=positions, indices=indices, normals=normals)


def test_ao_of_an_open_plane_is_one_and_its_bent_normal_leans_little(backend):
    maps = bake_maps(
        plane(),
        tilted_high(),
        SIZE,
        maps=("normal", "ao", "bent"),
        front=0.5,
        rear=0.5,
        ao_rays=16,
        ao_distance=0.5,
        **backend.options,
    )
    assert maps.ao.dtype == np.float32 and (maps.ao == 1).all()
    assert maps.ao_distance == 0.5 and maps.ao_rays == 16 and maps.ao_seed == 0
    # the mean of 16 stratified cosine-weighted directions: within a few degrees of the normal
    angles = np.degrees(np.arccos(np.clip((maps.bent * maps.normal).sum(-1), -1, 1)))
    assert angles.max() < 6


@pytest.mark.stability
def test_a_fully_occluded_bent_normal_is_the_normal_map_bit_for_bit(backend):
    """Inside a closed box every AO ray is occluded: AO 0, and the bent normal is n_h exactly,
    expressed in the low frame by the bake's own conversion: the normal map, bit for bit, in
    tangent and in object space."""
    high = closed_box(tilted_high())
    low = plane()
    low = low.replace(uv=np.stack([low.positions[:, 1], 1 - low.positions[:, 0]], axis=1))  # T = +y: no identity frame
    for space in ("tangent", "object"):
        maps = bake_maps(
            low, high, SIZE, maps=("normal", "ao", "bent"), front=0.3, rear=0.3, space=space,
            ao_rays=8, ao_distance=10.0, supersample=2, **backend.options,
        )  # fmt: skip
        assert (maps.ao == 0).all()
        assert np.array_equal(maps.bent, maps.normal), space
        assert not np.array_equal(maps.normal, np.broadcast_to(np.float32([0, 0, 1]), maps.normal.shape))


@pytest.mark.parametrize("t", [0.05, 0.1])
def test_thickness_of_a_slab_is_its_closed_form_over_the_distance(backend, t):
    """A slab of thickness t ≤ D, wide beside D: cosine-weighted inward rays meet the far face at
    t/cos θ; the mean distance with misses counted as D is 2t − t²/D; the map stores it / D."""
    top = plane(-2.0, 3.0, -2.0, 3.0, z=lambda x, y: 0 * x, n=1, uv=False)
    bottom = top.replace(positions=top.positions - [0, 0, t], indices=top.indices[:, ::-1].copy())
    slab = Mesh(
        positions=np.concatenate([top.positions, bottom.positions]),
        indices=np.concatenate([top.indices, bottom.indices + top.vertex_count]).astype(np.int32),
        normals=np.concatenate([np.tile([0, 0, 1], (4, 1)), np.tile([0, 0, -1], (4, 1))]).astype(np.float32),
    )
    distance = 0.2
    maps = bake_maps(
        plane(),
        slab,
        8,
        maps=("thickness",),
        front=0.01,
        rear=0.01,
        ao_rays=256,
        ao_distance=distance,
        **backend.options,
    )
    expected = (2 * t - t * t / distance) / distance
    assert abs(float(maps.thickness.mean()) - expected) < 0.01
    assert np.abs(maps.thickness - expected).max() < 0.03


def test_ao_is_reproducible_by_seed_and_padded_with_its_miss_value(backend):
    low = plane(0.25, 0.75, 0.25, 0.75)
    low = low.replace(uv=low.positions[:, :2].copy())
    wall = plane(-1.0, 2.0, -1.0, 2.0, n=1, uv=False)
    wall = wall.replace(positions=wall.positions[:, [2, 1, 0]] + [0.6, 0, 0])  # the plane x = 0.6 beside the island
    floor = tilted_high()
    high = Mesh(
        positions=np.concatenate([floor.positions, wall.positions]),
        indices=np.concatenate([floor.indices, wall.indices + floor.vertex_count]).astype(np.int32),
        normals=np.concatenate([floor.normals, np.tile([-1, 0, 0], (4, 1))]).astype(np.float32),
    )
    options = {"maps": ("ao", "thickness"), "front": 0.5, "rear": 0.5, "ao_rays": 8, "ao_distance": 0.5}
    first = bake_maps(low, high, SIZE, supersample=2, padding=2, **options, **backend.options)
    again = bake_maps(low, high, SIZE, supersample=2, padding=2, **options, **backend.options)
    other = bake_maps(low, high, SIZE, supersample=2, padding=2, ao_seed=7, **options, **backend.options)
    assert np.array_equal(first.ao, again.ao) and not np.array_equal(first.ao, other.ao)
    assert (first.ao[first.covered] < 1).any()  # the wall occludes the texels near it
    from scipy import ndimage

    reached = ndimage.binary_dilation(first.covered, np.ones((5, 5), bool)) & ~first.covered
    far = ~first.covered & ~reached
    assert (first.ao[far] == 1).all() and (first.thickness[far] == 1).all()
    _, (rows, cols) = ndimage.distance_transform_cdt(~first.covered, metric="chessboard", return_indices=True)
    assert np.array_equal(first.ao[reached], first.ao[rows[reached], cols[reached]])


def test_every_map_of_the_kernels_matches_the_numpy_reference(queue):
    """The bake on the device (raster, frames, bake_texels, change_frame, the occlusion kernels)
    against the NumPy reference of each, every map, supersampled 2×2 at an odd size, on a sphere
    cap inside reach of a wall (AO, bent, thickness not trivial), with groups."""
    sphere = icosphere(1.0, SPHERE_CENTRE, subdivisions=2)
    wall = plane(-1.0, 2.0, -1.0, 2.0, n=1, uv=False)
    wall = wall.replace(positions=wall.positions[:, [2, 1, 0]] + [0.8, 0, -0.5])
    high = Mesh(
        positions=np.concatenate([sphere.positions, wall.positions]),
        indices=np.concatenate([sphere.indices, wall.indices[:, ::-1] + sphere.vertex_count]).astype(np.int32),
        normals=np.concatenate([sphere.normals, np.tile([-1, 0, 0], (4, 1))]).astype(np.float32),
        groups=np.repeat(np.int32([0, 1]), [sphere.triangle_count, 2]),
    )
    options = {"maps": tuple(BAKE_MAPS), "front": 0.2, "rear": 0.4, "supersample": 2, "ao_rays": 8, "ao_distance": 1.0}
    kernel = bake_maps(plane(), high, 11, queue=queue, **options)
    reference = bake_maps(plane(), high, 11, backend="numpy", **options)
    assert np.array_equal(kernel.covered, reference.covered) and np.array_equal(kernel.missed, reference.missed)
    tolerances = {"normal": 1e-5, "bent": 1e-5, "world-normal": 1e-5, "position": 1e-6, "height": 1e-6}
    tolerances.update({"curvature": 1e-5, "cavity": 1e-6, "ao": 1e-6, "thickness": 1e-5, "id": 0})
    for name, tolerance in tolerances.items():
        np.testing.assert_allclose(kernel.get(name), reference.get(name), atol=tolerance, rtol=0, err_msg=name)
    assert (kernel.ao < 1).any() and np.array_equal(kernel.id_groups, reference.id_groups)


def test_the_gltf_lists_every_map_and_their_metadata_in_its_extras(tmp_path):
    from normaltools.cli.main import main
    from normaltools.io.gltf import gltf_json

    low, high = write_pair(tmp_path)
    out, glb = tmp_path / "n.png", tmp_path / "n.glb"
    arguments = ["bake", str(low), str(high), str(out), "--size", "8", "--front", "0.1", "--rear", "0.1", "-q"]
    assert (
        main(
            [*arguments, "--maps", "normal,ao,position,id", "--ao-rays", "2", "--gltf", str(glb), "--backend", "numpy"]
        )
        == 0
    )
    (material,) = gltf_json(glb)["materials"]
    extras = material["extras"]
    assert extras["maps"] == {"normal": "n.png", "ao": "n_ao.png", "position": "n_position.exr", "id": "n_id.png"}
    box = extras["position_box"]
    assert box["min"] == pytest.approx([0, 0, 0.05]) and box["max"] == pytest.approx([1, 1, 0.05])
    assert extras["ao"]["rays"] == 2 and extras["ao"]["seed"] == 0 and extras["id_groups"] == ["left", "right"]
    assert "occlusionTexture" in material and "normalTexture" in material


def test_height_out_is_the_height_map_written_where_it_says(tmp_path, capsys):
    from normaltools.cli.main import main
    from normaltools.io import read_image

    low, high = write_pair(tmp_path)
    out, height = tmp_path / "n.png", tmp_path / "h.exr"
    arguments = ["bake", str(low), str(high), str(out), "--size", "8", "--front", "0.1", "--rear", "0.1"]
    assert main([*arguments, "--maps", "height,id", "--height-out", str(height), "--backend", "numpy"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["h.exr", "high.obj", "low.obj", "n.png", "n_id.png"]
    np.testing.assert_allclose(read_image(height)[..., 0], 0.05, atol=1e-6)  # HIGH lies 0.05 above LOW
    assert "  normal: 64 covered" in capsys.readouterr().out  # OUT is always the normal map


def test_gltf_meshes_are_placed_by_their_nodes_and_grouped_by_node(tmp_path):
    """Two nodes place one triangle mesh: one translated and turned 90° about z, one mirrored
    (scale −1 in x, which flips the winding back to counter-clockwise); one material, so the
    groups are the nodes."""
    import pygltflib as gltf

    from normaltools.io import read_mesh

    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "<f4")
    normals = np.array([[0, 0, 1]] * 3, "<f4")
    indices = np.array([0, 1, 2], "<u4")
    blob = positions.tobytes() + normals.tobytes() + indices.tobytes()
    document = gltf.GLTF2(asset=gltf.Asset(version="2.0"))
    document.bufferViews = [
        gltf.BufferView(buffer=0, byteOffset=0, byteLength=36),
        gltf.BufferView(buffer=0, byteOffset=36, byteLength=36),
        gltf.BufferView(buffer=0, byteOffset=72, byteLength=12),
    ]
    document.accessors = [
        gltf.Accessor(bufferView=0, componentType=5126, count=3, type="VEC3", min=[0, 0, 0], max=[1, 1, 0]),
        gltf.Accessor(bufferView=1, componentType=5126, count=3, type="VEC3"),
        gltf.Accessor(bufferView=2, componentType=5125, count=3, type="SCALAR"),
    ]
    primitive = gltf.Primitive(attributes=gltf.Attributes(POSITION=0, NORMAL=1), indices=2, material=0)
    document.meshes = [gltf.Mesh(primitives=[primitive])]
    document.materials = [gltf.Material(name="one")]
    turn = [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)]
    document.nodes = [
        gltf.Node(name="turned", mesh=0, translation=[5, 0, 0], rotation=turn),
        gltf.Node(name="parent", translation=[0, 0, 2], children=[2]),
        gltf.Node(name="mirrored", mesh=0, scale=[-1, 1, 1]),
    ]
    document.scenes = [gltf.Scene(nodes=[0, 1])]
    document.scene = 0
    document.buffers = [gltf.Buffer(byteLength=len(blob))]
    document.set_binary_blob(blob)
    path = tmp_path / "nodes.glb"
    document.save_binary(str(path))
    mesh = read_mesh(path).mesh
    assert mesh.group_names == ("turned", "mirrored") and mesh.groups.tolist() == [0, 1]
    np.testing.assert_allclose(mesh.positions[:3], [[5, 0, 0], [5, 1, 0], [4, 0, 0]], atol=1e-6)
    np.testing.assert_allclose(mesh.positions[3:], [[0, 0, 2], [-1, 0, 2], [0, 1, 2]], atol=1e-6)
    np.testing.assert_allclose(mesh.normals, np.tile([0, 0, 1], (6, 1)), atol=1e-6)
    corners = mesh.positions[mesh.indices].astype(np.float64)
    faces = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    assert (faces[:, 2] > 0).all()  # both counter-clockwise about their normals


@pytest.mark.stability
def test_a_gltf_node_cycle_is_one_clear_error(tmp_path):
    import json

    from normaltools.errors import InvalidDataError
    from normaltools.io import read_mesh, write_mesh

    path = tmp_path / "m.gltf"
    write_mesh(path, plane())
    document = json.loads(path.read_text())
    document["nodes"][0]["children"] = [0]  # the node is its own child
    path.write_text(json.dumps(document))
    with pytest.raises(InvalidDataError, match="cycle"):
        read_mesh(path)
