"""The reports in a real browser: Debian's chromium through playwright (no browser download).

Two fresh reports, opened via file:// in a 1300x800 window: the matrix's (the tiny
configuration of tests/tiny_matrix.py: 32x32, six cells, a 4 s NeRF; the uninterrupted run
of ``tiny_runs``, shared with tests/test_validation_thresholds.py) and the scorer's
(``python -m reference render`` of two 32x32 views as the truth, ``python -m relight
--method approx`` as the prediction). For each page:
every <img> has loaded (naturalWidth > 0), the browser logged no console error or page error,
and the key tables are there with rows. The matrix report also: a picture in the first
screen (the first 1300x800 viewport), nothing wider than 1300 px (the page's scroll width,
and every element's right edge, with every <details> opened too), no absolute path on the
page, and its picker switching the images (another light, another component: the sources
change, and the new images load). ``scripts/screenshot.py`` (``make screenshot``) is run on
the matrix report. Negative twins: a page with one broken image and one script error, and a
page with a 2000 px wide element, are caught by the same checks.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

from core.cameras import Camera, look_at, write_cameras

ROOT = Path(__file__).resolve().parent.parent
CHROMIUM = "/usr/bin/chromium"
VIEWPORT = {"width": 1300, "height": 800}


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
    page = browser.new_page(viewport=VIEWPORT)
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
    """Header cells and row count of the first table after (in document order) the first
    heading that contains ``heading``; a heading inside a <details>' <summary> counts."""
    return page.evaluate("""(text) => {
        const h = [...document.querySelectorAll('h1, h2, h3')]
            .find(e => e.textContent.includes(text));
        if (!h) return null;
        const t = [...document.querySelectorAll('table')].find(
            t => h.compareDocumentPosition(t) & Node.DOCUMENT_POSITION_FOLLOWING);
        if (!t) return null;
        return {head: [...t.querySelectorAll('th')].map(e => e.textContent.trim()),
                rows: t.querySelectorAll('tr').length - 1};
    }""", heading)


def overflow(page, width: int = VIEWPORT["width"]) -> tuple[int, list[str]]:
    """(the page's scroll width, the elements whose right edge is beyond ``width``)."""
    width, wide = page.evaluate("""(w) => [document.documentElement.scrollWidth,
        [...document.querySelectorAll('body *')]
            .filter(e => e.getBoundingClientRect().right > w + 0.5)
            .map(e => e.tagName + '.' + e.className + ' ' +
                 Math.round(e.getBoundingClientRect().right)).slice(0, 10)]""", width)
    return width, wide


def first_screen_pictures(page) -> list[str]:
    """Sources of the loaded, displayed <img> and <canvas> that show in the first viewport."""
    return page.evaluate("""() => [...document.querySelectorAll('img, canvas')].filter(e => {
        const r = e.getBoundingClientRect();
        return r.width > 0 && r.height > 0 && r.top < innerHeight && r.bottom > 0 &&
            r.left < innerWidth && r.right > 0 && (e.tagName === 'CANVAS' ||
            (e.complete && e.naturalWidth > 0));
    }).map(e => e.getAttribute('src') || 'canvas')""")


def wait_images(page) -> None:
    page.wait_for_function("[...document.images].every(i => i.complete)", timeout=10_000)


@pytest.fixture(scope="module")
def matrix_report(tiny_runs) -> Path:
    """The tiny matrix's uninterrupted run's report (``tiny_runs``, tests/conftest.py)."""
    return Path(tiny_runs["uninterrupted"]) / "report.html"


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
def test_matrix_report_opens_on_pictures_within_1300_px(browser, matrix_report):
    page, problems = open_page(browser, matrix_report)
    first = first_screen_pictures(page)
    assert any("truth_composite" in s for s in first), first[:5]
    assert any(s.endswith("_composite_err.png") for s in first), first[:5]
    width, wide = overflow(page)
    assert width <= VIEWPORT["width"] and not wide, (width, wide)
    page.evaluate("document.querySelectorAll('details').forEach(d => d.open = true)")
    width, wide = overflow(page)
    assert width <= VIEWPORT["width"] and not wide, ("details opened", width, wide)
    # no absolute path: not the repository's, not the run's folder, no file:// link
    html = page.content()
    for absolute in (str(ROOT), str(matrix_report.parent.parent), "file://"):
        assert absolute not in html, absolute
    links = page.evaluate("[...document.querySelectorAll('[src], [href]')]"
                          ".map(e => e.getAttribute('src') || e.getAttribute('href'))")
    assert all(not (u.startswith("/") or ":" in u.split("/")[0]) for u in links), \
        [u for u in links if u.startswith("/") or ":" in u.split("/")[0]][:5]
    assert not problems, problems


