"""The studio's page in a real browser (chromium through Playwright, tests/studio_browser.py):
height maps named on the command line and uploaded through the file input, the strength slider
and the other height → normal options (the 2D view's pixels, read back from its canvas, equal
the library's ``height_to_normal_map`` of the same settings), a normal map dropped on the page
and integrated back to height (as ``normaltools normal2height`` writes it), an API error in the
status line, and a BC5 DDS with mips exported and downloaded from the page (equal to what ``normaltools
convert`` writes of that map). No test may leave a console error or an uncaught exception.

One browser for the module; each test has its own studio and page.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter
from studio_browser import browser, studio_page

import normaltools as nt
from normaltools.studio import Studio
from normaltools.studio.browser import canvas_texels
from normaltools.studio.server import ROUTES, static_files


@pytest.fixture(scope="module")
def launched():
    with browser() as running:
        yield running


@pytest.fixture(scope="module")
def height_file(tmp_path_factory):
    """A smooth 16-bit height map, odd and not square (37 × 52), with slopes in every direction."""
    rng = np.random.default_rng(21)
    heights = gaussian_filter(rng.random((37, 52)), 2.0, mode="wrap")
    heights = (heights - heights.min()) / np.ptp(heights)
    return nt.write_image(
        tmp_path_factory.mktemp("studio-page") / "bumps.png", np.round(heights * 65535).astype(np.uint16)
    )


def console_errors(page) -> list[str]:
    """The page's console errors and uncaught exceptions, less the one a missing viewer.js
    causes while the 3D view is not in the package (the page guards its import)."""
    missing_viewer = "viewer.js" not in static_files()
    return [
        error
        for error in page.studio_errors
        if not (missing_viewer and error.startswith("Failed to load resource") and "/static/viewer.js" in error)
    ]


def open_page(studio, launched):
    context = studio_page(studio, launched)
    page = context.__enter__()
    page.wait_for_selector("body[data-ready=true]")
    return context, page


def wait_for_moves(page, count: int):
    """Until ``count`` moves in all are on screen (each is timed once its map is drawn)."""
    page.wait_for_function("(n) => window.studioTimings.length >= n", arg=count, timeout=20_000)


def library_map(path, **options) -> np.ndarray:
    return nt.height_to_normal_map(nt.read_image(path), alpha=True, bits=8, **options)


def status(page) -> tuple[str, str | None]:
    line = page.locator("#status")
    return line.inner_text(), line.get_attribute("data-kind")


def test_named_height_map_follows_the_slider_and_every_option(launched, height_file):
    with Studio([height_file]).start() as studio:
        context, page = open_page(studio, launched)
        try:
            wait_for_moves(page, 1)  # the map of the default settings, drawn on opening
            np.testing.assert_array_equal(canvas_texels(page), library_map(height_file))
            page.fill("#strength", "2.5")  # sets the range input and dispatches `input`
            wait_for_moves(page, 2)
            moved = canvas_texels(page)
            assert not np.array_equal(moved, library_map(height_file))
            np.testing.assert_array_equal(moved, library_map(height_file, strength=2.5))
            # every other option, each a `change`, then the slider again
            page.select_option("#filter", "scharr")
            page.select_option("#border", "clamp")
            page.select_option("#y", "directx")
            page.select_option("#channel", "r")
            page.check("#invert_height")
            page.fill("#strength", "17")
            wait_for_moves(page, 8)
            expected = library_map(
                height_file,
                strength=17.0,
                filter="scharr",
                border="clamp",
                y="directx",
                channel="r",
                invert_height=True,
            )
            np.testing.assert_array_equal(canvas_texels(page), expected)
            assert page.evaluate("() => document.getElementById('map2d').dataset.document")
            assert console_errors(page) == []
        finally:
            context.__exit__(None, None, None)


def test_many_quick_moves_end_on_the_last_settings(launched, height_file):
    """Moves made while a request is in flight keep only the latest settings: the map on screen
    at the end is the last move's, and no move is left untimed."""
    with Studio([height_file]).start() as studio:
        context, page = open_page(studio, launched)
        try:
            wait_for_moves(page, 1)
            page.evaluate(
                """() => {
                    const slider = document.getElementById("strength");
                    for (const value of [1, 2, 3, 4, 5, 6, 7, 0.5]) {
                        slider.value = String(value);
                        slider.dispatchEvent(new Event("input", { bubbles: true }));
                    }
                }"""
            )
            wait_for_moves(page, 9)
            np.testing.assert_array_equal(canvas_texels(page), library_map(height_file, strength=0.5))
            sent = page.evaluate(
                "() => performance.getEntriesByType('resource')"
                ".filter((entry) => entry.name.includes('/api/height2normal?')).length"
            )
            assert sent == 3  # on opening, the first move, then the seven made meanwhile as one
            assert console_errors(page) == []
        finally:
            context.__exit__(None, None, None)


