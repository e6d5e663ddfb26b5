#!/usr/bin/env python3
"""Regenerate ``docs/report.png``: a 1300x1900 screenshot of the top of a report, taken with
Debian's chromium (``/usr/bin/chromium``, installed by scripts/setup.sh) through playwright.

    python scripts/screenshot.py [--html out/quick/report.html] [--out docs/report.png]

Run it after ``make report`` (``make screenshot`` does both in order). A missing page, a
missing browser or an image that does not load exits 2 with one line; the PNG is written
atomically.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
SIZE = {"width": 1300, "height": 1900}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--html", default="out/quick/report.html", help="the report page")
    p.add_argument("--out", default="docs/report.png", help="the PNG to write")
    args = p.parse_args(argv)
    html, out = Path(args.html).resolve(), Path(args.out)
    if not html.is_file():
        return fail(f"--html: {html} not found; run `make report` first")
    if not os.access(CHROMIUM, os.X_OK):
        return fail(f"{CHROMIUM} not found; run `make setup` (as root it installs chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page(viewport=SIZE)
        page.goto(html.as_uri(), wait_until="load")
        broken = page.evaluate("[...document.images].filter(i => !i.naturalWidth).length")
        if broken:
            browser.close()
            return fail(f"--html: {broken} images of {html} do not load")
        out.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".png")
        os.close(fd)
        try:
            page.screenshot(path=tmp)
            os.replace(tmp, out)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        browser.close()
    print(f"screenshot: wrote {out} from {html}")
    return 0


def fail(msg: str) -> int:
    print(f"screenshot: error: {msg}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
