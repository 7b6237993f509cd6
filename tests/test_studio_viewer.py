"""The studio's lit 3D view in a real browser (chromium, SwiftShader WebGL 2) against
``normaltools render``: for the wall, the torus with MikkTSpace tangents and mesh files (one
with MikkTSpace tangents computed, one with its own tangents whose sign w changes within
triangles), the canvas's pixels equal ``encode_srgb(render(...).image)`` within 2/255 away from
silhouettes (pixels whose 3 × 3 neighbourhood is partly covered in render's ``coverage`` are
left out), with the brick map and a map made from a seeded height field, two light positions,
and the DirectX convention (= render with the map's green flipped); the API's packs and
refusals; no console errors. One browser and one studio for the module.
"""

from __future__ import annotations

import base64
import json
import math
import os
import urllib.error
import urllib.request

import numpy as np
import pytest
from studio_browser import browser, studio_page

from normaltools.codec import decode_normals, encode_normals
from normaltools.frames import Mesh, with_missing_normals
from normaltools.height import height_to_normal
from normaltools.io import read_image, read_mesh, write_image, write_mesh
from normaltools.mikktspace import mikktspace_mesh
from normaltools.render import build_scene, encode_srgb, mesh_scene, render, uv_sphere
from normaltools.shading import Light, Material
from normaltools.studio import Studio
from normaltools.studio.scene_api import unpack_arrays

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

#: Picture size: small (SwiftShader and the ray caster share two cores), not square, odd height.
W, H = 160, 117
#: The agreement asked for, in 8-bit sRGB steps.
TOLERANCE = 2


def _patch(n=14, *, tangents=False) -> Mesh:
    """A curved, displaced patch z = f(x, y) over [−1, 1]² with uv = ((x + 1)/2, (y + 1)/2)·(2, 1.5);
    with ``tangents``: T the normalized ∂P/∂x and w = ±1 in a checkerboard of the vertices, every
    triangle turned (same winding) to start at a vertex of w = −1: w changes within each
    triangle, and the first corner's is −1 everywhere (a mirrored frame, the shading continuous)."""
    ys, xs = np.mgrid[0:n, 0:n] / (n - 1) * 2 - 1
    zs = 0.35 * np.sin(1.7 * xs) * np.cos(1.3 * ys) - 0.25 * xs * xs
    positions = np.stack([xs, ys, zs], -1).reshape(-1, 3)
    uv = np.stack([(xs + 1) / 2 * 2.0, (ys + 1) / 2 * 1.5], -1).reshape(-1, 2)
    j, i = np.mgrid[0 : n - 1, 0 : n - 1]
    v = (j * n + i).reshape(-1)
    indices = np.concatenate([np.stack([v, v + 1, v + n + 1], 1), np.stack([v, v + n + 1, v + n], 1)])
    mesh = Mesh(positions=positions.astype(np.float32), indices=indices.astype(np.int32), uv=uv.astype(np.float32))
    if tangents:
        dzdx = 0.35 * 1.7 * np.cos(1.7 * xs) * np.cos(1.3 * ys) - 0.5 * xs
        tangent = np.stack([np.ones_like(xs), np.zeros_like(xs), dzdx], -1).reshape(-1, 3)
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
        even = (np.mgrid[0:n, 0:n].sum(axis=0) % 2 == 0).reshape(-1)
        w = np.where(even, -1.0, 1.0)[:, None]
        first = np.argmax(even[indices], axis=1)  # each triangle has both parities
        turned = np.stack([np.roll(corners, -k) for corners, k in zip(indices, first)])
        mesh = mesh.replace(
            indices=turned.astype(np.int32), tangents=np.concatenate([tangent, w], 1).astype(np.float32)
        )
    return mesh