def wait_for_the_3d_view(page):
    """Until the 3D view shows the 2D view's latest map (each view numbers the maps it drew)."""
    page.wait_for_function(
        "() => { const map = document.getElementById('map2d').dataset.version;"
        " return map && document.getElementById('view3d').dataset.version === map; }",
        timeout=20_000,
    )


def test_the_3d_view_follows_the_map_once_the_slider_rests(launched, height_file):
    """Quick moves: one request for the 3D view's map, after the last; its frame changes."""
    if "viewer.js" not in static_files():
        pytest.skip("static/viewer.js is not in the package")
    with Studio([height_file]).start() as studio:
        context, page = open_page(studio, launched)
        try:
            wait_for_moves(page, 1)
            wait_for_the_3d_view(page)
            before = page.evaluate("() => window.studioViewer.pixelsBase64()")
            for count, strength in enumerate(("12", "20", "28", "36"), start=2):
                page.fill("#strength", strength)
                wait_for_moves(page, count)
            wait_for_the_3d_view(page)
            after = page.evaluate("() => window.studioViewer.pixelsBase64()")
            assert len(before) == len(after) and before != after
            fetched = page.evaluate(
                "() => performance.getEntriesByType('resource')"
                ".filter((entry) => entry.name.includes('/api/normalmap')).length"
            )
            assert fetched == 2  # on opening, and once the moves stopped (not once per move)
            assert console_errors(page) == []
        finally:
            context.__exit__(None, None, None)


def test_uploaded_height_map_through_the_file_input(launched, height_file):
    with Studio().start() as studio:
        context, page = open_page(studio, launched)
        try:
            assert studio.documents == {}
            page.set_input_files("#open-file", str(height_file))
            page.wait_for_selector("#documents button.selected")
            wait_for_moves(page, 1)
            assert "bumps.png" in page.locator("#documents button.selected").inner_text()
            (uploaded,) = [d for d in studio.documents.values() if d.source == "upload"]
            assert uploaded.kind == "height" and uploaded.name == "bumps.png"
            np.testing.assert_array_equal(canvas_texels(page), library_map(height_file))
            page.fill("#strength", "30")
            wait_for_moves(page, 2)
            np.testing.assert_array_equal(canvas_texels(page), library_map(height_file, strength=30.0))
            assert console_errors(page) == []
        finally:
            context.__exit__(None, None, None)


def test_an_api_error_shows_in_the_status_line(launched, tmp_path):
    """A file the server cannot read: its one line is the status line; the page logs nothing and
    throws nothing (the browser's own line for the failed request is all the console holds)."""
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"\x89PNG\r\n\x1a\n but not really")
    with Studio().start() as studio:
        context, page = open_page(studio, launched)
        try:
            page.set_input_files("#open-file", str(broken))
            page.wait_for_function("() => document.getElementById('status').dataset.kind === 'error'")
            text, kind = status(page)
            assert kind == "error" and text.startswith("broken.png: ")
            assert studio.documents == {}
            errors = console_errors(page)
            assert len(errors) == 1 and "status of 400" in errors[0] and "/api/upload" in errors[0], errors
        finally:
            context.__exit__(None, None, None)


def command_texture(tmp_path, command, source, *options):
    """The texture ``normaltools COMMAND SOURCE OUT.dds --format bc5 --mips OPTIONS…`` writes."""
    from normaltools.cli.main import main  # pyright: ignore[reportMissingImports]

    out = tmp_path / f"{command}.dds"
    assert main([command, str(source), str(out), "--format", "bc5", "--mips", "-q", *options]) == 0
    return nt.read_texture(out)


def assert_same_texture(texture, expected):
    assert (texture.format, texture.width, texture.height) == (expected.format, expected.width, expected.height)
    assert len(texture.levels) == len(expected.levels) > 1
    for level, want in zip(texture.levels, expected.levels, strict=True):
        np.testing.assert_array_equal(level, want)


def needs_routes(*routes):
    """Skip while the server's routes the test drives are not on this branch (the API's
    engineer adds them; the coordinator merges)."""
    missing = [f"{method} {path}" for method, path in routes if (method, path) not in ROUTES]
    if missing:
        pytest.skip(f"the server does not have {', '.join(missing)} on this branch yet")


