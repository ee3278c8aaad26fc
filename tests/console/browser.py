"""Headless Chromium (the Debian package) driven by Playwright, for the console's page tests."""

from __future__ import annotations

import os
import shutil
from contextlib import contextmanager
from pathlib import Path

import pytest

CHROMIUM = os.environ.get("CHRONOS_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--no-sandbox", "--headless", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
HOW = ("install it with `apt-get install -y chromium` (Debian's package; browsers are not "
       "downloaded: never `playwright install`) and `pip install playwright`, or point "
       "CHRONOS_CHROMIUM at a Chromium binary")


@contextmanager
def chromium_browser():
    """A headless Chromium; fails (never skips) when Chromium or Playwright is missing."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.fail(f"the browser tests need Python Playwright: {HOW}")
    exe = CHROMIUM if Path(CHROMIUM).exists() else shutil.which("chromium")
    if not exe:
        pytest.fail(f"the browser tests need Chromium at {CHROMIUM}: {HOW}")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=ARGS)
        try:
            yield browser
        finally:
            browser.close()


@contextmanager
def chromium_page(viewport=(1280, 1000)):
    """A fresh page of a headless Chromium (:func:`chromium_browser`); its ``errors`` collects
    the page's JavaScript errors."""
    with chromium_browser() as browser:
        page = browser.new_page(viewport={"width": viewport[0], "height": viewport[1]})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.errors = errors
        yield page


def wait_text(page, selector: str, text: str, timeout: float = 3.0, nth: int = 0) -> str:
    """Wait until the ``nth`` element of ``selector`` contains ``text`` (polled from Python: the
    page's Content-Security-Policy forbids evaluating strings in it); returns its text."""
    import time

    t_end = time.monotonic() + timeout
    got = ""
    while time.monotonic() < t_end:
        loc = page.locator(selector)
        if loc.count() > nth:
            got = loc.nth(nth).inner_text()
            if text in got:
                return got
        time.sleep(0.05)
    raise AssertionError(f"{selector}[{nth}] did not show {text!r} within {timeout} s (shows {got!r})")