def _seeded_height(shape=(48, 72), seed=21) -> np.ndarray:
    """A smooth, tileable random height field (low frequencies of seeded noise)."""
    rng = np.random.default_rng(seed)
    spectrum = np.fft.fft2(rng.standard_normal(shape))
    fy, fx = np.meshgrid(np.fft.fftfreq(shape[0]), np.fft.fftfreq(shape[1]), indexing="ij")
    spectrum *= np.exp(-(fx * fx + fy * fy) / (2 * 0.06**2))
    field = np.real(np.fft.ifft2(spectrum))
    return ((field - field.min()) / np.ptp(field)).astype(np.float32)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    folder = tmp_path_factory.mktemp("viewer")
    normals = height_to_normal(_seeded_height(), strength=6.0, filter="sobel3", border="wrap")
    map_path = folder / "seeded_normal.png"
    write_image(map_path, encode_normals(normals, bits=8))
    obj_path = folder / "patch.obj"
    write_mesh(obj_path, _patch())
    glb_path = folder / "patch_tangents.glb"
    write_mesh(glb_path, with_missing_normals(_patch(tangents=True), "smooth"))
    ball_path = folder / "ball.glb"
    write_mesh(ball_path, uv_sphere((10, 6), uv_scale=(3.0, 1.0)))
    with Studio([map_path, obj_path, glb_path, ball_path]).start() as studio, browser() as launched:
        with studio_page(studio, launched, width=W + 40, height=H + 40) as page:
            errors: list[tuple[str, str]] = []  # (text, the resource it names), from here on

            def console(message):
                if message.type == "error":
                    errors.append((message.text, message.location.get("url", "")))

            page.on("console", console)
            page.on("pageerror", lambda error: errors.append((f"uncaught: {error}", "")))
            page.evaluate(
                """async ([width, height]) => {
                  const canvas = document.createElement("canvas");
                  canvas.width = width;
                  canvas.height = height;
                  // above the page's own full-height layout, where the mouse tests drag it
                  canvas.style.cssText = "position: fixed; left: 0; top: 0; z-index: 10";
                  document.body.appendChild(canvas);
                  const { Viewer } = await import("/static/viewer.js");
                  window.testViewer = new Viewer(canvas);
                }""",
                [W, H],
            )
            ids = {document.name: document.id for document in studio.documents.values()}
            yield {
                "studio": studio,
                "page": page,
                "errors": errors,
                "map_id": ids["seeded_normal.png"],
                "map_path": map_path,
                "obj_id": ids["patch.obj"],
                "obj_path": obj_path,
                "glb_id": ids["patch_tangents.glb"],
                "glb_path": glb_path,
                "ball_id": ids["ball.glb"],
                "ball_path": ball_path,
            }


def _view(
    page, *, scene, tangents="analytic", map_id="brick", light=None, convention="opengl", material=None
) -> np.ndarray:
    """The viewer's canvas (H, W, 3) uint8 after loading ``scene`` with ``map_id``."""
    encoded = page.evaluate(
        """async ([scene, tangents, mapId, light, convention, material]) => {
          const viewer = window.testViewer;
          await viewer.load({ scene, tangents, normalMapId: mapId });
          if (light) viewer.setLight({ position: light });
          if (material) viewer.setMaterial(material);
          viewer.setConvention(convention);
          return viewer.pixelsBase64();
        }""",
        [scene, tangents, map_id, light, convention, material],
    )
    pixels = np.frombuffer(base64.b64decode(encoded), np.uint8)
    return pixels.reshape(H, W, 4)[..., :3]


def _interior(coverage) -> np.ndarray:
    """Pixels whose 3 × 3 neighbourhood (edges repeated) is wholly covered or wholly empty."""
    padded = np.pad(coverage, 1, mode="edge")
    windows = np.stack([padded[dy : dy + H, dx : dx + W] for dy in range(3) for dx in range(3)])
    return np.all(windows == 1, axis=0) | np.all(windows == 0, axis=0)