def wait_for_status(page, starts: str):
    page.wait_for_function(
        "(starts) => { const s = document.getElementById('status');"
        " return s.dataset.kind === 'error' || s.textContent.startsWith(starts); }",
        arg=starts,
    )
    text, kind = status(page)
    assert kind != "error", text


def test_export_and_download_a_bc5_dds_with_mips(launched, height_file, tmp_path):
    """The height map's normal map exported as BC5 with mips is what ``height2normal`` writes of
    the same settings; a normal map opened as a file, downloaded, is what ``convert`` writes."""
    normal_file = nt.write_image(tmp_path / "given_n.png", library_map(height_file, strength=3.0)[..., :3])
    with Studio([height_file, normal_file]).start() as studio:
        needs_routes(("POST", "/api/export"), ("GET", "/api/download"), ("GET", "/api/texels"))
        context, page = open_page(studio, launched)
        try:
            wait_for_moves(page, 1)
            page.fill("#strength", "5")
            wait_for_moves(page, 2)
            target = tmp_path / "studio.dds"
            page.fill("#export-path", str(target))
            page.select_option("#export-format", "dds")
            page.select_option("#export-block", "bc5")
            page.check("#export-mips")
            page.click("#export")
            wait_for_status(page, "exported")
            expected = command_texture(tmp_path, "height2normal", height_file, "--strength", "5")
            assert_same_texture(nt.read_texture(target), expected)

            page.click("#documents button:has-text('given_n.png')")
            page.wait_for_function("() => document.getElementById('map-caption').textContent.startsWith('given_n.png')")
            with page.expect_download() as download:
                page.click("#download")
            wait_for_status(page, "downloaded")
            saved = tmp_path / "downloaded.dds"
            download.value.save_as(saved)
            expected = command_texture(tmp_path, "convert", normal_file)
            assert_same_texture(nt.read_texture(saved), expected)
            assert console_errors(page) == []
        finally:
            context.__exit__(None, None, None)


def cli(*argv):
    from normaltools.cli.main import main  # pyright: ignore[reportMissingImports]

    assert main([str(word) for word in argv]) == 0


def shown_rgb(page, caption: str) -> np.ndarray:
    """The 2D view's RGB once its caption names ``caption`` (a document's name)."""
    page.wait_for_function("(name) => document.getElementById('map-caption').textContent.startsWith(name)", arg=caption)
    texels = canvas_texels(page)
    assert (texels[..., 3] == 255).all()
    return texels[..., :3]


def test_inspect_fix_blend_and_curvature_from_the_normal_map_panel(launched, height_file, tmp_path):
    """A DirectX map: inspect's report says so; its repair, a blend of a detail map into the
    repaired map and that blend's curvature are each drawn as the commands write them."""
    heights = nt.read_image(height_file)
    directx = nt.write_image(tmp_path / "wall_dx.png", library_map(height_file, strength=6.0, y="directx")[..., :3])
    detail = nt.write_image(
        tmp_path / "pores_n.png", nt.height_to_normal_map(np.ascontiguousarray(heights[::-1, ::-1]), strength=3.0)
    )
    with Studio([directx, detail]).start() as studio:
        needs_routes(*(("POST", f"/api/{name}") for name in ("inspect", "fix", "blend", "curvature")))
        needs_routes(("GET", "/api/texels"))
        context, page = open_page(studio, launched)
        try:
            shown_rgb(page, "wall_dx.png")
            page.click("#inspect")
            page.wait_for_function("() => document.querySelector('#report .finding-convention')")
            assert page.inner_text("#report .finding-convention").startswith("directx")

            page.click("#fixes button[data-fix='repair']")
            cli("inspect", directx, "--fix", tmp_path / "fixed.png")
            np.testing.assert_array_equal(shown_rgb(page, "wall_dx_fixed.png"), nt.read_image(tmp_path / "fixed.png"))
            page.wait_for_function(
                "() => document.querySelector('#report .finding-convention')?.textContent.startsWith('opengl')"
            )

            page.select_option("#blend-detail", label="pores_n.png")
            page.select_option("#blend-method", "whiteout")
            page.fill("#blend-tile", "2")
            page.click("#blend")
            page.wait_for_function("() => document.getElementById('status').textContent.startsWith('blended')")
            cli(
                "blend",
                tmp_path / "fixed.png",
                detail,
                tmp_path / "blend.png",
                "--method",
                "whiteout",
                "--tile",
                2,
                2,
                "-q",
            )
            blended = nt.read_image(tmp_path / "blend.png")
            np.testing.assert_array_equal(canvas_texels(page)[..., :3], blended)

            page.click("#curvature")
            page.wait_for_function("() => document.getElementById('status').textContent.startsWith('curvature')")
            cli("curvature", tmp_path / "blend.png", tmp_path / "curvature.png", "--bits", 8, "-q")
            mask = nt.read_image(tmp_path / "curvature.png")[..., :1]
            np.testing.assert_array_equal(canvas_texels(page)[..., :3], np.repeat(mask, 3, axis=2))
            assert console_errors(page) == []
        finally:
            context.__exit__(None, None, None)


