"""The renderer and its scenes: kernel vs reference images, the analytic torus against closed
form, the floor/wall identity, seams, mirrored uv, tessellated vs exact torus, no NaN, the CLI."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from normaltools.cli.main import main
from normaltools.height import height_to_normal
from normaltools.raycast import Camera, Hits
from normaltools.render import (
    Scene,
    brick_height,
    cast_torus,
    encode_srgb,
    mirrored_mesh,
    quad,
    render,
    torus_mesh,
    torus_scene,
    torus_segments_for_camera,
    two_planes_meshes,
    verify_torus_tessellation,
    wall_scene,
)
from normaltools.render.scenes import torus_camera
from normaltools.shading import Light, Material, interpolate_surface, shade

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)


def _smooth_map(shape=(32, 48)):
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]]
    height = 0.5 + 0.5 * np.sin(2 * np.pi * cols / shape[1]) * np.sin(2 * np.pi * rows / shape[0])
    return height_to_normal(height.astype(np.float32), strength=4, backend="numpy")


def _brick(size=64):
    return height_to_normal(brick_height(size), strength=3 * size / 256, backend="numpy")


@pytest.mark.parametrize("shadows", [False, True])
def test_kernel_render_matches_reference_render(queue, shadows):
    scene = torus_scene(size=(41, 29), segments=(24, 12), normal_map=_brick())
    kernel = render(scene, shadows=shadows, queue=queue)
    expected = render(scene, shadows=shadows, backend="numpy")
    assert kernel.image.dtype == np.float32 and kernel.image.shape == (29, 41, 3)
    difference = np.abs(kernel.image - expected.image)
    # Hits agree except, rarely, a ray through a shared edge picking the other triangle (same point).
    assert difference.max() < 1e-3 and difference.mean() < 1e-5
    assert np.array_equal(kernel.coverage, expected.coverage)
    if shadows:  # the light is above: the torus shadows part of its own inner wall
        plain = render(scene, queue=queue)
        assert (np.abs(plain.image - kernel.image).max(-1) > 0.05).sum() > 3


def test_exact_torus_cast_against_closed_form():
    # Rays straight down at (x, y, 10) hit the top of the tube at z = √(N² − (ρ − M)²).
    x = np.linspace(4.05, 7.95, 101)
    origins = np.stack([x * math.cos(0.3), x * math.sin(0.3), np.full_like(x, 10.0)], -1)
    t = cast_torus(origins, np.tile([0.0, 0.0, -1.0], (len(x), 1)), major=6, minor=2)
    np.testing.assert_allclose(t, 10 - np.sqrt(4 - (x - 6) ** 2), rtol=0, atol=1e-9)
    # Misses: through the hole, beside the torus, and pointing away.
    misses = cast_torus([[0, 0, 10], [9, 0, 10], [6, 0, 10]], [[0, 0, -1], [0, 0, -1], [0, 0, 1]], major=6, minor=2)
    assert (misses == -1).all()
    # A ray along the x axis from outside meets the outer equator at x = 8 first.
    np.testing.assert_allclose(cast_torus([[20, 0, 0]], [[-2, 0, 0]], major=6, minor=2), 6.0, atol=1e-9)


def test_floor_with_correct_frames_equals_the_wall_rotated_onto_it(queue):
    normal_map = _brick()

    # R: −90° about x, (x, y, z) → (x, z, −y): +Z → +Y, +Y → −Z (docs/conventions.md's floor:
    # B = (0, 0, −1)).
    def rotate(v):
        v = np.asarray(v, np.float64)
        return np.stack([v[..., 0], v[..., 2], -v[..., 1]], -1)

    wall = quad((-1, -1, 0), (2, 0, 0), (0, 2, 0))
    floor = quad(rotate((-1, -1, 0)), rotate((2, 0, 0)), rotate((0, 2, 0)))
    np.testing.assert_allclose(floor.normals[0], [0, 1, 0], atol=1e-7)
    np.testing.assert_allclose(floor.tangents[0], [1, 0, 0, 1], atol=1e-7)
    bitangent = floor.tangents[0, 3] * np.cross(floor.normals[0], floor.tangents[0, :3])
    np.testing.assert_allclose(bitangent, [0, 0, -1], atol=1e-7)
    eye, target, up, light = (0.3, 0.4, 2.5), (0, 0, 0), (0, 1, 0), (0.7, 0.9, 1.3)
    wall_scene_ = Scene("wall", Camera(eye, target, up, 45, 48, 40), wall, normal_map, Light(light))
    floor_scene = Scene(
        "floor", Camera(rotate(eye), rotate(target), rotate(up), 45, 48, 40), floor, normal_map, Light(rotate(light))
    )
    a = render(wall_scene_, queue=queue).image
    b = render(floor_scene, queue=queue).image
    assert np.abs(a - b).max() < 1e-4
    # The notes' mistake (the map's normal as the world normal) lights the floor wrongly.
    right, wrong = two_planes_meshes(correct=True), two_planes_meshes(correct=False)
    camera = Camera((0, 1.6, 3.2), (0, 0.55, -0.2), (0, 1, 0), 45, 48, 40)
    good = render(Scene("r", camera, right, normal_map, Light((0.3, 1.4, 1.2))), queue=queue).image
    bad = render(Scene("w", camera, wrong, normal_map, Light((0.3, 1.4, 1.2))), queue=queue).image
    floor_rows = slice(30, 40)
    assert np.abs(good[floor_rows] - bad[floor_rows]).mean() > 0.1


def test_torus_seams_shade_continuously(queue):
    # The same point on a seam edge reached from the triangles on either side (uv differs by the
    # repeat count there) must shade identically.
    mesh = torus_mesh((16, 8))
    n_s, n_t = mesh.segments
    j = np.arange(n_t)
    f = np.linspace(0.1, 0.9, 5)
    jj, ff = np.meshgrid(j, f, indexing="ij")
    jj, ff = jj.ravel(), ff.ravel()
    # s seam: quad (0, j) triangle 1 = (v00, v11, v01), edge v00–v01 (corners 0 and 2);
    #         quad (n_s − 1, j) triangle 0 = (v00, v10, v11), edge v10–v11 (corners 1 and 2).
    right = 2 * (jj * n_s + 0) + 1
    left = 2 * (jj * n_s + n_s - 1)
    # t seam: quad (i, 0) triangle 0 edge v00–v10 (corners 0, 1); quad (i, n_t − 1) triangle 1
    #         edge v01–v11 (corners 2, 1), reversed direction.
    ii = np.arange(n_s).repeat(len(f))
    fi = np.tile(f, n_s)
    bottom = 2 * (0 * n_s + ii)
    top = 2 * ((n_t - 1) * n_s + ii) + 1
    triangles_a = np.concatenate([right, bottom])
    barycentric_a = np.concatenate([np.stack([0 * ff, ff], -1), np.stack([fi, 0 * fi], -1)])
    triangles_b = np.concatenate([left, top])
    barycentric_b = np.concatenate([np.stack([1 - ff, ff], -1), np.stack([fi, 1 - fi], -1)])
    normal_map = _brick()
    results = []
    for triangles, barycentric in ((triangles_a, barycentric_a), (triangles_b, barycentric_b)):
        hits = Hits(np.ones(len(triangles), np.float32), triangles.astype(np.int32), barycentric.astype(np.float32))
        surface = interpolate_surface(mesh, hits, queue=queue)
        results.append((surface, shade(surface, eye=(0, -18, 10), normal_map=normal_map, queue=queue)))
    (sa, a), (sb, b) = results
    np.testing.assert_allclose(sa.position, sb.position, atol=2e-6)
    assert not np.allclose(sa.uv, sb.uv)  # the uv really differs by the repeat across the seam
    np.testing.assert_allclose(a.normal, b.normal, atol=2e-5)
    np.testing.assert_allclose(a.color, b.color, atol=1e-4)


def test_mirrored_uv_shades_like_the_unmirrored_mesh_when_w_is_honoured(queue, rng):
    normal_map = _brick()
    camera = Camera((0.5, 0, 2.0), (0.5, 0, 0), (0, 1, 0), 40, 40, 48)
    light = Light((0.9, 0.7, 1.0))

    def right_half(mesh):
        keep = mesh.positions[mesh.indices].mean(axis=1)[:, 0] > 0
        return mesh.replace(indices=mesh.indices[keep])

    mirrored = right_half(mirrored_mesh(honour_w=True))
    ignored = right_half(mirrored_mesh(honour_w=False))
    # The same half unmirrored (u = x, T = +X, w = +1) carrying the mirrored map: texels flipped
    # left-right and their x component negated.
    plain = quad((0, -1, 0), (1, 0, 0), (0, 2, 0))
    flipped = normal_map[:, ::-1] * np.float32([-1, 1, 1])
    image = render(Scene("m", camera, mirrored, normal_map, light), queue=queue).image
    reference = render(Scene("p", camera, plain, np.ascontiguousarray(flipped), light), queue=queue).image
    wrong = render(Scene("i", camera, ignored, normal_map, light), queue=queue).image
    assert np.abs(image - reference).max() < 1e-4
    assert np.abs(wrong - reference).max() > 0.1


def test_tessellated_torus_matches_the_exact_torus_away_from_silhouettes(queue):
    size = (96, 72)
    camera = torus_camera(size)
    segments, epsilon = torus_segments_for_camera(camera, 6, 2)
    mesh = torus_mesh(segments)
    check = verify_torus_tessellation(mesh, camera, queue=queue)
    assert check.max_pixels <= 0.5 and check.off_silhouette == 0
    normal_map = _smooth_map()
    exact = render(torus_scene(size=size, segments="exact", normal_map=normal_map), queue=queue)
    tessellated = render(torus_scene(size=size, segments=segments, normal_map=normal_map), queue=queue)
    inside = exact.coverage == 1
    for axis in (0, 1):  # one pixel away from the silhouette
        inside &= np.roll(inside, 1, axis) & np.roll(inside, -1, axis)
    difference = np.abs(exact.image - tessellated.image).max(-1)[inside]
    # Interpolated vertex normals lag the true normal by up to the chord angle ≈ 2·acos(1 − ε/r).
    assert difference.max() < 0.06 and difference.mean() < 0.01
    coarse = render(torus_scene(size=size, segments=(12, 6), normal_map=normal_map), queue=queue)
    assert np.abs(exact.image - coarse.image).max(-1)[inside].mean() > 2 * difference.mean()


@pytest.mark.stability
def test_exact_torus_cast_near_and_at_grazing_hits():
    """Rays straight down at ρ = M + N − δ meet the tube nearly (δ → 0: exactly) tangentially,
    where the quartic is ill-conditioned: the sphere tracer + Newton land within 1e-6 of the closed
    form t = 10 − √(N² − (ρ − M)²) for δ ≥ 1e-6, and within √(2·N·1e-7·(M + N)) ≈ 2e-3 at an exact
    tangency (the trace stops 1e-7·(M + N) from the surface); δ < 0 misses. Rays skimming the
    tube's top (z = N − 1e-6, horizontal) creep along the surface for more than MAX_STEPS steps:
    they come back as misses (−1) or near the true entry, never NaN."""
    major, minor = 6.0, 2.0
    for rho in (8 - 1e-3, 8 - 1e-6, 4 + 1e-3, 4 + 1e-6):
        t = cast_torus([[rho, 0, 10]], [[0, 0, -1]], major=major, minor=minor)
        np.testing.assert_allclose(t, 10 - math.sqrt(minor**2 - (rho - major) ** 2), atol=1e-6)
    bound = math.sqrt(2 * minor * 1e-7 * (major + minor))
    for rho in (8.0, 4.0):  # exact tangency: a double root
        t = cast_torus([[rho, 0, 10]], [[0, 0, -1]], major=major, minor=minor)
        assert abs(t[0] - 10) <= bound
    assert (cast_torus([[8 + 1e-6, 0, 10], [4 - 1e-6, 0, 10]], [[0, 0, -1]] * 2, major=major, minor=minor) == -1).all()
    depth = np.float64([1e-6, 1e-4])
    skimming = cast_torus(
        np.stack([np.full(2, -20.0), np.full(2, 6.0), minor - depth], -1), [[1, 0, 0]] * 2, major=major, minor=minor
    )
    assert np.isfinite(skimming).all()
    half_chord = np.sqrt(2 * major * np.sqrt(2 * minor * depth))  # where the ray is inside the tube
    # (a trace that does stop there stops up to ≈ 0.03 early: within 1e-7·(M + N) of a skimmed surface)
    assert ((skimming == -1) | (np.abs(skimming - (20 - half_chord)) < 0.05)).all()


@pytest.mark.stability
@pytest.mark.parametrize("segments", ["exact", (32, 16)])
def test_no_nan_for_lights_behind_grazing_or_inside_the_torus(queue, segments):
    lights = [
        Light((6, 0, 0)),
        Light((0, 0, 0)),
        Light((0, 0, -15)),
        Light((1, 0, 0), directional=True),
        Light((0, 0, -1), directional=True),
        Light((8, 0, 0)),
    ]  # inside the tube, hole, below, side, on it
    for light in lights:
        scene = torus_scene(size=(24, 20), segments=segments, normal_map=_brick(32), light=light)
        result = render(scene, shadows=True, queue=queue)
        assert np.isfinite(result.image).all()
        assert result.image.min() >= 0
    # A light inside the tube lights nothing: every visible point faces away from it (or is shadowed).
    inside = render(torus_scene(size=(24, 20), segments=segments, light=Light((6, 0, 0))), shadows=True, queue=queue)
    hit = inside.coverage == 1
    np.testing.assert_allclose(inside.image[hit], 0.1, atol=1e-6)
    # The wall with the light exactly behind it keeps only the ambient term.
    behind = render(wall_scene(size=(16, 16), light=Light((0, 0, -1), directional=True)), queue=queue)
    np.testing.assert_allclose(behind.image[behind.coverage == 1], 0.1, atol=1e-7)


def test_supersampling_is_a_box_filter_of_the_fine_grid(queue):
    scene = torus_scene(size=(20, 15), segments=(24, 12))
    fine = render(scene.replace(camera=torus_camera((60, 45))), queue=queue).image
    super_ = render(scene, supersample=3, queue=queue).image
    expected = fine.reshape(15, 3, 20, 3, 3).mean(axis=(1, 3))
    assert np.abs(super_ - expected).max() < 1e-5


def test_srgb_encoding():
    values = encode_srgb(np.array([0.0, 0.0031308, 0.5, 1.0, 2.0, -1.0, np.nan]))
    expected = [0, round(0.0031308 * 12.92 * 255), round((1.055 * 0.5 ** (1 / 2.4) - 0.055) * 255), 255, 255, 0, 0]
    assert values.dtype == np.uint8 and values.tolist() == expected


def test_render_cli_writes_tagged_srgb_png_and_linear_exr(tmp_path, capsys):
    from normaltools.io import read_image

    png = tmp_path / "torus.png"
    assert main(["render", "torus", str(png), "--size", "40", "30", "-q"]) == 0
    import OpenImageIO as oiio

    spec = oiio.ImageInput.open(str(png)).spec()
    assert "srgb" in spec.get_string_attribute("oiio:ColorSpace").lower()
    picture = read_image(png)
    assert picture.shape == (30, 40, 3) and picture.dtype == np.uint8
    exr = tmp_path / "torus.exr"
    assert main(["render", "torus", str(exr), "--size", "40", "30", "-q"]) == 0
    linear = read_image(exr)
    assert linear.dtype == np.float32
    np.testing.assert_array_equal(encode_srgb(linear), picture)
    # auto segments are reported and checked
    assert main(["render", "torus", str(tmp_path / "t2.png"), "--size", "40", "30"]) == 0
    out = capsys.readouterr().out
    assert "segments auto" in out and "0 pixels differ away from the silhouette" in out


@pytest.mark.parametrize("scene", ["wall", "two-planes", "mirrored", "bump-vs-displaced"])
def test_render_cli_scenes(tmp_path, scene):
    out = tmp_path / "out.png"
    extra = ["--segments", "48", "16"] if scene == "bump-vs-displaced" else []
    assert main(["render", scene, str(out), "--size", "24", "20", "--shadows", "-q", *extra]) == 0
    from normaltools.io import read_image

    width = 24 if scene == "wall" else 48
    assert read_image(out).shape == (20, width, 3)


def test_render_cli_mesh_file_and_errors(tmp_path, capsys):
    from normaltools.io import write_mesh
    from normaltools.torus import tessellate_torus

    mesh_path = tmp_path / "t.obj"
    write_mesh(mesh_path, tessellate_torus(1, 0.3, segments=(16, 8)))
    out = tmp_path / "mesh.png"
    assert main(["render", str(mesh_path), str(out), "--size", "20", "16", "-q"]) == 0
    assert main(["render", str(mesh_path), str(out), "--size", "20", "16", "-q"]) == 2  # exists
    assert "--overwrite" in capsys.readouterr().err
    assert main(["render", str(mesh_path), str(out), "--size", "20", "16", "-q", "--overwrite"]) == 0
    assert main(["render", "nothing", str(tmp_path / "x.png")]) == 2
    assert main(["render", "torus", str(tmp_path / "x.jpg")]) == 2
    assert main(["render", "torus", str(tmp_path / "x.png"), "--height", "h.png"]) == 2
    assert main(["render", "torus", str(tmp_path / "x.png"), "--segments", "3"]) == 2
    assert main(["render", "torus", str(tmp_path / "x.png"), "--normal-map", str(tmp_path / "missing.png")]) == 1
    assert not (tmp_path / "x.png").exists()


def test_preview_cli(tmp_path, capsys):
    from normaltools.codec import encode_normals
    from normaltools.io import read_image, write_image

    source = tmp_path / "brick_normal.png"
    write_image(source, encode_normals(_brick(32), bits=8, backend="numpy"))
    assert main(["preview", str(source), "--size", "32", "-q"]) == 0
    picture = read_image(tmp_path / "brick_normal_preview.png")
    assert picture.shape[0] == 3 * 32 and picture.shape[1] > 2 * 32
    left, right = picture[:, :32].astype(int), picture[:, -32:].astype(int)
    assert np.abs(left - right).mean() > 1  # the two readings differ
    height = tmp_path / "bricks.png"
    write_image(height, (brick_height(32) * 65535).astype(np.uint16))
    assert (
        main(
            [
                "preview",
                str(height),
                str(tmp_path / "orbit.png"),
                "--size",
                "16",
                "--light-orbit",
                "3",
                "--y",
                "opengl",
                "-q",
            ]
        )
        == 0
    )
    frames = sorted(p.name for p in tmp_path.glob("orbit_*.png"))
    assert frames == ["orbit_0000.png", "orbit_0001.png", "orbit_0002.png"]
    assert main(["preview", str(tmp_path / "missing.png")]) == 1


def test_installed_script_renders(tmp_path):
    script = shutil.which("normaltools", path=os.path.dirname(sys.executable))
    assert script is not None, "the normaltools script is not installed beside this Python"
    out = tmp_path / "wall.png"
    result = subprocess.run(
        [script, "render", "wall", str(out), "--size", "16", "16"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert out.is_file()


def test_trilinear_filtering_removes_the_aliasing_of_a_distant_map(queue, rng):
    # A fine random map of small tilts on a wall seen from far: each pixel covers many texels.
    # With diffuse light only and small tilts, shading is nearly linear in n, so averaging normals
    # (the mip chain) approximates averaging colours (the 8×8 supersampled bilinear reference);
    # the trilinear render is far closer to that reference than the plain bilinear one.
    normal_map = rng.normal(size=(256, 256, 3)).astype(np.float32)
    normal_map[..., 2] = 4.0
    normal_map /= np.linalg.norm(normal_map, axis=-1, keepdims=True)
    scene = wall_scene(
        size=(32, 32), normal_map=normal_map, light=Light((0.5, 0.5, 1.5)), material=Material(specular=0.0)
    )
    reference_image = render(scene, supersample=8, texture_filter="bilinear", queue=queue).image
    bilinear = render(scene, texture_filter="bilinear", queue=queue).image
    trilinear = render(scene, queue=queue).image
    inside = slice(4, -4)
    error_bilinear = np.abs(bilinear - reference_image)[inside, inside].mean()
    error_trilinear = np.abs(trilinear - reference_image)[inside, inside].mean()
    assert error_trilinear < 0.5 * error_bilinear


def test_mip_level_is_the_log_of_the_texel_footprint():
    from normaltools.render import mip_lod

    # A 2 × 2 wall carrying a 256² map (128 texels per unit) seen head-on from 2.6 with fov 45° on
    # 32 rows: one pixel spans 2·2.6·tan(22.5°)/32 units at the centre, i.e. ≈ 8.6 texels.
    size = 32
    camera = Camera((0, 0, 2.6), (0, 0, 0), (0, 1, 0), 45, size, size)
    _, directions = camera.rays()
    t = 2.6 / -directions[..., 0, 2].astype(np.float64)
    points = camera.eye + t[..., None] * directions[..., 0, :]
    uv = (points[..., :2] + 1) / 2
    hit = (np.abs(points[..., :2]) <= 1).all(-1)
    lod = mip_lod(uv, hit, (256, 256, 3))
    expected = math.log2(2 * 2.6 * math.tan(math.radians(22.5)) / size * 128)
    assert abs(lod[size // 2, size // 2] - expected) < 0.02
    # A uv seam (a jump by a whole repeat) on one side does not count.
    jumped = uv.copy()
    jumped[:, size // 2 :, 0] += 6
    assert abs(mip_lod(jumped, hit, (256, 256, 3))[size // 2, size // 2] - expected) < 0.02


@pytest.mark.parametrize(
    "size, supersample, texture_filter, lighting, mapped",
    [
        ((41, 29), 1, "trilinear", "world", True),
        ((20, 15), 3, "trilinear", "tangent", True),
        ((33, 17), 2, "bilinear", "world", True),
        ((16, 9), 1, "trilinear", "world", False),
    ],
)
def test_device_resident_frame_equals_the_step_by_step_render(
    queue, size, supersample, texture_filter, lighting, mapped
):
    """The frame chained on the device (rays made in the cast kernel, no host round trips) gives the
    image of the step-by-step path (host arrays between the stages) and the reference's coverage."""
    scene = torus_scene(size=size, segments=(24, 12), normal_map=_brick() if mapped else None)
    options = dict(supersample=supersample, texture_filter=texture_filter, lighting=lighting)
    resident = render(scene, **options, queue=queue)
    steps = render(scene, **options, resident=False, queue=queue)
    reference = render(scene, **options, backend="numpy")
    assert "frame" in scene._cache and resident.image.shape == (size[1], size[0], 3)
    assert np.abs(resident.image - steps.image).max() < 1e-5
    assert np.array_equal(resident.coverage, steps.coverage)
    assert np.array_equal(resident.coverage, reference.coverage)
    assert np.abs(resident.image - reference.image).max() < 1e-3