def _compare(got, scene, *, normal_map, least=0.2):
    result = render(scene.replace(normal_map=normal_map))
    want = encode_srgb(result.image)
    interior = _interior(result.coverage)
    difference = np.abs(got.astype(np.int16) - want.astype(np.int16)).max(axis=2)
    covered = result.coverage == 1
    assert (covered & interior).sum() > least * W * H, "the scene hardly shows: a wrong camera?"
    assert np.array_equal(got[~covered & interior], want[~covered & interior]), "the background is not black"
    worst = int(difference[interior].max())
    if os.environ.get("NORMALTOOLS_VIEWER_REPORT"):  # the figures docs/studio.md quotes (pytest -s)
        print(
            f"\n{scene.name}: at most {worst}/255 over {int(interior.sum())} pixels, {int((difference[interior] > 1).sum())} above 1/255"
        )
    assert worst <= TOLERANCE, (
        f"{scene.name}: {int((difference[interior] > TOLERANCE).sum())} pixels away from silhouettes differ "
        f"from render by more than {TOLERANCE}/255 (at most {worst}/255)"
    )
    return worst


def _file_map(path) -> np.ndarray:
    """The map as ``normaltools render --normal-map`` reads it (cli/render.py)."""
    return decode_normals(read_image(path)[:, :, :3])


def _brick():
    from normaltools.render import brick_normal_map

    return brick_normal_map()


def _flip_green(normals) -> np.ndarray:
    return (np.asarray(normals, np.float32) * np.array([1, -1, 1], np.float32)).astype(np.float32)


SECOND_LIGHT = {"wall": (-1.1, 0.4, 0.9), "torus": (-12.0, -6.0, 9.0)}


@pytest.mark.parametrize(
    "name, tangents",
    [("wall", "analytic"), ("torus", "mikktspace"), ("torus", "lengyel"), ("torus", "analytic")],
)
def test_view_equals_render_for_the_sample_scenes(session, name, tangents):
    page = session["page"]
    seeded = _file_map(session["map_path"])
    for map_id, normal_map, light in (("brick", _brick(), None), (session["map_id"], seeded, SECOND_LIGHT[name])):
        got = _view(page, scene=name, tangents=tangents, map_id=map_id, light=light)
        scene = build_scene(name, size=(W, H), tangents=tangents, light=light).scenes[0]
        _compare(got, scene, normal_map=normal_map)


def test_view_equals_render_for_the_preview_plane_and_sphere(session):
    """preview_scenes' plane and sphere (the sphere's poles and uv seam in view), under the page's camera size."""
    from normaltools.raycast import Camera
    from normaltools.render import preview_scenes

    page = session["page"]
    for index, name in ((0, "plane"), (1, "sphere")):
        scene = preview_scenes(None, size=max(W, H))[index]
        camera = scene.camera
        scene = scene.replace(camera=Camera(camera.eye, camera.target, camera.up, camera.fov, W, H))
        got = _view(page, scene=name, map_id=session["map_id"])
        _compare(got, scene, normal_map=_file_map(session["map_path"]))


def test_tiling_is_the_uv_scaled(session):
    """setTiling(a, b) and the scene route's uv_scale both draw render's scene with uv·(a, b)."""
    page = session["page"]
    scene = build_scene("torus", size=(W, H), tangents="mikktspace").scenes[0]
    tiled = scene.replace(surface=scene.surface.replace(uv=scene.surface.uv * np.array([0.5, 1.5], np.float32)))
    encoded = page.evaluate(
        """async () => {
          const viewer = window.testViewer;
          await viewer.load({ scene: "torus", tangents: "mikktspace", normalMapId: "brick" });
          viewer.setConvention("opengl");
          viewer.setTiling(0.5, 1.5);
          const pixels = viewer.pixelsBase64();
          viewer.setTiling(1, 1);
          return pixels;
        }"""
    )
    got = np.frombuffer(base64.b64decode(encoded), np.uint8).reshape(H, W, 4)[..., :3]
    _compare(got, tiled, normal_map=_brick())
    encoded = page.evaluate(
        """async () => {
          const viewer = window.testViewer;
          await viewer.load({ scene: "torus", tangents: "mikktspace", normalMapId: "brick", uvScale: [0.5, 1.5] });
          return viewer.pixelsBase64();
        }"""
    )
    got = np.frombuffer(base64.b64decode(encoded), np.uint8).reshape(H, W, 4)[..., :3]
    _compare(got, tiled, normal_map=_brick())


