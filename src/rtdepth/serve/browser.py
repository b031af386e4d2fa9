"""Headless Chromium for the page's tests and screenshots: Debian's ``chromium`` driven by Playwright.

Playwright's own browser download cannot run offline, so the system browser is used through
``executable_path``. The flags keep Chromium off the network (no background updates, sync or QUIC) and
give it fake media devices, so ``getUserMedia`` yields a test pattern without a camera or a prompt.
WebGL runs on SwiftShader (software) under ``--disable-gpu``.
"""

from __future__ import annotations

import os
import shutil

CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--use-fake-ui-for-media-stream", "--use-fake-device-for-media-stream",
                 "--enable-unsafe-swiftshader"]
CANDIDATES = ("/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome")


def chromium_path() -> str | None:
    """The system Chromium (``RTDEPTH_CHROMIUM`` overrides), or ``None`` when none is installed."""
    env = os.environ.get("RTDEPTH_CHROMIUM")
    if env:
        return env if os.access(env, os.X_OK) else None
    for c in CANDIDATES:
        if os.access(c, os.X_OK):
            return c
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    return found


def launch(playwright, **kwargs):  # noqa: ANN001, ANN201 - playwright types are optional
    """``playwright.chromium.launch`` on the system Chromium with :data:`CHROMIUM_ARGS`."""
    path = chromium_path()
    if path is None:
        raise RuntimeError("no system Chromium found (apt-get install chromium, or set RTDEPTH_CHROMIUM)")
    return playwright.chromium.launch(executable_path=path, args=CHROMIUM_ARGS, **kwargs)