def test_device_frame_buffers_are_reused_and_follow_scene_changes(queue):
    scene = torus_scene(size=(24, 18), segments=(24, 12), normal_map=_brick())
    first = render(scene, queue=queue)
    buffers = scene._cache["frame"][queue.context]
    moved = scene.replace(light=Light(position=(-10, -5, 8)))
    second = render(moved, queue=queue)
    assert moved._cache["frame"][queue.context] is buffers  # the same device buffers, the next frame
    assert np.abs(second.image - first.image).max() > 0.05  # the light really moved
    fresh = torus_scene(size=(24, 18), segments=(24, 12), normal_map=_brick(), light=Light(position=(-10, -5, 8)))
    assert np.array_equal(second.image, render(fresh, queue=queue).image)
    # another frame size, another map, another surface: never a stale buffer
    for changed in (
        moved.replace(camera=torus_camera((13, 11))),
        moved.replace(normal_map=_brick(32)[::-1].copy()),
        moved.replace(surface=torus_scene(size=(24, 18), segments=(30, 10)).surface),
    ):
        expected = render(changed, resident=False, queue=queue)
        got = render(changed, queue=queue)
        assert np.abs(got.image - expected.image).max() < 1e-5
        assert np.array_equal(got.coverage, expected.coverage)


def test_preview_light_orbit_as_animated_png(tmp_path, capsys):
    from PIL import Image, ImageSequence

    from normaltools.codec import encode_normals
    from normaltools.io import read_image, write_image

    source = tmp_path / "brick_normal.png"
    write_image(source, encode_normals(_brick(32), bits=8, backend="numpy"))
    common = ["--size", "16", "--light-orbit", "4", "--y", "opengl", "-q"]
    assert main(["preview", str(source), str(tmp_path / "orbit.png"), *common]) == 0  # numbered frames
    out = tmp_path / "anim.png"
    assert main(["preview", str(source), str(out), *common, "--apng", "--frame-ms", "50"]) == 0
    assert not list(tmp_path.glob("anim_*.png"))  # one file, no numbered frames
    with Image.open(out) as image:
        assert image.format == "PNG" and getattr(image, "is_animated", False) and image.n_frames == 4
        assert image.info.get("loop") == 0
        frames = []
        for frame in ImageSequence.Iterator(image):
            assert frame.info.get("duration") == 50
            frames.append(np.asarray(frame.convert("RGB")))
    assert all(f.shape == (3 * 16, 16, 3) for f in frames)
    for k, frame in enumerate(frames):  # each frame is the numbered still of the same light
        assert np.array_equal(frame, read_image(tmp_path / f"orbit_{k:04d}.png")[..., :3])
    assert all(np.abs(frames[k].astype(int) - frames[k + 1]).mean() > 1 for k in range(3))  # the light moves
    # the --overwrite policy: a named OUT is kept without it, replaced with it
    before = out.read_bytes()
    assert main(["preview", str(source), str(out), *common, "--apng"]) == 2
    assert out.read_bytes() == before
    assert (
        main(["preview", str(source), str(out), "--size", "16", "--light-orbit", "2", "--apng", "--overwrite", "-q"])
        == 0
    )
    with Image.open(out) as image:
        assert image.n_frames == 2 and image.size == (16 + 2 + 16, 3 * 16)  # both readings, a 2-pixel gap
    assert main(["preview", str(source), str(tmp_path / "still.png"), "--apng", "-q"]) == 2  # no orbit to animate
    assert not (tmp_path / "still.png").exists()