def _mesh_file_scene(path, *, light=None):
    """What ``normaltools render FILE`` frames, with MikkTSpace tangents where the file has none."""
    contents = read_mesh(path)
    mesh = with_missing_normals(contents.mesh, contents.missing_normals)
    if mesh.tangents is None:
        mesh = mikktspace_mesh(mesh)[0]
    scene = mesh_scene(mesh, size=(W, H))
    return scene if light is None else scene.replace(light=Light(light))


def test_view_equals_render_for_mesh_files(session):
    page = session["page"]
    got = _view(page, scene=session["obj_id"], map_id="brick")
    _compare(got, _mesh_file_scene(session["obj_path"]), normal_map=_brick())
    # its own tangents, w changing within triangles: w is each triangle's first corner's
    light = (2.0, 3.0, 4.0)
    got = _view(page, scene=session["glb_id"], map_id=session["map_id"], light=list(light))
    _compare(got, _mesh_file_scene(session["glb_path"], light=light), normal_map=_file_map(session["map_path"]))


def test_view_keeps_the_interpolated_frame_unnormalized(session):
    """A coarse sphere with its own smooth normals and tangents (36° between corners): the
    interpolated vN and vT are up to ≈ 5 % short inside the triangles, and the frame is used so."""
    got = _view(session["page"], scene=session["ball_id"], map_id=session["map_id"])
    _compare(got, _mesh_file_scene(session["ball_path"]), normal_map=_file_map(session["map_path"]), least=0.1)


def test_no_specular_where_the_light_is_behind_the_normal(session):
    """A light grazing the wall from behind its plane and a broad highlight (shininess 1): specular
    only where n·l > 0, as render says (n·h > 0 alone would light much of it)."""
    light = [0.0, 2.0, -0.05]
    material = {"shininess": 1.0, "specular": 1.0}
    got = _view(session["page"], scene="wall", map_id="brick", light=light, material=material)
    scene = build_scene("wall", size=(W, H), light=light, material=Material(shininess=1.0, specular=1.0)).scenes[0]
    _compare(got, scene, normal_map=_brick())


def test_view_uv_is_renders_at_the_ray_hits(session):
    """The view's uv (its first pass) is render's at each pixel-centre ray hit (``interpolate_surface``),
    to float precision, on the torus where the triangles are squashed at grazing angles."""
    from normaltools import raycast
    from normaltools.shading import interpolate_surface

    page = session["page"]
    encoded = page.evaluate(
        """async () => {
          const viewer = window.testViewer;
          await viewer.load({ scene: "torus", tangents: "mikktspace", normalMapId: "brick" });
          viewer.setConvention("opengl");
          const values = new Uint8Array(viewer.readUv().buffer);
          let text = "";
          for (let i = 0; i < values.length; i += 0x8000) text += String.fromCharCode.apply(null, values.subarray(i, i + 0x8000));
          return btoa(text);
        }"""
    )
    view = np.frombuffer(base64.b64decode(encoded), np.float32).reshape(H, W, 4)
    scene = build_scene("torus", size=(W, H), tangents="mikktspace").scenes[0]
    origins, directions = scene.camera.rays()
    hits = raycast.cast(scene.bvh(), origins.reshape(-1, 3), directions.reshape(-1, 3))
    surface = interpolate_surface(scene.surface, hits)
    hit = surface.hit.reshape(H, W)
    interior = _interior(hit.astype(np.float32))
    assert np.array_equal((view[..., 2] > 0.5)[interior], hit[interior])
    both = interior & hit
    error = np.abs(view[..., :2] - surface.uv.reshape(H, W, 2))[both].max()
    assert error < 1e-4, f"the view's uv is {error:.3g} off render's"


def test_directx_convention_is_the_map_with_green_flipped(session):
    page = session["page"]
    got = _view(page, scene="torus", tangents="mikktspace", map_id="brick", convention="directx")
    scene = build_scene("torus", size=(W, H), tangents="mikktspace").scenes[0]
    _compare(got, scene, normal_map=_flip_green(_brick()))
    opengl = _view(page, scene="torus", tangents="mikktspace", map_id="brick", convention="opengl")
    assert np.abs(opengl.astype(int) - got.astype(int)).max() > 40, "the DirectX view looks like the OpenGL one"


