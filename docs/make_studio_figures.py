"""Make docs/studio.md's screenshots (run: ``python docs/make_studio_figures.py``; needs chromium and
Playwright, as the studio's browser tests do).

``images/studio_page.png``: the page at 1280×720 with ``samples/brick.png`` open, its normal map
at the default settings. ``images/studio_strength.png``: the 2D view's map at strength 2, 8 and
24 side by side (the live loop: each made by moving the slider, read back from the canvas).
``images/studio_inspect.png``: a DirectX map of the brick opened as a file, inspected (the report
and its fixes), on the torus with both green readings side by side (the page less its
documents column). Each is checked to stay
under 200 KB.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
LIMIT = 200_000


def move(page, strength: float, done: int) -> int:
    page.fill("#strength", str(strength))
    page.wait_for_function("(n) => window.studioTimings.length >= n", arg=done + 1, timeout=60_000)
    return done + 1


def screenshot(page, path: Path, folder: Path, **options) -> Path:
    """``page``'s screenshot as an RGB PNG (no alpha: the docs keep images small)."""
    import normaltools as nt

    raw = folder / f"raw-{path.name}"
    page.screenshot(path=str(raw), **options)
    return nt.write_image(path, np.ascontiguousarray(nt.read_image(raw)[:, :, :3]))


def inspected(launched, folder: Path, path: Path):
    """The page with a DirectX brick map inspected, on the torus, both readings."""
    import normaltools as nt
    from normaltools.studio import Studio

    heights = nt.read_image(ROOT / "samples" / "brick.png")
    directx = nt.write_image(folder / "brick_dx_n.png", nt.height_to_normal_map(heights, y="directx"))
    with Studio([directx]).start() as studio:
        page = launched.new_page(viewport={"width": 1120, "height": 640}, device_scale_factor=1)
        page.goto(studio.url)
        page.wait_for_selector("body[data-ready=true]")
        page.wait_for_function("() => document.getElementById('map2d').dataset.document")
        page.evaluate("() => { document.getElementById('height-panel').open = false; }")
        page.click("#inspect")
        page.wait_for_selector("#fixes button")
        if page.evaluate("() => Boolean(window.studioViewer)"):
            page.wait_for_timeout(500)  # the first scene, after the controls rest
            page.select_option("#scene", "torus")
            page.wait_for_function("() => window.studioViewer.scene && window.studioViewer.levels > 0")
            page.wait_for_timeout(1000)
            page.select_option("#view-convention", "both")
            page.wait_for_timeout(1000)
        screenshot(page, path, folder, clip={"x": 200, "y": 34, "width": 920, "height": 606})
        page.close()
    return path


def main():
    from playwright.sync_api import sync_playwright

    import normaltools as nt
    from normaltools.studio import Studio
    from normaltools.studio.browser import canvas_texels, launch

    images = HERE / "images"
    with (
        Studio([ROOT / "samples" / "brick.png"]).start() as studio,
        sync_playwright() as playwright,
        tempfile.TemporaryDirectory() as folder,
    ):
        browser = launch(playwright)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 720}, device_scale_factor=1)
            page.goto(studio.url)
            page.wait_for_selector("body[data-ready=true]")
            page.wait_for_function("() => window.studioTimings.length >= 1")
            page.wait_for_timeout(500)  # the 3D view's first frames, where there is one
            done = 1
            written = [screenshot(page, images / "studio_page.png", Path(folder))]
            strips = []
            for strength in (2, 8, 24):
                done = move(page, strength, done)
                strips.append(canvas_texels(page)[:, :, :3])
            written.append(inspected(browser, Path(folder), images / "studio_inspect.png"))
            gap = np.full((strips[0].shape[0], 8, 3), 255, np.uint8)
            joined = np.concatenate([strips[0], gap, strips[1], gap, strips[2]], axis=1)
            written.append(nt.write_image(images / "studio_strength.png", joined, overwrite=True))
        finally:
            browser.close()
    for path in written:
        size = path.stat().st_size
        if size > LIMIT:
            raise SystemExit(f"{path}: {size:,} bytes, more than the docs' {LIMIT:,}")
        print(f"wrote {path} ({size:,} bytes)")


if __name__ == "__main__":
    main()