# --- build_scene: what `render SCENE` draws, from the library ------------------------------------


@pytest.mark.parametrize(
    "name,count", [("wall", 1), ("two-planes", 2), ("torus", 1), ("bump-vs-displaced", 2), ("mirrored", 2)]
)
def test_build_scene_gives_the_scenes_of_each_name_with_the_camera_and_light_asked(name, count):
    from normaltools.render import build_scene

    segments = (24, 8) if name in ("torus", "bump-vs-displaced") else "auto"
    built = build_scene(
        name,
        size=(40, 30),
        eye=(1.0, 2.0, 9.0),
        fov=33.0,
        light=(0.0, 0.0, 1.0),
        directional=True,
        segments=segments,
        backend="numpy",
    )
    assert len(built.scenes) == count and built.folded_vertices is None and built.tessellation is None
    for scene in built.scenes:
        assert tuple(scene.camera.eye) == (1.0, 2.0, 9.0) and scene.camera.fov == 33.0
        assert (scene.camera.width, scene.camera.height) == (40, 30)
        assert scene.light.directional and tuple(scene.light.position) == (0.0, 0.0, 1.0)


def test_build_scene_displaces_the_torus_and_reports_its_automatic_tessellation():
    from normaltools.render import TORUS, build_scene

    flat = np.zeros((8, 8), np.float32)
    built = build_scene("torus", size=(48, 32), height=flat + 0.5, displace=0.2, backend="numpy")
    (scene,) = built.scenes
    assert built.folded_vertices == 0
    chosen, epsilon, fine, check = built.tessellation
    assert scene.surface.vertex_count == (chosen[0] + 1) * (chosen[1] + 1)
    # a constant height moves every vertex 0.1 along its normal: the tube radius grows by 0.1
    x, y, z = np.asarray(scene.surface.positions, np.float64).T
    tube = np.hypot(np.hypot(x, y) - TORUS["major"], z)
    assert np.abs(tube - (TORUS["minor"] + 0.1)).max() < 1e-5
    assert epsilon > 0 and fine[0] * fine[1] > chosen[0] * chosen[1] and check.off_silhouette == 0