def test_both_conventions_side_by_side(session):
    """ "both": OpenGL on the left half, DirectX on the right, each a (W/2) × H picture."""
    page = session["page"]
    got = _view(page, scene="wall", map_id=session["map_id"], convention="both")
    half = W // 2
    seeded = _file_map(session["map_path"])
    for picture, normal_map in ((got[:, :half], seeded), (got[:, half : 2 * half], _flip_green(seeded))):
        scene = build_scene("wall", size=(half, H)).scenes[0]
        result = render(scene.replace(normal_map=normal_map))
        want = encode_srgb(result.image)
        padded = np.pad(result.coverage, 1, mode="edge")
        windows = np.stack([padded[dy : dy + H, dx : dx + half] for dy in range(3) for dx in range(3)])
        interior = np.all(windows == 1, axis=0) | np.all(windows == 0, axis=0)
        difference = np.abs(picture.astype(int) - want.astype(int)).max(axis=2)
        assert difference[interior].max() <= TOLERANCE


def _pixels(encoded, size=(W, H)) -> np.ndarray:
    width, height = size
    return np.frombuffer(base64.b64decode(encoded), np.uint8).reshape(height, width, 4)[..., :3]


def test_orbit_zoom_and_light_drag_settle_to_renders_frame(session):
    """Dragging orbits, the wheel zooms, shift-drag moves the light; the frames while they move are
    the interactive ones, and the frame once they stop is render's for the camera and light reached."""
    from normaltools.raycast import Camera

    page = session["page"]
    page.evaluate(
        """async () => {
          const viewer = window.testViewer;
          await viewer.load({ scene: "torus", tangents: "mikktspace", normalMapId: "brick" });
          viewer.setConvention("opengl");
          viewer.draw();
        }"""
    )
    box = page.locator("canvas").last.bounding_box()
    assert box is not None
    x, y = box["x"] + W / 2, box["y"] + H / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + 25, y + 10, steps=3)
    page.mouse.up()
    page.mouse.wheel(0, 120)
    page.keyboard.down("Shift")
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x - 30, y - 5, steps=3)
    page.mouse.up()
    page.keyboard.up("Shift")
    page.wait_for_timeout(400)  # the exact frame follows 150 ms after the last change
    state = page.evaluate(
        """() => {
          const viewer = window.testViewer;
          return { camera: viewer.camera, light: viewer.light.position, pixels: viewer.pixelsBase64({ draw: false }) };
        }"""
    )
    camera = state["camera"]
    start = build_scene("torus", size=(W, H), tangents="mikktspace").scenes[0]
    assert np.linalg.norm(np.subtract(camera["eye"], start.camera.eye)) > 1, "the drag did not orbit"
    assert np.linalg.norm(np.subtract(state["light"], start.light.position)) > 1, "shift-drag did not move the light"
    assert np.linalg.norm(camera["eye"]) != pytest.approx(np.linalg.norm(start.camera.eye)), "the wheel did not zoom"
    moved = start.replace(
        camera=Camera(camera["eye"], camera["target"], camera["up"], camera["fov"], W, H), light=Light(state["light"])
    )
    _compare(_pixels(state["pixels"]), moved, normal_map=_brick())


def test_interactive_frame_is_close_to_the_exact_one(session):
    """The interactive frame (rasterizer interpolation, the texture unit's trilinear filter) at
    full resolution stays near render's; measured, loosely bounded (docs/studio.md quotes it)."""
    page = session["page"]
    encoded = page.evaluate(
        """async () => {
          const viewer = window.testViewer;
          await viewer.load({ scene: "torus", tangents: "mikktspace", normalMapId: "brick" });
          viewer.setConvention("opengl");
          viewer.interactiveScale = 1;
          const pixels = viewer.pixelsBase64({ fast: true });
          viewer.interactiveScale = 0.5;
          viewer.draw();
          return pixels;
        }"""
    )
    scene = build_scene("torus", size=(W, H), tangents="mikktspace").scenes[0]
    result = render(scene.replace(normal_map=_brick()))
    interior = _interior(result.coverage)
    difference = np.abs(_pixels(encoded).astype(int) - encode_srgb(result.image).astype(int)).max(axis=2)[interior]
    if os.environ.get("NORMALTOOLS_VIEWER_REPORT"):
        print("\ninteractive: max", difference.max(), "p99", np.percentile(difference, 99), "mean", difference.mean())
    assert np.percentile(difference, 99) <= 4 and difference.max() <= 32


