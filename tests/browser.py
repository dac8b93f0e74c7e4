"""A real headless browser for the tests: Debian's Chromium driven by Playwright.

``.ci/run`` installs Chromium (``apt-get install chromium``) where it is missing. Without Chromium or
Playwright the browser tests skip with the reason, unless ``GLSO_REQUIRE_BROWSER=1`` (CI), where they
fail. The browser runs with a fresh profile and with everything that would reach the network switched
off (the machine's network is closed): the pages under test are served from this machine or opened
from disk.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import tempfile
from collections.abc import Iterator
from typing import Any

import pytest

#: Where Debian puts Chromium (``GLSO_CHROMIUM`` names another).
CHROMIUM = os.environ.get("GLSO_CHROMIUM", "/usr/bin/chromium")
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)


def _unavailable(reason: str) -> None:
    if os.environ.get("GLSO_REQUIRE_BROWSER") == "1":
        pytest.fail(f"GLSO_REQUIRE_BROWSER=1 but {reason}")
    pytest.skip(reason)


@contextlib.contextmanager
def browser(width: int = 900, height: int = 650) -> Iterator[Any]:
    """A Playwright page in headless Chromium; ``page.glso_errors`` collects console errors and
    uncaught page errors, ``page.glso_log`` every console message."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("playwright is not installed (pip install -e '.[dev]')")
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)):
        _unavailable(f"no Chromium at {CHROMIUM} (apt-get install chromium)")
    profile = tempfile.mkdtemp(prefix="glso-chromium-")
    try:
        with sync_playwright() as pw:
            context = pw.chromium.launch_persistent_context(
                profile,
                executable_path=CHROMIUM,
                headless=True,
                args=list(FLAGS),  # Playwright adds --user-data-dir=profile: a fresh one per browser
                viewport={"width": width, "height": height},
            )
            try:
                page = context.new_page()
                errors: list[str] = []
                log: list[str] = []

                def console(message: Any) -> None:
                    log.append(message.text)
                    if message.type == "error":
                        errors.append(message.text)

                page.on("console", console)
                page.on("pageerror", lambda e: errors.append(f"uncaught: {e}"))
                page.glso_errors, page.glso_log = errors, log
                yield page
            finally:
                context.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def pixel_std(png: bytes) -> float:
    """Standard deviation of a screenshot's grey levels (0 for a blank, single-colour picture)."""
    import imageio.v2 as imageio
    import numpy as np

    image = np.asarray(imageio.imread(io.BytesIO(png)), dtype=float)[..., :3]
    return float(image.mean(axis=-1).std())
