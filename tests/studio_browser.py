"""A real browser for the studio's tests: Debian's chromium (``apt install chromium``; .ci/run
installs it) driven by Playwright (the [test] extra), with WebGL on SwiftShader, the software GL
every machine has; launched by ``normaltools.studio.browser`` (the bench launches the same).

``studio_page(studio)`` opens a studio's page and yields the Playwright page; every console
error and uncaught exception the page raised is in ``page.studio_errors`` (tests assert it empty).
Where chromium is not installed the browser tests are skipped with that reason, except under CI
(``CI`` set), where a missing browser is a failure.
"""

from __future__ import annotations

import contextlib
import os

import pytest

from normaltools.studio.browser import CHROMIUM_ARGS, CHROMIUM_CANDIDATES, browser_problem, chromium_path, launch

__all__ = ["CHROMIUM_ARGS", "CHROMIUM_CANDIDATES", "browser", "chromium_path", "require_browser", "studio_page"]


def require_browser() -> str:
    """chromium's path, after checking Playwright imports; skips (fails under CI) without them."""
    problem = browser_problem()
    if problem is not None:
        if os.environ.get("CI"):
            pytest.fail(f"the studio's browser tests need a browser under CI: {problem}")
        pytest.skip(problem)
    path = chromium_path()
    assert path is not None
    return path


@contextlib.contextmanager
def browser():
    """A launched chromium (Playwright ``Browser``), closed at the end."""
    from playwright.sync_api import sync_playwright

    require_browser()
    with sync_playwright() as playwright:
        launched = launch(playwright)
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

    def console(message):
        if message.type == "error":  # a failed request's line names its address
            where = message.location.get("url", "") if message.text.startswith("Failed to load resource") else ""
            errors.append(f"{message.text} ({where})" if where else message.text)

    page.on("console", console)
    page.on("pageerror", lambda error: errors.append(f"uncaught: {error}"))
    page.studio_errors = errors  # pyright: ignore[reportAttributeAccessIssue]
    try:
        page.goto(studio.url)
        yield page
    finally:
        context.close()