def test_the_latest_load_wins(session):
    """Two loads in flight (a page's controls moved twice): the later one's scene is drawn, whichever answer comes last."""
    header = session["page"].evaluate(
        """async () => {
          const viewer = window.testViewer;
          const original = window.fetch;
          let calls = 0;
          // the first load's answers arrive last
          window.fetch = async (...args) => {
            const slow = calls++ < 2;
            const response = await original(...args);
            if (slow) await new Promise((resolve) => setTimeout(resolve, 1500));
            return response;
          };
          try {
            const first = viewer.load({ scene: "torus", tangents: "mikktspace", normalMapId: "brick" });
            const second = viewer.load({ scene: "wall", normalMapId: "brick" });
            await Promise.all([first, second]);
          } finally {
            window.fetch = original;
          }
          return viewer.scene.header;
        }"""
    )
    assert header["name"] == "wall"


def _post(studio, path, body):
    request = urllib.request.Request(
        f"http://127.0.0.1:{studio.port}{path}",
        data=json.dumps(body).encode(),
        headers={"X-Studio-Token": studio.token, "Content-Type": "application/json"},
        method="POST",
    )
    return urllib.request.urlopen(request, timeout=30)


def test_scene_pack_holds_renders_mesh(session):
    """The pack's arrays are the scene render draws (the layout of scene_api's notes), 4-byte aligned."""
    studio = session["studio"]
    data = _post(studio, "/api/scene", {"scene": "wall", "width": W, "height": H, "uv_scale": [2, 3]}).read()
    length = int(np.frombuffer(data[:4], "<u4")[0])
    assert length % 4 == 0
    header, arrays = unpack_arrays(data)
    scene = build_scene("wall", size=(W, H)).scenes[0]
    mesh = scene.surface
    assert all((4 + length + entry["offset"]) % 4 == 0 for entry in header["arrays"].values())
    assert np.array_equal(arrays["positions"], mesh.positions)
    assert np.array_equal(arrays["tangents"], mesh.tangents)
    assert np.array_equal(arrays["uv"], mesh.uv * np.array([2, 3], np.float32))
    assert np.array_equal(arrays["indices"], mesh.indices)
    camera = header["camera"]
    assert (tuple(camera["eye"]), camera["fov"], camera["width"], camera["height"]) == (scene.camera.eye, 45.0, W, H)
    assert tuple(header["light"]["position"]) == scene.light.position
    assert header["material"]["shininess"] == 32.0
    assert math.isclose(header["bounds"]["radius"], math.sqrt(2))


def _get(studio, path):
    request = urllib.request.Request(
        f"http://127.0.0.1:{studio.port}{path}", headers={"X-Studio-Token": studio.token}, method="GET"
    )
    return urllib.request.urlopen(request, timeout=30)


def test_normalmap_pack_is_renders_mip_chain(session):
    """GET /api/normalmap: the decoded file (as ``render --normal-map`` reads it) and its box/wrap
    mip chain, level by level, bit for bit; ``brick`` is render's default map's."""
    from normaltools.mips import normal_mip_chain

    studio = session["studio"]
    for identifier, normals in ((session["map_id"], _file_map(session["map_path"])), ("brick", _brick())):
        header, arrays = unpack_arrays(_get(studio, f"/api/normalmap?id={identifier}").read())
        chain = normal_mip_chain(normals, border="wrap", filter="box")
        assert header["levels"] == len(chain) and (header["width"], header["height"]) == normals.shape[1::-1]
        for k, level in enumerate(chain):
            assert np.array_equal(arrays[f"level{k}"], level)
    for path, status in (("/api/normalmap?id=d999", 404), (f"/api/normalmap?id={session['obj_id']}", 400)):
        with pytest.raises(urllib.error.HTTPError) as refused:
            _get(studio, path)
        assert refused.value.code == status
    with pytest.raises(urllib.error.HTTPError) as refused:
        _post(studio, "/api/scene", {"scene": session["map_id"]})
    assert refused.value.code == 400 and "not a mesh" in json.loads(refused.value.read())["error"]


