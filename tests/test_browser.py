"""The reports in a real browser: Debian's chromium through playwright (no browser download).

Two fresh reports, opened via file://: the matrix's (the tiny configuration of
test_validation_thresholds.py: 32x32, six cells, a 10 s NeRF, run here with
``python -m validation``) and the scorer's (``python -m reference render`` of two 32x32
views as the truth, ``python -m relight --method approx`` as the prediction). For each page:
every <img> has loaded (naturalWidth > 0), the browser logged no console error or page error,
and the key tables are there with rows. ``scripts/screenshot.py`` (``make screenshot``) is
run on the matrix report. Negative twin: a page with one broken image and one
script error is caught by the same checks.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_validation_thresholds import CONFIG

from core.cameras import Camera, look_at, write_cameras

ROOT = Path(__file__).resolve().parent.parent
CHROMIUM = "/usr/bin/chromium"


def py(*args: str) -> None:
    r = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, f"{' '.join(args[:3])}: {r.stderr[-2000:]}"


@pytest.fixture(scope="module")
def browser():
    assert os.access(CHROMIUM, os.X_OK), \
        f"{CHROMIUM} is missing: `make setup` installs Debian's chromium (as root)"
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield b
        b.close()


def open_page(browser, path: Path):
    """(page, problems): the page loaded from ``path``, and its console/page errors."""
    page = browser.new_page()
    problems: list[str] = []
    page.on("console", lambda m: problems.append(f"console: {m.text}")
            if m.type == "error" else None)
    page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
    page.goto(path.resolve().as_uri(), wait_until="load")
    return page, problems


def broken_images(page) -> tuple[int, list[str]]:
    """(number of <img>, sources of those that did not load)."""
    n = page.evaluate("document.images.length")
    bad = page.evaluate("[...document.images].filter(i => !i.complete || i.naturalWidth === 0)"
                        ".map(i => i.getAttribute('src').slice(0, 80))")
    return n, bad


def table_after(page, heading: str):
    """Header cells and row count of the first table after the heading that contains it."""
    return page.evaluate("""(text) => {
        const h = [...document.querySelectorAll('h1, h2, h3')]
            .find(e => e.textContent.includes(text));
        if (!h) return null;
        let t = h.nextElementSibling;
        while (t && t.tagName !== 'TABLE') t = t.nextElementSibling;
        if (!t) return null;
        return {head: [...t.querySelectorAll('th')].map(e => e.textContent.trim()),
                rows: t.querySelectorAll('tr').length - 1};
    }""", heading)


@pytest.fixture(scope="module")
def matrix_report(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("matrix")
    cfg = tmp / "m.toml"
    cfg.write_text(CONFIG.format(cache=tmp / "cache"))
    py("-m", "validation", "--config", str(cfg), "--out", str(tmp / "out"), "--no-progress")
    return tmp / "out" / "report.html"


@pytest.fixture(scope="module")
def score_report(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("score")
    cams = [Camera(look_at((2.8, -2.0, 2.2)), 32, 32, name="r_0"),
            Camera(look_at((-1.0, 3.0, 2.5)), 32, 32, name="r_1")]
    write_cameras(tmp / "cams.json", cams, ["./test/r_0", "./test/r_1"])
    scene = str(ROOT / "scenes" / "default.toml")
    py("-m", "reference", "render", "--scene", scene, "--cameras", str(tmp / "cams.json"),
       "--out", str(tmp / "truth"), "--supersample", "2")
    py("-m", "relight", "--scene", scene, "--cameras", str(tmp / "cams.json"), "--method",
       "approx", "--geometry", "analytic", "--out", str(tmp / "pred"), "--supersample", "2")
    py("-m", "validation.score", "--truth", str(tmp / "truth"), "--pred", str(tmp / "pred"),
       "--out", str(tmp / "scores"))
    return tmp / "scores" / "report.html"


@pytest.mark.slow
def test_matrix_report_in_the_browser(browser, matrix_report):
    page, problems = open_page(browser, matrix_report)
    n, bad = broken_images(page)
    assert n >= 10 and not bad, (n, bad[:5])
    assert not problems, problems
    # one summary row and one by-region row per case of metrics.csv (method x geometry[ x prior])
    with open(matrix_report.parent / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    cases = {(r["method"], r["geometry"], r.get("prior")) for r in rows}
    assert len(cases) >= 9
    summary = table_after(page, "Summary")
    assert summary and {"method", "geometry", "composite", "shadow"} <= set(summary["head"])
    assert summary["rows"] == len(cases)
    region = table_after(page, "by region")
    assert region and {"all", "sphere", "plane"} <= set(region["head"])
    assert region["rows"] == len(cases)


@pytest.mark.slow
def test_score_report_in_the_browser(browser, score_report):
    page, problems = open_page(browser, score_report)
    n, bad = broken_images(page)
    assert n == 2 * (5 * 3 + 1) and not bad, (n, bad[:5])  # 2 views x (5 x 3 + regions)
    assert not problems, problems
    summary = table_after(page, "Summary")
    assert summary and {"component", "region", "PSNR (dB)", "SSIM"} <= set(summary["head"])
    assert summary["rows"] == 5 * 3  # components x (all, sphere, plane)
    per_view = table_after(page, "Every view")
    assert per_view and per_view["rows"] == 2 * 5 * 3


def test_the_checks_catch_a_broken_page(browser, tmp_path):
    """Negative twin: a missing image and a script error are both reported."""
    (tmp_path / "ok.png").write_bytes(subprocess.run(
        [sys.executable, "-c", "import sys, numpy as np; from core.imageio import "
         "to_png_bytes; sys.stdout.buffer.write(to_png_bytes(np.zeros((4, 4, 3), np.uint8)))"],
        cwd=ROOT, capture_output=True, check=True).stdout)
    page_file = tmp_path / "p.html"
    page_file.write_text('<!DOCTYPE html><html><body><h2>Summary</h2><table><tr><th>a</th>'
                         '</tr></table><img src="ok.png"><img src="missing.png">'
                         '<script>undefinedFunction();</script></body></html>')
    page, problems = open_page(browser, page_file)
    n, bad = broken_images(page)
    assert n == 2 and bad == ["missing.png"]
    assert any("undefinedFunction" in p for p in problems), problems
    assert table_after(page, "Summary") == {"head": ["a"], "rows": 0}
    assert table_after(page, "by region") is None


@pytest.mark.slow
def test_screenshot_script(matrix_report, tmp_path):
    """``scripts/screenshot.py`` (what ``make screenshot`` runs) writes a 1300x1900 PNG."""
    import imageio.v3 as iio

    out = tmp_path / "docs" / "report.png"
    py("scripts/screenshot.py", "--html", str(matrix_report), "--out", str(out))
    img = iio.imread(out)
    assert img.shape[:2] == (1900, 1300) and img.std() > 10  # a page, not a blank
    r = subprocess.run([sys.executable, "scripts/screenshot.py", "--html",
                        str(tmp_path / "none.html"), "--out", str(tmp_path / "x.png")],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.png").exists()