@pytest.mark.slow
def test_matrix_report_picker_switches_the_images(browser, matrix_report):
    page, problems = open_page(browser, matrix_report)

    def sources():
        return page.evaluate("[...document.querySelectorAll('#grid img')]"
                             ".map(i => i.getAttribute('src'))")

    def options(key):
        return page.evaluate("(k) => [...document.getElementById('pick-' + k).options]"
                             ".map(o => o.value)", key)

    before = sources()
    assert len(before) >= 10
    light = page.input_value("#pick-light")
    other = next(v for v in options("light") if v != light)
    page.select_option("#pick-light", other)
    after_light = sources()
    assert page.input_value("#pick-light") == other
    assert after_light != before and all("/" + light + "__" not in s for s in after_light
                                         if "/cells/" in s)
    page.select_option("#pick-component", "shadow")
    after_comp = sources()
    assert after_comp != after_light
    assert any(s.endswith("_shadow.png") for s in after_comp)
    assert any(s.endswith("_shadow_err.png") for s in after_comp)
    wait_images(page)
    n, bad = broken_images(page)
    assert not bad, bad[:5]
    # the before/after slider moves the truth's edge over the relit image
    cmp = page.locator("#grid .cmp").first
    cmp.locator("input").fill("20")
    assert cmp.evaluate("e => e.style.getPropertyValue('--pos')") == "20%"
    assert not problems, problems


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


@pytest.fixture(scope="module")
def benchmark_report(tmp_path_factory) -> Path:
    """A 2-condition, 2-view benchmark at 32 px scored with the analytic relight of one
    condition (the other is missing): raw and aligned."""
    tmp = tmp_path_factory.mktemp("bench")
    (tmp / "c.toml").write_text('[[lights]]\nname = "a"\nposition = [0.0, 2.5, 1.5]\n'
                                '[[lights]]\nname = "b"\nposition = [2.5, -1.0, 2.0]\n'
                                '[[colours]]\nname = "blue"\nalbedo = [0.1, 0.25, 0.8]\n')
    scene = ROOT / "scenes" / "default.toml"
    py("-m", "reference", "benchmark", "--scene", str(scene), "--conditions", str(tmp / "c.toml"),
       "--train-views", "4", "--test-views", "2", "--res", "32", "--out", str(tmp / "B"),
       "--supersample", "1")
    edited = tmp / "s.toml"
    edited.write_text(scene.read_text().replace("[0.8, 0.7, 0.05]", "[0.1, 0.25, 0.8]"))
    py("-m", "relight", "--scene", str(edited), "--cameras",
       str(tmp / "B" / "transforms_test.json"), "--method", "approx", "--geometry", "analytic",
       "--out", str(tmp / "P" / "a_blue"))
    py("-m", "validation.score", "--benchmark", str(tmp / "B"), "--pred", str(tmp / "P"),
       "--out", str(tmp / "O"), "--erode", "1")
    return tmp / "O" / "report.html"


@pytest.mark.slow
def test_benchmark_report_in_the_browser(browser, benchmark_report):
    page, problems = open_page(browser, benchmark_report)
    n, bad = broken_images(page)
    assert n == 2 * (1 + 2 * 4 + 1) and not bad, (n, bad[:5])  # truth, 4 aligned + errors, mask
    assert not problems, problems
    summary = table_after(page, "Raw and aligned")
    assert summary and {"none", "channel", "median", "gain"} <= set(summary["head"])
    # a second header row, then 5 components x (all, fg, fg_eroded, sphere, plane)
    assert summary["rows"] == 1 + 5 * 5
    assert "b_blue" in page.inner_text("#missing")
    width, wide = overflow(page)
    assert width <= VIEWPORT["width"] and not wide, (width, wide)


@pytest.mark.slow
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
    assert first_screen_pictures(page) == ["ok.png"]  # only the image that loaded


@pytest.mark.slow
def test_the_checks_catch_an_overflowing_page(browser, tmp_path):
    """Negative twin of the width check: a 2000 px wide element is caught, both by the
    page's scroll width and by its right edge; the same page without it passes."""
    page_file = tmp_path / "wide.html"
    page_file.write_text('<!DOCTYPE html><html><body style="margin: 0"><p>text</p>'
                         '<div id="w" style="width: 2000px; height: 10px"></div></body></html>')
    page, problems = open_page(browser, page_file)
    width, wide = overflow(page)
    assert width >= 2000 and any(w.startswith("DIV") for w in wide), (width, wide)
    page.evaluate("document.getElementById('w').remove()")
    width, wide = overflow(page)
    assert width <= VIEWPORT["width"] and wide == [], (width, wide)
    assert not problems, problems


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
