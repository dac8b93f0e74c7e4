"""A screenshot of a report's ``index.html`` (``glso report -o DIR``), opened from disk in headless
Chromium through Playwright, as the project's browser tests open it (tests/browser.py):

    glso report --db STUDY.sqlite -o DIR --no-video
    python benchmarks/report_screenshot.py DIR/index.html OUT.png [--width 1100] [--height 900]

Chromium is Debian's (``apt-get install chromium``; ``GLSO_CHROMIUM`` names another); Playwright is in
the ``dev`` extra. Exit 1 when the page logs a console error.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("page", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--width", type=int, default=1100)
    parser.add_argument("--height", type=int, default=900)
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright  # the dev extra

    errors: list[str] = []
    with tempfile.TemporaryDirectory(prefix="glso-chromium-") as profile, sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(
            profile,
            executable_path=os.environ.get("GLSO_CHROMIUM", "/usr/bin/chromium"),
            headless=True,
            args=FLAGS,
            viewport={"width": args.width, "height": args.height},
        )
        page = context.new_page()
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.goto(args.page.resolve().as_uri(), wait_until="load", timeout=120_000)
        page.screenshot(path=str(args.out), timeout=120_000)
        context.close()
    for error in errors:
        print(f"{args.page}: console error: {error}", file=sys.stderr)
    print(f"{args.out}: {args.out.stat().st_size} bytes")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