@pytest.mark.parametrize(
    "body, status, words",
    [
        ({"scene": "teapot"}, 404, "no scene or mesh document"),
        ({"scene": "torus", "tangents": "guess"}, 400, "tangents must be one of"),
        ({"scene": "wall", "width": 0}, 400, "width must be a whole number"),
        ({"scene": "wall", "uv_scale": [1, -2]}, 400, "uv_scale must be two positive numbers"),
        ({"scene": "wall", "colour": 1}, 400, "unknown options colour"),
    ],
)
def test_scene_route_refuses_bad_requests(session, body, status, words):
    with pytest.raises(urllib.error.HTTPError) as refused:
        _post(session["studio"], "/api/scene", body)
    assert refused.value.code == status
    assert words in json.loads(refused.value.read())["error"]


def test_no_console_errors(session):
    """Last in the module: nothing the page did raised an error, but for the browser's own request
    for /favicon.ico (the page names no icon) that may fail."""
    favicon = [text for text, url in session["errors"] if url.endswith("/favicon.ico")]
    assert [text for text, url in session["errors"] if not url.endswith("/favicon.ico")] == []
    assert len(favicon) <= 1
    assert len(session["page"].studio_errors) == len(favicon), session["page"].studio_errors


def test_closed_is_said_of_solids_wound_outward_only():
    """``closed_outward``: the torus (every frame: its seams welded by position), a uv sphere and
    a cube are closed and outward; the wall, a cube with a face missing or one triangle turned,
    and a sphere turned inside out are not."""
    from normaltools.studio.scene_api import closed_outward

    for tangents in ("analytic", "lengyel", "mikktspace"):
        torus = build_scene("torus", size=(96, 64), tangents=tangents).scenes[0].surface
        assert closed_outward(torus.positions, torus.indices), tangents
    ball = uv_sphere((10, 6))
    assert closed_outward(ball.positions, ball.indices)
    assert not closed_outward(ball.positions, ball.indices[:, ::-1])
    wall = build_scene("wall", size=(96, 64)).scenes[0].surface
    assert not closed_outward(wall.positions, wall.indices)
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], np.float32)
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    cube = np.array([t for a, b, c, d in faces for t in ((a, b, c), (a, c, d))], np.int64)
    assert closed_outward(corners, cube)
    assert not closed_outward(corners, cube[2:])
    turned = cube.copy()
    turned[0] = turned[0, ::-1]
    assert not closed_outward(corners, turned)


def test_culling_a_closed_meshs_back_faces_changes_no_pixel(session):
    """The interactive and the exact frames of the torus and the sphere (closed, outward) cull
    back faces from outside the bounding sphere: the same pixels as drawing every face, from the
    default camera, from an orbit, and from an eye inside the bounds (where nothing is culled)."""
    page = session["page"]
    for scene in ("torus", "sphere"):
        pictures = page.evaluate(
            """async ([scene]) => {
              const viewer = window.testViewer;
              const header = await viewer.load({ scene, tangents: "mikktspace", normalMapId: "brick" });
              viewer.setConvention("opengl");
              const out = { closed: header.closed };
              const eyes = [viewer.camera.eye.slice()];
              const { centre, radius } = header.bounds;
              eyes.push([centre[0] + 0.3 * radius, centre[1] - 1.7 * radius, centre[2] + 2.1 * radius]);
              eyes.push([centre[0] + 0.2 * radius, centre[1] - 0.5 * radius, centre[2] + 0.6 * radius]);
              for (const [k, eye] of eyes.entries()) {
                viewer.setCamera({ eye });
                const frames = [];
                for (const fast of [true, false]) {
                  viewer.cullClosed = true;
                  const culled = viewer.pixelsBase64({ fast });
                  viewer.cullClosed = false;
                  const every = viewer.pixelsBase64({ fast });
                  viewer.cullClosed = true;
                  frames.push([culled, every, [viewer.canvas.width, viewer.canvas.height]]);
                }
                out[k] = [frames, viewer._eyeOutsideBounds()];
              }
              viewer.draw();
              return out;
            }""",
            [scene],
        )
        assert pictures["closed"] is True, scene
        assert [pictures[str(k)][1] for k in range(3)] == [True, True, False], scene
        for k in range(3):
            for kind, (culled, every, size) in zip(("interactive", "exact"), pictures[str(k)][0]):
                # the interactive frames at half the size (the canvas shrunk), the exact ones whole
                assert size == ([int(W / 2 + 0.5), int(H / 2 + 0.5)] if kind == "interactive" else [W, H]), (scene, kind)
                assert np.array_equal(_pixels(culled, size), _pixels(every, size)), (scene, k, kind)
                assert _pixels(every, size).any(), (scene, k, kind)