def test_a_map_larger_than_the_view_moves_reduced_then_shows_whole(launched, tmp_path):
    """A height map larger than the 2D view: while the slider moves the server sends the map
    shrunk to the view (a whole factor f > 1, ⌈W/f⌉ × ⌈H/f⌉ texels); once it rests the whole
    map replaces it, equal to the library's."""
    rng = np.random.default_rng(5)
    heights = gaussian_filter(rng.random((330, 480)), 3.0, mode="wrap")  # the view: 219 × 151 px
    path = nt.write_image(tmp_path / "large.png", np.round(heights / heights.max() * 65535).astype(np.uint16))
    with Studio([path]).start() as studio:
        context = studio_page(studio, launched, width=640, height=400)
        page = context.__enter__()
        try:
            page.wait_for_selector("body[data-ready=true]")
            wait_for_moves(page, 1)
            page.fill("#strength", "3.5")
            wait_for_moves(page, 2)
            move = page.evaluate("() => window.studioTimings[1]")
            factor = move["reduced"]
            assert factor > 1, move
            assert (move["width"], move["height"]) == (-(-480 // factor), -(-330 // factor))
            page.wait_for_function(
                "() => window.studioWholeMaps.length >= 1 && document.getElementById('map2d').dataset.reduced === '1'"
            )
            np.testing.assert_array_equal(canvas_texels(page), library_map(path, strength=3.5))
            assert console_errors(page) == []
        finally:
            context.__exit__(None, None, None)


_DROP = """async ([name, encoded]) => {
    const bytes = Uint8Array.from(atob(encoded), (c) => c.charCodeAt(0));
    const transfer = new DataTransfer();
    transfer.items.add(new File([bytes], name, { type: "image/png" }));
    window.dispatchEvent(new DragEvent("dragenter", { dataTransfer: transfer, bubbles: true, cancelable: true }));
    const shown = !document.getElementById("drop-overlay").hidden;
    window.dispatchEvent(new DragEvent("drop", { dataTransfer: transfer, bubbles: true, cancelable: true }));
    return { shown, hidden: document.getElementById("drop-overlay").hidden };
}"""


def test_a_dropped_normal_map_integrates_to_what_normal2height_writes(launched, height_file, tmp_path):
    """A normal map dropped on the page is uploaded and shown as its stored codes; Normal → height
    draws the integrated height as grey, the 16-bit PNG ``normaltools normal2height`` writes of
    the same file divided by 257 and rounded (docs/studio.md, "API")."""
    import base64

    normals = library_map(height_file, strength=5.0)[..., :3]
    dropped = nt.write_image(tmp_path / "dropped_n.png", normals)
    with Studio().start() as studio:
        needs_routes(("POST", "/api/normal2height"))
        context, page = open_page(studio, launched)
        try:
            overlay = page.evaluate(_DROP, ["dropped_n.png", base64.b64encode(dropped.read_bytes()).decode()])
            assert overlay == {"shown": True, "hidden": True}
            np.testing.assert_array_equal(shown_rgb(page, "dropped_n.png"), normals)
            (uploaded,) = [d for d in studio.documents.values() if d.source == "upload"]
            assert uploaded.kind == "normal" and uploaded.name == "dropped_n.png"

            page.click("#normal2height")
            wait_for_status(page, "normal → height")
            cli("normal2height", dropped, tmp_path / "height.png", "-q")
            codes = nt.read_image(tmp_path / "height.png").astype(np.int64)[..., 0]
            grey = (codes + 128) // 257  # rint(code / 257): exact halves never occur (257 is odd)
            texels = canvas_texels(page)
            assert texels.shape[:2] == codes.shape
            for channel in range(3):
                np.testing.assert_array_equal(texels[..., channel], grey)
            assert console_errors(page) == []
        finally:
            context.__exit__(None, None, None)
