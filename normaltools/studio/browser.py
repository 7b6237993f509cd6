"""The headless browser the studio's tests and its benchmark drive: Debian's chromium
(``apt install chromium``; Playwright cannot download a browser here) through Playwright, with
WebGL 2 on SwiftShader, the software GL every machine has.

``tests/studio_browser.py`` (the tests) and ``normaltools.bench.studio`` (the bench) both launch
it from here, so both measure and check the same browser with the same flags.
"""

from __future__ import annotations

import os
import shutil

__all__ = ["CHROMIUM_ARGS", "CHROMIUM_CANDIDATES", "browser_problem", "canvas_texels", "chromium_path", "launch"]

#: Where Debian puts its chromium; ``NORMALTOOLS_CHROMIUM`` names another.
CHROMIUM_CANDIDATES = ("/usr/bin/chromium", "/usr/bin/chromium-browser")

#: WebGL 2 on SwiftShader (ANGLE's Vulkan back end), with no GPU and no sandbox-dependent GPU
#: process; no vsync and no frame-rate cap, so a frame rate measured is the renderer's own.
CHROMIUM_ARGS = (
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
    "--disable-gpu-vsync",
    "--disable-frame-rate-limit",
    "--force-color-profile=srgb",
)


def chromium_path() -> str | None:
    """The browser to launch: ``$NORMALTOOLS_CHROMIUM``, else Debian's chromium, else None."""
    override = os.environ.get("NORMALTOOLS_CHROMIUM")
    if override:
        return override
    for candidate in CHROMIUM_CANDIDATES:
        if shutil.which(candidate):
            return candidate
    return None


def browser_problem() -> str | None:
    """Why the browser cannot be launched (one line), or None."""
    if chromium_path() is None:
        return "chromium is not installed (apt install chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed (pip install '.[test]')"
    return None


def launch(playwright):
    """chromium launched by ``playwright`` (a ``sync_playwright()`` object) with ``CHROMIUM_ARGS``."""
    path = chromium_path()
    if path is None:
        raise RuntimeError(browser_problem())
    return playwright.chromium.launch(executable_path=path, args=list(CHROMIUM_ARGS))


def canvas_texels(page, canvas_id: str = "map2d"):
    """The pixels a 2D canvas of ``page`` holds (the studio's 2D view by default), (H, W, 4) uint8."""
    import numpy as np

    width, height, data = page.evaluate(
        """(id) => {
            const canvas = document.getElementById(id);
            const pixels = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
            return [canvas.width, canvas.height, Array.from(pixels)];
        }""",
        canvas_id,
    )
    return np.array(data, dtype=np.uint8).reshape(height, width, 4)
