"""Shared helpers of the page's browser tests (``test_serve_browser.py``, ``test_serve_page.py``): Debian's
headless Chromium through Playwright, screenshots as RGB arrays, and a page opened on a served app."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import cv2
import numpy as np
import pytest


def shot(locator) -> np.ndarray:
    """RGB pixels of an element as rendered (a screenshot)."""
    png = locator.screenshot()
    return cv2.cvtColor(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def inside(img: np.ndarray, m: int = 2) -> np.ndarray:
    """Without the ``m``-pixel rim (sub-pixel element bounds let the surrounding panel show)."""
    return img[m:-m, m:-m]


@contextlib.contextmanager
def open_page(browser, url: str, width: int = 1100, height: int = 900) -> Iterator:
    """A page on ``url`` once the page says it is idle; fails the test on any JavaScript error."""
    pg = browser.new_page(viewport={"width": width, "height": height})
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(url)
    pg.wait_for_selector("body[data-state=idle]", timeout=30_000)
    yield pg
    pg.close()
    assert not errors, f"JavaScript errors on the page: {errors}"


@pytest.fixture(scope="module")
def browser():
    """One headless Chromium per test module (:func:`rtdepth.serve.browser.launch`)."""
    from playwright.sync_api import sync_playwright

    from rtdepth.serve.browser import launch

    with sync_playwright() as p:
        b = launch(p)
        yield b
        b.close()