def test_interactive_frames_shrink_the_drawing_buffer_not_the_canvas(session):
    """An interactive frame is drawn into the canvas's drawing buffer shrunk to
    ``interactiveScale``; the canvas keeps its place and size on the page and the browser scales
    the frame up to it (a screenshot is W × H and near the exact frame); the exact frame restores
    the full buffer and the canvas's own style; a page that resizes the canvas meanwhile has set
    the new full size."""
    import cv2

    page = session["page"]
    page.evaluate(
        """async () => {
          const viewer = window.testViewer;
          viewer.canvas.id = "viewer-under-test";
          await viewer.load({ scene: "torus", tangents: "mikktspace", normalMapId: "brick" });
          viewer.setConvention("opengl");
          viewer.draw();
        }"""
    )
    box = "() => { const r = window.testViewer.canvas.getBoundingClientRect(); return [r.x, r.y, r.width, r.height]; }"
    buffer = "() => [window.testViewer.canvas.width, window.testViewer.canvas.height, window.testViewer.canvas.style.width]"
    before = page.evaluate(box)
    exact = _pixels(page.evaluate("() => window.testViewer.pixelsBase64({ draw: false })"))
    assert page.evaluate(buffer) == [W, H, ""]
    page.evaluate("() => window.testViewer.draw({ fast: true })")
    assert page.evaluate(buffer) == [int(W / 2 + 0.5), int(H / 2 + 0.5), f"{W}px"]
    assert page.evaluate(box) == before
    shot = cv2.imdecode(np.frombuffer(page.locator("#viewer-under-test").screenshot(), np.uint8), cv2.IMREAD_COLOR)
    assert shot.shape[:2] == (H, W)
    difference = np.abs(shot[..., ::-1].astype(int) - exact.astype(int)).max(axis=2)
    if os.environ.get("NORMALTOOLS_VIEWER_REPORT"):
        print("\nscaled-up interactive frame: p90", np.percentile(difference, 90), "mean", difference.mean())
    # loose: half the pixels, scaled up (measured mean 3.9/255, p90 10/255); a blank or misplaced frame is far off
    assert difference.mean() <= 6 and np.percentile(difference, 90) <= 20
    page.evaluate("() => window.testViewer.draw()")
    assert page.evaluate(buffer) == [W, H, ""]
    assert page.evaluate(box) == before
    # the page resizes the canvas while it is shrunk: the new size is the full one
    resized = page.evaluate(
        """([width, height]) => {
          const viewer = window.testViewer;
          viewer.draw({ fast: true });
          viewer.canvas.width = width;
          viewer.canvas.height = height;
          viewer.draw();
          const size = [viewer.canvas.width, viewer.canvas.height, viewer.canvas.style.width];
          viewer.canvas.width = %d;
          viewer.canvas.height = %d;
          viewer.draw();
          return size;
        }"""
        % (W, H),
        [W - 10, H - 6],
    )
    assert resized == [W - 10, H - 6, ""]
    assert page.evaluate(buffer) == [W, H, ""]