def test_build_scene_refuses_what_it_cannot_draw(tmp_path):
    from normaltools.errors import UsageError
    from normaltools.render import build_scene

    flat = np.zeros((4, 4), np.float32)
    for kwargs, words in [
        ({"name": "cube"}, "unknown scene"),
        ({"name": "torus", "height": flat}, "go together"),
        ({"name": "wall", "height": flat, "displace": 0.1}, "apply to the torus"),
        ({"name": "torus", "height": flat, "displace": 0.1, "segments": "exact"}, "undisplaced"),
    ]:
        with pytest.raises(UsageError, match=words):
            build_scene(**kwargs, size=(8, 8), backend="numpy")


def test_the_command_draws_build_scenes_scenes(tmp_path):
    from normaltools.io import read_image
    from normaltools.render import build_scene, render, side_by_side

    out = tmp_path / "planes.exr"
    assert (
        main(
            [
                "render",
                "two-planes",
                str(out),
                "--size",
                "32",
                "24",
                "--light",
                "1",
                "2",
                "3",
                "-q",
                "--backend",
                "numpy",
            ]
        )
        == 0
    )
    built = build_scene("two-planes", size=(32, 24), light=(1.0, 2.0, 3.0), backend="numpy")
    expected = side_by_side([render(scene, backend="numpy").image for scene in built.scenes])
    np.testing.assert_array_equal(read_image(out)[:, :, :3], np.asarray(expected, np.float32))
