"""A real browser for the studio's tests: Debian's chromium (``apt install chromium``; .ci/run
installs it) driven by Playwright (the [test] extra), with WebGL on SwiftShader, the software GL
every machine has.

``studio_page(studio)`` opens a studio's page and yields the Playwright page; every console
error and uncaught exception the page raised is in ``page.studio_errors`` (tests assert it empty).
Where chromium is not installed the browser tests are skipped with that reason, except under CI
(``CI`` set), where a missing browser is a failure.
"""

from __future__ import annotations

import contextlib
import os
import shutil

import pytest

#: Where Debian puts its chromium (Playwright cannot download a browser here).
CHROMIUM_CANDIDATES = ("/usr/bin/chromium", "/usr/bin/chromium-browser")

#: WebGL 2 on SwiftShader (ANGLE's Vulkan back end), with no GPU and no sandbox-dependent GPU process.
CHROMIUM_ARGS = (
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
    "--disable-gpu-vsync",
    "--disable-frame-rate-limit",
    "--force-color-profile=srgb",
)


def chromium_path() -> str | None:
    override = os.environ.get("NORMALTOOLS_CHROMIUM")
    if override:
        return override
    for candidate in CHROMIUM_CANDIDATES:
        if shutil.which(candidate):
            return candidate
    return None


def require_browser() -> str:
    """chromium's path, after checking Playwright imports; skips (fails under CI) without them."""
    path = chromium_path()
    problem = None
    if path is None:
        problem = "chromium is not installed (apt install chromium)"
    else:
        try:
            import playwright.sync_api  # noqa: F401
        except ImportError:
            problem = "playwright is not installed (pip install '.[test]')"
    if problem is not None:
        if os.environ.get("CI"):
            pytest.fail(f"the studio's browser tests need a browser under CI: {problem}")
        pytest.skip(problem)
    assert path is not None
    return path


@contextlib.contextmanager
def browser():
    """A launched chromium (Playwright ``Browser``), closed at the end."""
    from playwright.sync_api import sync_playwright

    path = require_browser()
    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(executable_path=path, args=list(CHROMIUM_ARGS))
        try:
            yield launched
        finally:
            launched.close()


@contextlib.contextmanager
def studio_page(studio, launched, *, width=1280, height=720):
    """The studio's page in a fresh context of ``launched``; console errors in ``page.studio_errors``."""
    context = launched.new_context(viewport={"width": width, "height": height}, device_scale_factor=1)
    page = context.new_page()
    errors: list[str] = []
    page.on("console", lambda message: errors.append(message.text) if message.type == "error" else None)
    page.on("pageerror", lambda error: errors.append(f"uncaught: {error}"))
    page.studio_errors = errors  # pyright: ignore[reportAttributeAccessIssue]
    try:
        page.goto(studio.url)
        yield page
    finally:
        context.close()
